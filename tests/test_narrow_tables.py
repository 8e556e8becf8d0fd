"""Tables at 80 columns: every line fits, and no name (a scenario, a rig, an estimate, a header
word) is cut in two — cells wrap at spaces (issue 25)."""

import re

import pytest
from conftest import REPO

SAMPLES = REPO / "sample_logs"


def _narrow(runner, app, args):
    result = runner.invoke(app, args, env={"COLUMNS": "80"})
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert max(len(line) for line in lines) <= 80
    return result.stdout


def _whole(text: str, names) -> list[str]:
    return [n for n in names if not re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", text)]


def test_scenarios_list_keeps_every_name_whole(runner, app):
    from pneumactl.sim.scenario import list_scenarios, load_scenario

    text = _narrow(runner, app, ["scenarios", "list"])
    items = [load_scenario(n) for n in list_scenarios()]
    assert not _whole(text, {s.name for s in items} | {s.controller for s in items} | {s.rig for s in items})


@pytest.mark.parametrize("log, names", [
    ("mrac-step-60mm", ["f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n", "steady-state", "overshoot"]),
    ("hop-solenoid-hop-solenoid-case-2", ["lift-off", "clearance", "switchings", "bounces"]),
])
def test_analyze_tables_keep_names_and_header_words_whole(runner, app, log, names):
    assert not _whole(_narrow(runner, app, ["analyze", str(SAMPLES / f"{log}.mcap")]), names)


def test_rigs_show_keeps_every_key_whole(runner, app):
    from pneumactl.rig.recipe import load_rig

    text = _narrow(runner, app, ["rigs", "show", "festo-slt16"])
    keys = [e.key for e in load_rig("festo-slt16").entries]
    assert not _whole(text, keys)
