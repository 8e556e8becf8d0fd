"""`pneumactl paper check`: run each claim's scenario with our law and the paper's literal
law, measure, and compare with the paper; `fidelity_markdown` turns the JSON into
docs/fidelity.md (generated, never typed)."""

from __future__ import annotations

import math
from typing import Callable

from .claims import Claim

LAW_OVERRIDES = {"pneumactl": [], "paper": ["controller.law=paper"]}


# each way the simulated plant differs from the controller's model (`rig.differences`), undone
# one at a time: a missed claim says which of them (alone) would let it meet, so "why" is
# measured, not argued. These are the names; each rig's overrides come from its recipe.
ABLATIONS = ("the law's friction", "no Stribeck friction", "the law's Z friction", "the law's air",
             "catalogue valve", "ideal spool", "no leakage", "the law's ground", "the law's dead volumes",
             "the law's valve flow", "the law's mass")


# a playback scenario replays the log of this teach scenario (simulated first, with our law)
RECORDED_BY = {"playback-peg": "teach-peg"}


def _simulate(scenario: str, law: str, duration_s: float | None, rig_overrides: list[str] | None = None):
    from ..rig.recipe import load_rig
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    over = list(LAW_OVERRIDES[law])
    if duration_s is not None:
        over.append(f"scenario.duration_s={duration_s!r}")
    if scenario in RECORDED_BY:
        return _playback(scenario, over, duration_s, rig_overrides)
    sc = load_scenario(scenario, over)
    return simulate(build(sc, load_rig(sc.rig, rig_overrides or [])))


def _playback(scenario: str, over: list[str], duration_s: float | None, rig_overrides: list[str] | None):
    """Teach (to a temporary log), then play that log back."""
    import json
    import tempfile
    from pathlib import Path

    from ..rig.recipe import load_rig
    from ..sim.engine import build, simulate
    from ..sim.run import run_simulation
    from ..sim.scenario import load_scenario

    teach_over = [f"scenario.duration_s={duration_s!r}"] if duration_s is not None else []
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "teach.mcap"
        teach = load_scenario(RECORDED_BY[scenario], teach_over)
        teach_rig = load_rig(teach.rig, rig_overrides) if rig_overrides else None  # (an --overlay's rig; ablations
        run_simulation(teach, teach_rig, log, keep=False)                         # never reach here: these only report)
        sc = load_scenario(scenario, [*over, f"controller.recording={json.dumps(str(log))}"])
        return simulate(build(sc, load_rig(sc.rig, rig_overrides or [])))


def _why(claim: Claim, duration_s: float | None, overlay: list[str] = ()) -> dict[str, float]:
    """The claim measured with each plant difference undone (our law), over ``overlay``."""
    from ..errors import PneumactlError
    from ..rig.differences import ablations
    from ..rig.recipe import load_rig
    from ..sim.scenario import load_scenario

    out = {}
    for name, over in ablations(load_rig(load_scenario(claim.scenario).rig, list(overlay))).items():
        try:
            out[name] = float(claim.measure(_simulate(claim.scenario, "pneumactl", duration_s, [*overlay, *over])))
        except (PneumactlError, ValueError, IndexError):
            continue  # a rig without that difference
    return out


def check(claims: list[Claim], duration_s: float | None = None,
          progress: Callable[[int, int], None] | None = None, overlay: list[str] = ()) -> list[dict]:
    """One row per claim and law; each scenario and law simulated once. ``overlay``: rig
    overrides of the claims' plant (an identified rig, `paper check --overlay`)."""
    runs: dict[tuple[str, str, tuple[str, ...]], object] = {}
    overlay = list(overlay)
    jobs = sorted({(scenario, law, c.disturbance) for c in claims for law in c.laws
                   for scenario in (c.scenario, *c.compares) if scenario})
    for k, (scenario, law, disturbance) in enumerate(jobs):
        runs[scenario, law, disturbance] = _simulate(scenario, law, duration_s, [*overlay, *disturbance])
        if progress is not None:
            progress(k + 1, len(jobs))
    rows = []
    for c in claims:
        row = {"id": c.id, "figure": c.figure, "quantity": c.quantity, "paper": c.paper, "line": c.line,
               "scenario": c.scenario, "compares": list(c.compares), "disturbance": list(c.disturbance),
               "paper_value": c.paper_value,
               "comparison": c.comparison, "tolerance": c.tolerance, "tolerance_reason": c.tolerance_reason,
               "laws": {}}
        for law in c.laws:
            try:
                value = float(c.measure(runs.get((c.scenario, law, c.disturbance)),
                                        *(runs[s, law, c.disturbance] for s in c.compares)))
            except (ValueError, IndexError, ZeroDivisionError) as exc:  # too short a run for the measure
                value, why = math.nan, f"{type(exc).__name__}: {exc}"
            else:
                why = ""
            row["laws"][law] = {"value": value, "verdict": c.verdict(value), **({"why": why} if why else {})}
        ours = row["laws"].get("pneumactl")
        if ours and ours["verdict"] == "misses" and not c.scenario:
            ours["why"] = "computed from the paper's equations and the rig recipe, no simulated plant: the value is theirs"
        elif ours and ours["verdict"] == "misses" and not c.compares:  # (a comparison of runs has no one plant to undo)
            undone = _why(c, duration_s, [*overlay, *c.disturbance])
            fixes = [name for name, v in undone.items() if c.verdict(v) == "meets"]
            ours["without"] = undone
            ours["why"] = ("meets with " + (" or ".join(f"{n} ({undone[n]:.4g})" for n in fixes)) + " alone"
                           if fixes else "no single difference of the plant from the controller's model explains it")
        rows.append(row)
    return rows


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float) and not math.isfinite(v):
        return "not measured"
    return f"{v:.6g}"



