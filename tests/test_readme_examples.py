"""Every command the README (and docs/viewers.md) shows: the concrete ones run as written, from a
fresh folder holding the sample logs, and end 0; in the ones with placeholders (RIG, LOG, S ...)
every subcommand and option named exists in that command's --help."""

import re
import shlex

import pytest
from conftest import REPO

SHOWN_IN = ("README.md", "docs/viewers.md")
SUBCOMMANDS = ("sim", "run", "analyze", "identify", "replay", "tune", "sweep", "rigs", "valve", "design", "scenarios",
               "paper", "log", "layout")
PLACEHOLDER = re.compile(r"\b[A-Z][A-Z0-9_]*\b|\.\.\.|…|\[|\\\||<")


def shown_commands() -> list[str]:
    """`pneumactl …` in code spans and blocks, and spans that start with a subcommand and a concrete
    argument (`analyze sample_logs/…`)."""
    found = []
    for name in SHOWN_IN:
        text = (REPO / name).read_text()
        spans = re.findall(r"`([^`\n]+)`", text) + [line for block in re.findall(r"```\n(.*?)```", text, re.S)
                                                   for line in block.splitlines()]
        for span in spans:
            span = span.split("#", 1)[0].strip()
            i = span.find("pneumactl ")
            if i >= 0 and not span[i:].startswith("pneumactl.") and len(span[i:].split()) > 2:
                found.append(span[i:].strip())
            elif span.split(" ", 1)[0] in SUBCOMMANDS and "sample_logs/" in span:
                found.append("pneumactl " + span)
    return sorted(set(found))


COMMANDS = shown_commands()
CONCRETE = [c for c in COMMANDS if not PLACEHOLDER.search(c)]
TEMPLATES = [c for c in COMMANDS if PLACEHOLDER.search(c)]


def test_the_readme_shows_its_examples():
    assert "pneumactl run mrac --rig festo-slt16" in CONCRETE  # the main command on a fresh machine
    assert any(c.startswith("pneumactl analyze sample_logs/") for c in CONCRETE)
    assert len(TEMPLATES) >= 10


@pytest.mark.parametrize("command", CONCRETE)
def test_a_concrete_example_runs_as_written(runner, app, tmp_path, monkeypatch, command):
    (tmp_path / "sample_logs").symlink_to(REPO / "sample_logs")
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, shlex.split(command)[1:])  # the main command too: a live run on the sim driver
    assert result.exit_code == 0, (command, result.output[-2000:])


def _subcommand_and_options(command: str) -> tuple[list[str], list[str]]:
    words = command.replace("\\|", "|").split()[1:]
    path = []
    for w in words:
        if w.startswith("-") or w.startswith("[") or PLACEHOLDER.fullmatch(w) or "/" in w or "." in w:
            break
        path.append(w.split("|")[0])
    options = re.findall(r"(?<![\w-])(--?[a-z][a-z0-9-]*)", command)
    return path, options


@pytest.mark.parametrize("command", TEMPLATES)
def test_every_option_a_template_names_exists(runner, app, command):
    path, options = _subcommand_and_options(command)
    result = runner.invoke(app, [*path, "--help"])
    assert result.exit_code == 0, (command, result.output)
    helptext = result.output
    for opt in options:
        assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", helptext), f"{command}: {opt} not in `{' '.join(path)} --help`"
