"""Every shipped law's and plant's kernel compiles to its contract's signature, and to that one
alone (`_jit.kernel`: compiled on first call, not at import, so its types come from the callers:
the engine's block loop and the controllers' and drivers' Python calls)."""

import numpy as np

from pneumactl.sim.engine import build, simulate
from pneumactl.sim.scenario import list_scenarios, load_scenario


def test_every_kernel_compiles_once_to_its_contract():
    seen = {}
    for name in list_scenarios():
        sc = load_scenario(name, ["scenario.duration_s=0.005"])
        if sc.controller == "playback":  # (replays a teach log: the teach law is run instead)
            continue
        setup = build(sc)
        simulate(setup)
        setup.controller.step(np.zeros(len(setup.pipeline.fields)), setup.control_dt_s)  # the live path's call
        setup.plant.advance(0.0, setup.control_dt_s)
        setup.plant.truth(0.0)
        for k in (setup.controller.compiled[0], setup.plant.advance_kernel, setup.plant.truth_kernel):
            seen[k.py_func.__module__ + "." + k.py_func.__name__] = k
    assert len(seen) >= 15  # the laws but playback, and the plants' integrators and truths
    for name, k in seen.items():
        assert k.signatures == [k.contract.args], name
