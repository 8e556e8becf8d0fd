"""A law, a plant and a driver added by a package of their own (issue 26): a temporary package
declares them in the entry-point groups `pneumactl.controllers`, `pneumactl.plants` and
`pneumactl.drivers`; `pneumactl sim` and `pneumactl run` use them without a change to pneumactl."""

import json
import sys
import textwrap

import pytest
from conftest import REPO

TOY_LAW = '''
import numpy as np

from pneumactl.control.spec import ControllerSpec
from pneumactl.rig.schema import Section, within


class HoldNull:
    """Every proportional valve at its null plus a bias, every solenoid sealed: the rod stays put."""

    name = "toy-hold"

    def __init__(self, rig, bias_v):
        self.null = np.array([0.0 if vb.is_solenoid else vb.valve.null_voltage_v + bias_v for vb in rig.valves])
        self.term_names = tuple(vb.command_field for vb in rig.valves)
        self.log_channels = {"/controller/command": self.term_names}
        self.terms = np.zeros(len(self.term_names))
        self.settings = {"bias_v": bias_v}

    def reset(self):
        self.terms[:] = 0.0

    def step(self, meas, dt_s):
        self.terms[:] = self.null
        return self.null.copy()

    def describe(self):
        return {"controller": self.name, **self.settings}


SPEC = ControllerSpec("toy-hold", "a toy law from a plug-in package", None,
                      Section((within("bias", "voltage", -1.0, 1.0, "-1 ... 1 V"),)),
                      lambda rig, s, ref, scenario: HoldNull(rig, s.bias))
'''
TOY_PLANT = '''
"""The cylinder plant under another name: a plug-in plant module offers build(rig, substeps, options)."""
from pneumactl.plant.cylinder import build  # noqa: F401
'''
TOY_DRIVER = '''
from pneumactl.hw.sim import SimDriver


class ToyDriver(SimDriver):
    """The embedded simulated rig under the name a plug-in gives it."""

    name = "toy"

    def __init__(self, rig, sensors, valves, paced=True):
        super().__init__(rig)
'''
SCENARIO = '''
[scenario]
name = "toy-hold-still"
title = "A plug-in law holding the rod still"
source = "tests/test_plugins.py"
controller = "toy-hold"
rig = "festo-slt16"
duration_s = 0.3
seed = 1

[controller]
bias_v = 0.0

[plant]
fixed_rod = false
sensor_noise = true
friction = true
valve_saturation = true
substep_rate_khz = 5
initial_position_mm = 10
'''


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A package installed the way pip leaves one: its modules and a .dist-info with entry_points.txt."""
    pkg = tmp_path / "site" / "toy_pneumactl"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "hold.py").write_text(TOY_LAW)
    (pkg / "plant.py").write_text(TOY_PLANT)
    (pkg / "driver.py").write_text(TOY_DRIVER)
    info = tmp_path / "site" / "toy_pneumactl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-pneumactl\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent("""\
        [pneumactl.controllers]
        toy-hold = toy_pneumactl.hold:SPEC

        [pneumactl.plants]
        toy_cylinder = toy_pneumactl.plant

        [pneumactl.drivers]
        toy = toy_pneumactl.driver:ToyDriver
        """))
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    from pneumactl.control import registry

    registry._found.cache_clear()
    yield tmp_path
    registry._found.cache_clear()
    for name in [m for m in sys.modules if m.startswith("toy_pneumactl")]:
        del sys.modules[name]


def _toy_rig(tmp_path):
    text = (REPO / "recipes" / "rigs" / "festo-slt16.toml").read_text()
    assert 'name = "festo-slt16"' in text
    text = text.replace('name = "festo-slt16"', 'name = "festo-slt16"\nplant = "toy_cylinder"', 1)
    path = tmp_path / "toy-rig.toml"
    path.write_text(text.replace("max_consecutive_late_cycles = 25", "max_consecutive_late_cycles = 1000"))
    return path


def test_a_plugin_law_and_plant_simulate_and_run_live(runner, app, plugin):
    from pneumactl.control.registry import CONTROLLERS

    assert "toy-hold" in CONTROLLERS and list(CONTROLLERS)[:2] == ["mrac", "force-smc"]
    scenario = plugin / "toy-hold-still.toml"
    scenario.write_text(SCENARIO)
    rig = _toy_rig(plugin)
    sim = runner.invoke(app, ["sim", "toy-hold", "--scenario", str(scenario), "--rig", str(rig),
                              "-o", str(plugin / "sim.mcap"), "--json"])
    assert sim.exit_code == 0, sim.output
    assert json.loads(sim.stdout)["samples"] == 300
    for driver in ("sim", "toy"):  # the embedded simulated rig, and the plug-in's driver
        live = runner.invoke(app, ["run", "toy-hold", "--scenario", str(scenario), "--rig", str(rig), "--driver",
                                   driver, "-o", str(plugin / f"live-{driver}.mcap"), "--json"])
        assert live.exit_code == 0, live.output
        out = json.loads(live.stdout)
        assert out["exit_status"] == "success" and out["samples"] > 100 and out["driver"] == driver
    bad = runner.invoke(app, ["sim", "toy-hold", "--scenario", str(scenario), "--set", "controller.bias_v=5",
                              "-o", str(plugin / "bad.mcap")])
    assert bad.exit_code == 2 and "controller.bias" in bad.stderr and "-1 ... 1 V" in bad.stderr  # its own schema


def test_an_unknown_plant_names_both_places_it_looks(runner, app, tmp_path):
    text = (REPO / "recipes" / "rigs" / "festo-slt16.toml").read_text()
    path = tmp_path / "r.toml"
    path.write_text(text.replace('name = "festo-slt16"', 'name = "festo-slt16"\nplant = "no_such_plant"', 1))
    result = runner.invoke(app, ["rigs", "show", str(path)])
    assert result.exit_code == 65 and "entry points 'pneumactl.plants'" in result.stderr
