"""Issue 22's excitation: the reference kind "excitation" (steps, a slow sweep, a chirp and a
PRBS, `control.references`) is a trajectory a loop can track (its r' and r'' are the
derivatives of its r), stays inside offset +- amplitude, and its PRBS is a maximal-length
sequence; the shipped identify-excitation scenario runs on the slide and is data identify fits."""

import numpy as np
import pytest

from pneumactl.control.references import (
    EXCITE_CHIRP_END_S,
    EXCITE_PERIOD_S,
    EXCITE_SWEEP_END_S,
    evaluate,
    prbs_bit,
    reference_params,
)

OFFSET, A, F1 = 0.01, 0.035, 2.0


def _trajectory(t):
    p = reference_params("excitation", OFFSET, A, F1)
    out, rows = np.zeros(3), []
    for x in t:
        evaluate(p, x, out)
        rows.append(out.copy())
    return np.array(rows)


def test_its_derivatives_are_the_derivatives_of_its_position():
    """Inside each part (not across the steps between parts, nor the sweep's turn), r' and r'' match the central
    differences of r and r' to the discretisation's error."""
    dt = 1e-4
    for lo, hi in ((4.0, 6.0), (6.0, EXCITE_SWEEP_END_S), (EXCITE_SWEEP_END_S, EXCITE_CHIRP_END_S)):
        t = np.arange(lo + 0.01, hi - 0.01, dt)
        r = _trajectory(t)
        assert np.allclose(np.gradient(r[:, 0], dt)[1:-1], r[1:-1, 1], atol=1e-3 * np.max(np.abs(r[:, 1])))
        if lo >= EXCITE_SWEEP_END_S:  # (the sweep's r'' is zero between its two corners)
            assert np.allclose(np.gradient(r[:, 1], dt)[1:-1], r[1:-1, 2], atol=1e-3 * np.max(np.abs(r[:, 2])))


def test_it_stays_inside_its_amplitude_and_holds_steps():
    t = np.arange(0.0, 2 * EXCITE_PERIOD_S, 1e-3)
    r = _trajectory(t)
    assert np.max(np.abs(r[:, 0] - OFFSET)) == pytest.approx(A, rel=1e-9)
    steps = r[(t % EXCITE_PERIOD_S) < 4.0]
    assert np.all(steps[:, 1] == 0.0) and set(np.round((steps[:, 0] - OFFSET) / A, 9)) == {0.5, -0.5, 1.0, -1.0}
    assert np.allclose(r[t < EXCITE_PERIOD_S, 0], r[t >= EXCITE_PERIOD_S, 0])  # one cycle, repeated
    chirp = r[((t % EXCITE_PERIOD_S) >= EXCITE_SWEEP_END_S) & ((t % EXCITE_PERIOD_S) < EXCITE_CHIRP_END_S)]
    assert np.max(np.abs(chirp[:, 1])) == pytest.approx(0.5 * A * 2 * np.pi * F1, rel=0.01)  # its top frequency reached


def test_the_prbs_is_a_maximal_length_sequence():
    """x^7 + x^6 + 1 from state 1: period 127, 64 ones and 63 zeros in a period."""
    bits = np.array([prbs_bit(i) for i in range(254)])
    assert np.array_equal(bits[:127], bits[127:])
    assert bits[:127].sum() == 64
    assert all(not np.array_equal(bits[:127], np.roll(bits[:127], k)) for k in range(1, 127))


def test_the_identify_excitation_scenario_tracks_on_the_slide(tmp_path):
    """MRAC on the cycle for 8 s (steps and the sweep): the run succeeds and the rod goes where
    the reference does, both ways."""
    from pneumactl.log.reader import read_log
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.run import run_simulation
    from pneumactl.sim.scenario import load_scenario

    path = tmp_path / "excite.mcap"
    out = run_simulation(load_scenario("identify-excitation", ["scenario.duration_s=8"]), load_rig("festo-slt16"), path,
                         keep=False)
    assert out.exit_status == "success"
    state = read_log(path).channels["/rig/state"]
    x = state.rows[:, state.fields.index("x_m")]
    assert np.max(x) > 0.030 and np.min(x) < -0.030


def _scenario_with(tmp_path, commands: str):
    from pneumactl.rig.recipe import recipes_dir
    from pneumactl.sim.scenario import load_scenario

    text = (recipes_dir() / "scenarios" / "valve-steps.toml").read_text()
    text = text[:text.index("\n[[command]]") + 1] + commands
    path = tmp_path / "signal.toml"
    path.write_text(text)
    return load_scenario(path)