def plant_summary() -> dict:
    """Every shipped rig's simulated plant beyond what its laws are told (`rig.differences`): the
    claims are measured on these plants, never on the laws' own models."""
    from ..rig.differences import plant_differences
    from ..rig.recipe import list_names, load_rig

    return {"rigs": {name: [{k: d[k] for k in ("what", "plant", "law")} for d in plant_differences(load_rig(name))]
                     for name in list_names("rigs")}}


def _plant_sentence(plant: dict) -> str:
    """The per-rig table of what each simulated plant is beyond its laws' model."""
    rigs = plant.get("rigs")
    if not rigs:
        return ""
    lines = ["Every claim runs on its rig's simulated plant, which is not its controller's model "
             "(`[simulated_plant]` of each rig recipe; `pneumactl rigs show NAME`):", "",
             "| rig | aspect | the simulated plant | what the laws are told |", "|---|---|---|---|"]
    for name, rows in rigs.items():
        for d in rows or [{"what": "—", "plant": "the laws' own model", "law": "—"}]:
            lines.append(f"| {name} | {d['what']} | {d['plant']} | {d['law']} |")
    return "\n".join(lines)


def fidelity_markdown(result: dict) -> str:
    """docs/fidelity.md from `pneumactl paper check --json`."""
    lines = ["# Fidelity: the dissertation's results, as `pneumactl paper check` measures them", "",
             "Generated by `pneumactl paper check --json | python -m pneumactl.paper.fidelity > docs/fidelity.md`"
             " — do not edit by hand.", "",
             f"pneumactl {result.get('pneumactl_version', '?')}. Each row: what the paper says (its line in "
             "`seed/000_096ca488be852ccf.txt`), our value with the scenario's law (`pneumactl`: the documented "
             "0.6 mm/s dead-band on sgn(ẋ) and the 0.1 mm rest band), and with the paper's literal Eq. (18)/(34) "
             "(`paper`, `--set controller.law=paper`), each with its verdict.", "",
             _plant_sentence(result.get("plant", {})), "",
             "| claim | figure | quantity | paper (line) | paper value | tolerance | ours (`pneumactl`) | "
             "paper's law | scenario |", "|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        tol = {"<=": "at most", "~": f"±{r['tolerance'] * 100:g} %", "report": "—"}[r["comparison"]]
        cells = []
        for law in ("pneumactl", "paper"):
            x = r["laws"].get(law)
            cells.append("—" if x is None else f"{_fmt(x['value'])} ({x['verdict']})")
        paper = r["paper"].replace("|", "\\|")
        lines.append(f"| `{r['id']}` | {r['figure']} | {r['quantity']} | {paper} ({r['line']}) | "
                     f"{_fmt(r['paper_value'])} | {tol} | {cells[0]} | {cells[1]} | {r['scenario'] or 'computed'} |")
    misses = [r for r in result["rows"] if r["laws"].get("pneumactl", {}).get("verdict") == "misses"]
    if misses:
        lines += ["", "## Why our law misses where it does (measured)", "",
                  "Each missed row re-run with one difference of the simulated plant from the controller's model "
                  "undone at a time (`" + "`, `".join(ABLATIONS) + "`):", ""]
        for r in misses:
            ours = r["laws"]["pneumactl"]
            undone = ", ".join(f"{k} {_fmt(v)}" for k, v in ours.get("without", {}).items())
            lines.append(f"- `{r['id']}` ({_fmt(ours['value'])} against {_fmt(r['paper_value'])}): {ours['why']}."
                         + (f" Undone one at a time: {undone}." if undone else ""))
    lines += ["", "Tolerances other than the paper's own 'within' are our reading, each stated in the JSON "
              "(`tolerance_reason`)."]
    return "\n".join(lines) + "\n"
