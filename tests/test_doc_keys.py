"""Docs that cannot drift: every key a command's `--json` emits is named in its section of
docs/json.md or docs/analyze-json.md, and every key those sections' tables list is emitted by
some run here (the sample logs, short runs of shipped scenarios, and the damaged or unusual
runs that carry the rarer keys)."""

import json
import re
from pathlib import Path

import pytest
from conftest import REPO
from mcap.reader import make_reader

DOCS = REPO / "docs"
SAMPLES = sorted((REPO / "sample_logs").glob("*.mcap"))
# keys whose children are data, not names (a log's topics, a study's metric and varied key names,
# per-log and per-channel fits, a claim's rig names): their names are documented as kinds
DATA_MAPS = ("channels", "metrics", "differences_from_first", "sensitivity", "fit_before", "fit_after", "rigs",
             "without", "values")


def emitted(obj, skip=DATA_MAPS, out=None) -> set[str]:
    out = set() if out is None else out
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.add(k)
            if k not in skip:
                emitted(v, skip, out)
    elif isinstance(obj, list):
        for v in obj:
            emitted(v, skip, out)
    return out


def documented(text: str) -> tuple[set[str], list[re.Pattern]]:
    """The names in backticks (dotted, listed, in braces: each part), and `<…>` templates as patterns."""
    names, templates = set(), []
    for quoted in re.findall(r"`([^`]+)`", text):
        for part in re.split(r"[ ./,|:{}\[\]()=\"]+", quoted):
            if "<" in part:
                pieces = re.split(r"<[^>]*>", part)
                templates.append(re.compile("^" + "[a-z0-9_]+".join(map(re.escape, pieces)) + "$"))
            elif part:
                names.add(part)
    return names, templates


def table_keys(text: str) -> set[str]:
    """The keys a section's tables list in their first column."""
    keys = set()
    for line in text.splitlines():
        m = re.match(r"\|\s*([^|]+?)\s*\|", line)
        if m and "`" in m.group(1):
            keys |= {k.split(".")[-1] for k in re.findall(r"`([^`]+)`", m.group(1)) if "<" not in k}
    return keys


def section(path: Path, heading_starts: str) -> str:
    """The text of the `## ` section whose heading starts with this."""
    text = path.read_text()
    parts = re.split(r"^## ", text, flags=re.M)
    (found,) = [p for p in parts if p.startswith(heading_starts)]
    return found


def undocumented(keys: set[str], text: str) -> list[str]:
    names, templates = documented(text)
    return sorted(k for k in keys if k not in names and not any(t.match(k) for t in templates))


def _json(runner, app, args, codes=(0,)):
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code in codes, (args, result.output)
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def analyze_reports(tmp_path_factory):
    """analyze --json of every sample log, a cut and a flipped one, a comparison, a hopper that never
    hopped and an open-loop run (its passivity note)."""
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    runner, tmp = CliRunner(), tmp_path_factory.mktemp("docs")
    data = SAMPLES[0].read_bytes()
    (tmp / "cut.mcap").write_bytes(data[:len(data) // 2])
    step = REPO / "sample_logs" / "mrac-step-20mm.mcap"
    flipped = bytearray(step.read_bytes())
    with open(step, "rb") as f:  # a byte flipped inside a chunk: the chunk is lost, its samples missing
        chunk = make_reader(f).get_summary().chunk_indexes[3]
    flipped[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    (tmp / "flipped.mcap").write_bytes(bytes(flipped))
    for controller, duration, name in (("hop-energetic", "0.1", "nohop"), ("open-loop", "0.5", "open")):
        assert runner.invoke(app, ["sim", controller, "--set", f"scenario.duration_s={duration}", "-o",
                                   str(tmp / f"{name}.mcap")]).exit_code == 0
    logs = [[str(p)] for p in SAMPLES] + [[str(tmp / n)] for n in ("cut.mcap", "flipped.mcap", "nohop.mcap",
                                                                      "open.mcap")]
    logs.append([str(SAMPLES[0]), str(SAMPLES[1])])
    return [_json(runner, app, ["analyze", *a], codes=(0, 3)) for a in logs]


def test_every_analyze_key_is_documented_and_every_documented_one_emitted(analyze_reports):
    doc = (DOCS / "analyze-json.md").read_text()
    keys = set()
    for rep in analyze_reports:
        emitted(rep, out=keys)
    assert not undocumented(keys, doc), "emitted by analyze --json, not in docs/analyze-json.md"
    assert not sorted(table_keys(doc) - keys), "in docs/analyze-json.md's tables, never emitted"


# each docs/json.md section and the commands whose output it documents
COMMANDS = {
    "`pneumactl design hop --thop": [["design", "hop"]],
    "`pneumactl design hop --refine": [["design", "hop", "--refine", "--max-iterations", "2"]],  # exit 1: not within 1 %
    "`pneumactl design oscillator": [["design", "oscillator", "--pa0", "3e5", "--xmax", "0.03"]],
    "`pneumactl design impedance": [["design", "impedance"]],
    "`pneumactl valve fit": [["valve", "fit"]],
    "`pneumactl rigs list": [["rigs", "list"], ["rigs", "show", "festo-slt16"]],
    "`pneumactl identify": [["replay", str(REPO / "sample_logs/mrac-step-20mm.mcap")]],
    "`pneumactl sim": [["sim", "mrac", "--set", "scenario.duration_s=0.5"],
                       ["sim", "hop-energetic", "--set", "scenario.duration_s=1"]],
    "`pneumactl paper check": [["paper", "check", "table2-1", "fig2-3", "--duration", "0.5"]],
    "`pneumactl sweep": [["sweep", "mrac", "--set", "scenario.duration_s=0.3", "--vary",
                          "controller.kp=uniform:100:600", "--samples", "3", "--workers", "1"]],
    "`pneumactl tune": [["tune", "mrac", "--set", "scenario.duration_s=0.3", "--param", "controller.kp=100:600",
                         "--objective", "peak_force_n", "--generations", "1", "--population", "2", "--workers", "1"]],
    "`pneumactl run": [["run", "mrac", "--duration", "0.3"]],
}
# sections beside analyze's, documented in analyze-json.md
ANALYZE_SECTIONS = ("report", "hopping", "oscillation", "contact", "passivity", "pressure_tracking", "playback")


@pytest.mark.parametrize("heading", COMMANDS, ids=lambda h: h.strip("`").split(" --")[0].replace("pneumactl ", ""))
def test_every_json_key_of_a_command_is_in_its_section_and_back(runner, app, tmp_path, heading):
    text = section(DOCS / "json.md", heading)
    keys = set()
    for k, args in enumerate(COMMANDS[heading]):
        out = [] if args[0] in ("design", "valve", "rigs", "paper", "tune", "sweep", "replay") else \
            ["-o", str(tmp_path / f"{k}.mcap")]
        emitted(_json(runner, app, [*args, *out], codes=(0, 1) if "--refine" in args else (0,)),
                skip=DATA_MAPS + ANALYZE_SECTIONS, out=keys)
    assert not undocumented(keys, text), f"emitted, not in docs/json.md's section {heading}"
    assert not sorted(table_keys(text) - keys), f"in the tables of {heading}, never emitted"