def test_a_command_chirp_and_prbs_are_the_valves_schedule(tmp_path):
    """[[command]] signal = "chirp" / "prbs": the open-loop controller plays them (its command at
    each time is the chirp's sine, or the PRBS's level), then the centre again."""
    from pneumactl.control.open_loop import OpenLoop
    from pneumactl.rig.recipe import load_rig

    sc = _scenario_with(tmp_path, '[[command]]\nvalve = "*"\nt_s = 0.1\nopening = 0.05\nsignal = "chirp"\n'
                        'amplitude = 0.2\nfrequency_hz = 10\nduration_s = 1.0\n\n'
                        '[[command]]\nvalve = "*"\nt_s = 1.5\nopening = 0\nsignal = "prbs"\namplitude = 0.1\n'
                        'slot_s = 0.02\nduration_s = 0.5\n')
    rig = load_rig("festo-slt16")
    law = OpenLoop(rig, sc.commands)
    v = rig.valves[0].valve
    span = v.max_voltage_v - v.null_voltage_v
    t = np.arange(0.0, 2.2, 1e-3)  # (the law's own clock: the sum of the dt it is given)
    u = [float(law.step(np.zeros(16), 1e-3)[0]) for _ in t]
    opening = (np.array(u) - v.null_voltage_v) / span
    s = t - 0.1
    chirp = (s > 0) & (s < 0.98)  # (it ends at its last zero crossing, 0.987 s in)
    k = (10.0 - 0.25) / 1.0
    expected = 0.05 + 0.2 * np.sin(2 * np.pi * (0.25 * s + 0.5 * k * s * s))
    assert np.max(np.abs(opening[chirp] - expected[chirp])) < 0.2 * (1 - np.cos(np.pi / 20)) + 1e-9  # 20 lines a cycle
    assert np.all(opening[(t > 1.11) & (t < 1.49)] == pytest.approx(0.05))  # back at its centre
    prbs = opening[(t > 1.5005) & (t < 1.9995)]  # (off the slots' edges: the law's clock is a sum of dt)
    assert set(np.round(prbs, 9)) == {0.1, -0.1}
    centres = np.searchsorted(t, 1.5 + 0.02 * np.arange(25) + 0.01)
    assert np.array_equal(opening[centres] > 0, np.array([prbs_bit(j) for j in range(25)], dtype=bool))
    assert np.all(opening[t > 2.01] == 0.0)


def test_a_signal_with_a_command_inside_it_or_without_its_values_is_refused(tmp_path):
    from pneumactl.errors import RecipeError

    with pytest.raises(RecipeError, match="falls inside"):
        _scenario_with(tmp_path, '[[command]]\nvalve = "*"\nt_s = 0.1\nopening = 0\nsignal = "prbs"\namplitude = 0.1\n'
                       'slot_s = 0.02\nduration_s = 0.5\n\n[[command]]\nvalve = "*"\nt_s = 0.3\nopening = 0.5\n')
    with pytest.raises(RecipeError, match="a chirp needs"):
        _scenario_with(tmp_path, '[[command]]\nvalve = "*"\nt_s = 0.1\nopening = 0\nsignal = "chirp"\namplitude = 0.1\n'
                       'duration_s = 0.5\n')


def test_identify_valves_rests_at_several_pressures_and_reaches_supply_and_atmosphere(tmp_path):
    """The shipped rod-held scenario on festo-slt16: the rod stays put; after each pulse the
    chambers rest at a different pressure; a full opening takes them to supply and atmosphere."""
    from pneumactl.log.reader import read_log
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.run import run_simulation
    from pneumactl.sim.scenario import load_scenario

    rig = load_rig("festo-slt16")
    path = tmp_path / "valves.mcap"
    assert run_simulation(load_scenario("identify-valves"), rig, path, keep=False).exit_status == "success"
    state = read_log(path).channels["/rig/state"]
    t = state.rows[:, 0]
    x, p_a = state.rows[:, state.fields.index("x_m")], state.rows[:, state.fields.index("p_a_pa")]
    assert np.ptp(x) < 1e-4
    rests = [float(np.median(p_a[(t > a) & (t < a + 0.3)])) for a in (0.4, 1.0, 1.6)]
    assert min(abs(a - b) for i, a in enumerate(rests) for b in rests[i + 1:]) > 20e3
    at_supply = np.median(p_a[(t > 2.3) & (t < 2.55)])
    at_atm = np.median(p_a[(t > 2.9) & (t < 3.15)])
    assert at_supply == pytest.approx(rig.air.p_supply_pa, rel=0.01)
    assert at_atm == pytest.approx(rig.air.p_atm_pa, rel=0.02)


def test_the_hopper_excitation_holds_the_foot_down_and_steps_the_pressure_sum(tmp_path):
    """identify-excitation-hopper on the recipe's hopper, its whole 20 s: the foot never leaves the
    ground (the ground force stays positive: no step asks more than the housing's weight), the
    housing moves over most of the cycle's +-20 mm, and the chambers' pressure sum rests at the
    scenario's four levels in turn (p_sum 700 kPa, swing 300: 400, 800, 600, 1000 kPa, 2.5 s each),
    the pressure loops holding each to within 10 kPa over a slot's last half second."""
    from pneumactl.log.reader import read_log
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.run import run_simulation
    from pneumactl.sim.scenario import load_scenario

    path = tmp_path / "excite-hopper.mcap"
    out = run_simulation(load_scenario("identify-excitation-hopper"), load_rig("bimba-hopper-proportional"), path,
                         keep=False)
    assert out.exit_status == "success"
    truth = read_log(path).channels["/sim/truth"]
    column = {f: truth.rows[:, i] for i, f in enumerate(truth.fields)}
    assert column["f_ground_n"].min() > 0.0
    assert np.ptp(column["x_m"]) > 0.030
    p_sum = column["p_a_pa"] + column["p_b_pa"]
    for slot, level_kpa in enumerate((400, 800, 600, 1000) * 2):
        rest = (column["t_s"] > 2.5 * slot + 2.0) & (column["t_s"] < 2.5 * (slot + 1))
        assert abs(np.mean(p_sum[rest]) - level_kpa * 1e3) < 10e3, slot
