"""Every shipped rig runs offline and live through the same path: `valve-steps` open loop exits 0
on each (issue 8), the log has one command field per valve, and a controller that cannot drive a
rig is a usage error with its reason, never an internal error."""

import pytest

from pneumactl.log import schemas
from pneumactl.log.reader import read_log
from pneumactl.rig.recipe import list_names, load_rig

RIGS = list_names("rigs")


# `run` is a live run on the wall clock with the recipe's late-cycle limit: alone under xdist (conftest.py); a
# clean-clone run beside other tests once had its first cycle 850 ms late
@pytest.mark.parametrize("mode", ["sim", pytest.param("run", marks=pytest.mark.realtime)])
@pytest.mark.parametrize("rig", RIGS)
def test_valve_steps_exits_0_on_every_rig(runner, app, tmp_path, rig, mode):
    out = tmp_path / "vs.mcap"
    result = runner.invoke(app, [mode, "open-loop", "--rig", rig, "--scenario", "valve-steps", "-o", str(out)])
    assert result.exit_code == 0, result.output
    log = read_log(out)
    command = log.channels[schemas.COMMAND_TOPIC]
    assert command.fields[1:] == tuple(vb.command_field for vb in load_rig(rig).valves)
    assert log.metadata[schemas.RUN_END_METADATA]["exit_status"] == "success"


@pytest.mark.parametrize("mode", ["sim", "run"])
@pytest.mark.parametrize("controller, rig, why", [
    ("mrac", "bimba-hopper", "it drives the cylinder or wall plant"),
    ("force-smc", "bimba-oscillator", "it drives the cylinder or wall plant"),
])
def test_a_controller_that_cannot_drive_a_rig_is_exit_2_with_the_reason(runner, app, tmp_path, controller, rig,
                                                                         why, mode):
    result = runner.invoke(app, [mode, controller, "--rig", rig, "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 2, result.output
    assert f"controller {controller} cannot drive rig {rig}: {why}" in result.stderr
    assert "Traceback" not in result.output and not (tmp_path / "x.mcap").exists()
