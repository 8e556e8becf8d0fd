"""The dissertation's chapter II and IV results as checkable claims: what the paper says (with its line
in the text), which scenario reproduces it, how our number is measured, and the tolerance.

Each claim is measured twice: with the scenario's law (ours, with its documented settings:
the 0.6 mm/s dead-band on sgn(xdot) and the rest band) and with the paper's literal law
(`controller.law = "paper"`: Eq. (18) and (34) as printed). Chapters III and IV add theirs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..analyze import metrics

TEXT = "seed/000_096ca488be852ccf.txt"  # the dissertation, line numbers below are into it


@dataclass(frozen=True)
class Claim:
    id: str  # "fig2-6.rise"
    figure: str  # "Fig. 2-6"
    quantity: str  # what is compared, with its unit
    paper: str  # the paper's words
    line: int  # where they are
    scenario: str  # the scenario that reproduces it ("" for tables: computed, not simulated)
    paper_value: float | None  # None: the paper states no number
    comparison: str  # "<=": ours must not exceed; "~": within `tolerance` (relative); "report": no number
    tolerance: float  # relative, for "~"
    tolerance_reason: str
    measure: Callable  # (SimResult or None) -> float, in the quantity's unit
    laws: tuple[str, ...] = ("pneumactl", "paper")
    disturbance: tuple[str, ...] = ()  # rig overrides of the plant alone for this run: what the paper did to its rig
    compares: tuple[str, ...] = ()  # further scenarios whose runs (same law) `measure` takes after the scenario's

    def verdict(self, value: float) -> str:
        if value is None or not math.isfinite(value):
            return "not measured"
        if self.comparison == "report" or self.paper_value is None:
            return "reported"
        if self.comparison == "<=":
            return "meets" if value <= self.paper_value else "misses"
        return "meets" if abs(value - self.paper_value) <= self.tolerance * abs(self.paper_value) else "misses"


# --- measurements on a simulated run (SI in, the claim's unit out) -----------------------------

FIRST_UP_AND_DOWN_S = 1.5 / 0.3 - 1e-3  # the square wave (0.3 Hz, starting low): once both estimates adapted


def _steps(res):
    t = res.column("/rig/state", "t_s")
    return [m for m in metrics.step_metrics(t, res.column("/controller/reference", "x_d_m"),
                                            res.column("/rig/state", "x_m")) if m.t_step_s > FIRST_UP_AND_DOWN_S]


def max_step_error_mm(res) -> float:
    """The largest |error| over each plateau's last 20 %, after the first up and down step: the
    paper speaks of the error, so the maximum, not the plateau mean."""
    steps = _steps(res)
    return max(s.steady_state_error_max_m for s in steps) * 1e3 if steps else math.nan


def mean_rise_ms(res) -> float:
    steps = _steps(res)
    return float(np.mean([s.rise_time_s for s in steps])) * 1e3 if steps else math.nan


def tracking_max_mm(frequency_hz: float) -> Callable:
    def measure(res) -> float:
        m = metrics.tracking_error(res.column("/rig/state", "t_s"), res.column("/controller/reference", "x_d_m"),
                                   res.column("/rig/state", "x_m"), after_s=1.0 / frequency_hz)
        return m.max_error_m * 1e3
    return measure


def force_response(frequency_hz: float, what: str) -> Callable:
    def measure(res) -> float:
        fr = metrics.frequency_response(res.column("/rig/state", "t_s"), res.column("/controller/reference", "f_d_n"),
                                        res.column("/rig/state", "f_a_n"), frequency_hz, after_s=0.2)
        return fr.amplitude_ratio if what == "ratio" else fr.phase_lag_deg
    return measure


def estimate_at(name: str, when: str, t_change_s: float = 10.0, window_s: float = 1.0) -> Callable:
    """An estimate just before the payload change, at the end, or their difference."""
    def measure(res) -> float:
        t = res.column("/controller/estimate", "t_s")
        before, after = metrics.value_before_after(t, res.column("/controller/estimate", name), t_change_s, window_s)
        return {"before": before, "after": after, "shift": after - before}[when]
    return measure


def max_step_error_after_payload_mm(res) -> float:
    t_end = res.column("/rig/state", "t_s")[-1]
    steps = [s for s in _steps(res) if s.t_step_s > t_end - 2 / 0.3]  # the last two periods, re-adapted
    return max(s.steady_state_error_max_m for s in steps) * 1e3 if steps else math.nan


def table_2_1_c2(_res) -> float:
    from ..physics.orifice import flow_constants

    return flow_constants(k=1.4, R=287.0)[1]


def table_2_1_cm(_res) -> float:
    from ..physics.orifice import unchoked_flow_factor

    return float(unchoked_flow_factor(500000 / 600000))


def table_2_2_cf(_res) -> float:
    from ..design.valve_fit import FlowConditions, NominalPoint, nominal_discharge_coefficient
    from ..rig.recipe import load_valve

    recipe = load_valve("mpye-5-m5-010-b")
    cond = FlowConditions(recipe.nominal_p_up_pa, recipe.nominal_p_down_pa, recipe.nominal_temperature_k,
                          recipe.reference_density_kg_m3)
    return nominal_discharge_coefficient(recipe.valve, NominalPoint(recipe.nominal_flow_m3_s, cond))["cf"]


def table_2_2_rms_l_min(_res) -> float:
    """RMS difference of the package's flow law (Eq. 35, nominal Cf) from Table 2-2's measured column."""
    from ..design.valve_fit import FlowConditions, NominalPoint, fit_valve
    from ..rig.flow_table import load_flow_table, shipped_table
    from ..rig.recipe import load_valve

    recipe = load_valve("mpye-5-m5-010-b")
    cond = FlowConditions(recipe.nominal_p_up_pa, recipe.nominal_p_down_pa, recipe.nominal_temperature_k,
                          recipe.reference_density_kg_m3)
    fit = fit_valve(load_flow_table(shipped_table(), cond.density_kg_m3), recipe.valve,
                    NominalPoint(recipe.nominal_flow_m3_s, cond), cond)
    return fit.nominal_rms_m3_s * 60_000.0


def table_2_2_paper_rms_l_min(_res) -> float:
    """The same RMS for the paper's own calculated column of Table 2-2."""
    from ..rig.flow_table import load_flow_table, shipped_table

    t = load_flow_table(shipped_table(), 1.204)
    return float(np.sqrt(np.mean((t.paper_calc_flow_m3_s - t.measured_flow_m3_s) ** 2))) * 60_000.0


def _hops(res) -> dict:
    from ..analyze.hopping import hopping_report

    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                         res.column("/rig/state", "y_m"))
    if not rep or "steady_t_hop_s" not in rep:
        raise ValueError("no steady hops")
    return rep


def steady_hop(key: str) -> Callable:
    """A steady hop value (median after the first three hops) from the foot and housing sensors:
    `t_hop_s`, `t_air_s` (s)."""
    def measure(res) -> float:
        return _hops(res)[f"steady_{key}"]
    return measure


def hop_spread_percent(res) -> float:
    return _hops(res)["steady_t_hop_spread"] * 100.0


def bounces_per_hop(res) -> float:
    rep = _hops(res)
    return rep["bounces"] / rep["count"]


def _contact(res) -> dict:
    """The contact report of a run: the valve command's decay too when the law logs its spool (x_v_v)."""
    from ..analyze.contact import contact_report

    has_spool = "x_v_v" in res.setup.controller.log_channels.get("/controller/command", ())
    rep = contact_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "f_ext_n"),
                         res.column("/rig/state", "x_m"),
                         res.column("/controller/command", "t_s") if has_spool else None,
                         res.column("/controller/command", "x_v_v") if has_spool else None)
    if not rep:
        raise ValueError("no contact")
    return rep


def contact_value(key: str, wall_error_m: float = 0.0, k_n_m: float = 0.0) -> Callable:
    """The first contact's `final_force_n`, `peak_force_n`, `approach_velocity_m_s`, `bounces` ...,
    the command's `command_decay_time_s` (NaN: still swinging at the end of the log), or (key
    "final/expected") the final force over k (x_d,end - x_wall), the paper's explanation of why an
    impedance contact's is not zero."""
    def measure(res) -> float:
        rep = _contact(res)
        c = rep["contacts"][0]
        if key == "final/expected":
            return c["final_force_n"] / (k_n_m * wall_error_m)
        v = rep[key] if key in rep else c[key]
        return math.nan if v is None else float(v)
    return measure


def velocity_after_impact_percent(res) -> float:
    """The rod's mean speed 20 ... 50 ms after the first contact, as a share of its approach speed
    [%]: ch. III §4's "drops to zero right after the impact"."""
    c = _contact(res)["contacts"][0]
    t, v = res.column("/rig/state", "t_s"), res.column("/rig/state", "xdot_m_s")
    after = (t >= c["t_contact_s"] + 0.02) & (t <= c["t_contact_s"] + 0.05)
    if not after.any() or not c["approach_velocity_m_s"]:
        raise ValueError("no samples after the contact")
    return float(np.mean(np.abs(v[after])) / abs(c["approach_velocity_m_s"]) * 100.0)


def two_port_supply_ratio(res) -> float:
    """Lemma 3 with F_d, Eq. (41), ch. III: -min_t int s2 dt / V(0), the two-port supply's deepest
    excursion over the storage it started with; passive when <= 1 (analyze.contact.passivity_report)."""
    from ..analyze.contact import passivity_report

    s = res.setup.controller.settings
    rep = passivity_report(res.column("/rig/state", "t_s"), res.column("/controller/command", "x_v_v"),
                           res.column("/rig/state", "f_a_n"), k0=s["k0"], k1=s["k1_n_s_v"],
                           f_d=s["f_d_n"] + s["coulomb_compensation_n"])
    return float(-rep["two_port_integral_min"] / rep["storage_v0"]) + 0.0 if rep["storage_v0"] > 0 else math.nan  # (+0: no "-0")


def hop_value(key: str, scale: float = 1.0) -> Callable:
    """A steady hop value of the run's hopping report (analyze.hopping), in the claim's unit."""
    def measure(res) -> float:
        from ..analyze.hopping import apex_at_sensor_end_note

        rep = _hops(res)
        v = rep.get(key)
        if v is None:
            raise ValueError((key == "steady_apex_spread" and apex_at_sensor_end_note(rep)) or f"no {key}")
        return float(v) * scale
    return measure


def oscillation_value(key: str, scale: float = 1.0) -> Callable:
    """A steady value of the oscillation report (analyze.hopping), the air per cycle from the
    simulated supply's mass, in the claim's unit."""
    def measure(res) -> float:
        from ..analyze.hopping import oscillation_report

        rep = oscillation_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                                 t_truth=res.column("/sim/truth", "t_s"), m_supply=res.column("/sim/truth", "m_supply_kg"))
        if not rep or key not in rep:
            raise ValueError("no steady cycles")
        return float(rep[key]) * scale
    return measure


def playback_value(key: str, scale: float) -> Callable:
    """A playback report's number (analyze.playback), in the claim's unit."""
    def measure(res) -> float:
        from ..analyze.playback import playback_report

        ref = "/controller/reference"
        rep = playback_report(res.column(ref, "t_s"), res.column("/rig/state", "x_m"), res.column(ref, "x_d_m"),
                              res.column("/controller/estimate", "f_az_n"), res.column(ref, "f_push_taught_n"),
                              res.column(ref, "f_dz_n"), res.setup.controller.settings["z_weight_n"])
        return rep[key] * scale
    return measure


def pressure_response(what: str) -> Callable:
    def measure(res) -> float:
        from ..analyze.contact import pressure_tracking_report

        rep = pressure_tracking_report(res.column("/controller/reference", "t_s"),
                                       {"a": (res.column("/controller/reference", "p_ad_pa"),
                                              res.column("/rig/state", "p_a_pa"))})["a"]
        return rep[what]
    return measure


def oscillation_amplitude_mm(res) -> float:
    from ..analyze.hopping import oscillation_report

    rep = oscillation_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"))
    if not rep or "steady_amplitude_m" not in rep:
        raise ValueError("no steady cycles")
    return rep["steady_amplitude_m"] * 1e3


def _steady_phases(res):
    """(t, stance, flight) masks of the rig's samples from the fourth lift-off on (the paper's
    "after the fourth hop"), the phases from the foot sensor's hops (analyze.hopping): stance from
    a touchdown to the next lift-off, flight from a lift-off to its touchdown."""
    hops = _hops(res)["hops"]
    if len(hops) < 5:
        raise ValueError(f"{len(hops)} hops: too few for a steady window")
    t = res.column("/rig/state", "t_s")
    stance, flight = np.zeros(len(t), dtype=bool), np.zeros(len(t), dtype=bool)
    for h in hops[3:]:
        flight |= (t >= h["t_liftoff_s"]) & (t < h["t_touchdown_s"])
    for h, following in zip(hops[3:], hops[4:]):
        stance |= (t >= h["t_touchdown_s"]) & (t < following["t_liftoff_s"])
    return t, stance, flight


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v ** 2))) if len(v) else math.nan


def tracking_in_contact(measured: str, desired: str, what: str) -> Callable:
    """A hopper law's tracking in steady hops: ``what`` = "contact", the rms error over stance as
    a share of the desired signal's rms there [%]; "contact/flight", the rms error over stance
    over that over flight (below 1: tracked on the ground and not in the air, ch. IV's "tracking is
    achieved during contact only"). ``measured`` is a `/rig/state` field, ``desired`` a
    `/controller/reference` field."""
    def measure(res) -> float:
        _, stance, flight = _steady_phases(res)
        y, y_d = res.column("/rig/state", measured), res.column("/controller/reference", desired)
        n = min(len(y), len(y_d))
        err, stance, flight = (y[:n] - y_d[:n]), stance[:n], flight[:n]
        if what == "contact":
            return _rms(err[stance]) / _rms(y_d[:n][stance]) * 100.0
        return _rms(err[stance]) / _rms(err[flight])
    return measure


def flow_duty_percent(res) -> float:
    """Share of the steady hops' time in which either chamber's commanded mass flow exceeds 10 %
    of its largest [%]: ch. IV §5's "the required mass flow comes only in short shots"."""
    t, stance, flight = _steady_phases(res)
    steady = stance | flight
    flows = [np.abs(res.column("/controller/command", f))[steady] for f in ("mdot_a_kg_s", "mdot_b_kg_s")]
    peak = max(float(f.max()) for f in flows)
    if not peak > 0:
        raise ValueError("no commanded flow")
    return float(np.mean((flows[0] > 0.1 * peak) | (flows[1] > 0.1 * peak))) * 100.0


def acceleration_profile_nonlinearity_percent(_res) -> float:
    """Eq. (51)'s desired acceleration x_d''(x) for the hopper's Case II design, over the middle 80 %
    of the stroke: its largest deviation from its least-squares line, as a share of its span there
    [%] (ch. IV §4, Fig. 4-5). Computed from the law and the rig recipe: no plant enters it."""
    from ..control.hop_energetic import desired_motion
    from ..rig.recipe import load_rig
    from ..sim.engine import build
    from ..sim.scenario import load_scenario

    sc = load_scenario("hop-case-2")  # the design of Case II, as the law flies it (no simulation)
    setup = build(sc, load_rig(sc.rig))
    half = setup.rig.cylinder.stroke_m / 2.0
    x = np.linspace(-0.8 * half, 0.8 * half, 401)
    prm = setup.controller.params
    xdd = np.array([desired_motion(float(xi), 1.0, prm)[2] for xi in x])
    line = np.polyval(np.polyfit(x, xdd, 1), x)
    return float(np.max(np.abs(xdd - line)) / np.ptp(xdd) * 100.0)


def oscillator_flow_share(sign: str) -> Callable:
    """Share of the steady cycles' samples in which chamber a's commanded mass flow is negative
    (``sign`` = "exhaust", what ch. IV A1 says its law never does) or positive ("charge") [%]."""
    def measure(res) -> float:
        t = res.column("/controller/command", "t_s")
        mdot = res.column("/controller/command", "mdot_a_kg_s")[t >= 1.0]  # after the first second's start
        if not len(mdot):
            raise ValueError("no samples after 1 s")
        return float(np.mean(mdot < 0.0 if sign == "exhaust" else mdot > 0.0)) * 100.0
    return measure


def commanded_flow_g_s(res) -> float:
    """The laws' mean commanded |mdot_a| + |mdot_b| after the first second [g/s] (Fig. 4-22's flows)."""
    t = res.column("/controller/command", "t_s")
    after = t >= 1.0
    if not after.any():
        raise ValueError("no samples after 1 s")
    return float(np.mean(np.abs(res.column("/controller/command", "mdot_a_kg_s")[after])
                         + np.abs(res.column("/controller/command", "mdot_b_kg_s")[after]))) * 1e3


def peak_force_rise(res, *lighter) -> float:
    """The smallest ratio of one run's peak contact force to the next lighter target inertia's
    (runs heaviest first): above 1 when the peak rises with m, as ch. III A3 says (17 < 23 < 44 N)."""
    peaks = [_contact(r)["contacts"][0]["peak_force_n"] for r in (*reversed(lighter), res)]
    return float(min(b / a for a, b in zip(peaks, peaks[1:])))


def free_space_error_mm(res) -> float:
    """The largest |x_d - x| of an impedance run's ramp from 0.25 s to the first contact [mm]:
    ch. III A3's "position tracking is good for all three cases" (before the wall)."""
    c = _contact(res)["contacts"][0]
    t = res.column("/rig/state", "t_s")
    x, x_d = res.column("/rig/state", "x_m"), res.column("/controller/reference", "x_d_m")
    free = (t >= 0.25) & (t < c["t_contact_s"])
    if not free.any():
        raise ValueError("contact before 0.25 s")
    return float(np.max(np.abs(x_d[free] - x[free]))) * 1e3


# "letting the piston rod slide between two pinched fingers" (ch. IV A1, line 1618): assumed a grip of
# about 10 N at a friction coefficient of 0.5, i.e. 5 N more Coulomb friction each way on the plant
PINCHED_FINGERS = ("simulated_plant.coulomb_pos_n=6.3", "simulated_plant.coulomb_neg_n=6.0")  # bimba-oscillator's 1.3 / 1.0 + 5


def _hop_claims(fig: str, case: str, line: int, scenario: str, t_hop: float, t_air: float, simulated: bool):
    """T_hop and T_air of one hopping case. The paper's simulations (§5) against our simulation: the
    issue's +-0.03 s on T_hop, +-0.04 s on T_air; its experiments (§6) against our simulation of
    that rig: +-15 % (an experiment, our reading)."""
    words = "Actual periods in simulation are" if simulated else "Actual experimental periods are"
    hop_tol = (0.03 / t_hop, "+-0.03 s (issue 10)") if simulated else (0.15, "an experiment: +-15 % (our reading)")
    air_tol = (0.04 / t_air, "+-0.04 s (issue 10)") if simulated else (0.15, "an experiment: +-15 % (our reading)")
    return [
        Claim(f"{fig}.t_hop", f"Fig. {fig[3:]}", f"{case}: steady hop period T_hop [s]",
              f"{words} T_hop = {t_hop:g} seconds", line, scenario, t_hop, "~", *hop_tol, steady_hop("t_hop_s")),
        Claim(f"{fig}.t_air", f"Fig. {fig[3:]}", f"{case}: steady flight time T_air [s]",
              f"{words} T_air = {t_air:g} seconds", line, scenario, t_air, "~", *air_tol, steady_hop("t_air_s")),
        Claim(f"{fig}.spread", f"Fig. {fig[3:]}", f"{case}: hop-to-hop spread of T_hop [%]",
              "regular hops in the figure (no number; issue 10 asks under 3 % of the simulations)", line, scenario,
              None, "report", 0.0, "no number claimed", hop_spread_percent),
        Claim(f"{fig}.bounces", f"Fig. {fig[3:]}", f"{case}: foot bounces per hop",
              "since the foot generally bounces slightly when it lands on the ground (no number)", BOUNCE_LINE,
              scenario, None, "report", 0.0,
              "no number claimed", bounces_per_hop),
    ]


BOUNCE_LINE = 1242  # ch. IV §3: the foot bounces slightly on landing, why T_3 is not T_1

ABOUT = (0.25, "'about' in the text; read as +-25 % (our reading: the paper states no band)")
EXACTLY = (0.15, "'exactly' in the text, read off a figure: +-15 % (our reading)")
READ_OFF = (0.15, "a value read off the paper's figure: +-15 % (our reading)")

CLAIMS: list[Claim] = [
    Claim("table2-1.c2", "Table 2-1", "C2 [s K^0.5/m]", "C2 = 0.156174", 406, "", 0.156174, "~", 5e-6,
          "six decimals printed", table_2_1_c2, ("pneumactl",)),
    Claim("table2-1.cm", "Table 2-1", "C_m at 5/6 bar", "C_m = 0.0309 (unchoked flow)", 395, "", 0.0309, "~", 2e-3,
          "four decimals printed", table_2_1_cm, ("pneumactl",)),
    Claim("table2-2.cf", "Table 2-2", "C_f from the catalogue point", "C_f = 0.2939", 399, "", 0.2939, "~", 5e-3,
          "the paper rounds A_v,max and the mass flow first (0.35 % low)", table_2_2_cf, ("pneumactl",)),
    Claim("table2-2.rms", "Table 2-2", "RMS of Eq. 35 vs the measured flow [l/min]",
          "the paper's own calculated column (no RMS printed)", 459, "", None, "report", 0.0, "no number claimed",
          table_2_2_rms_l_min, ("pneumactl",)),
    Claim("table2-2.paper-rms", "Table 2-2", "RMS of the paper's calculated column vs measured [l/min]",
          "computed from the table itself", 415, "", None, "report", 0.0, "no number claimed",
          table_2_2_paper_rms_l_min, ("pneumactl",)),
    Claim("fig2-3.1hz.ratio", "Fig. 2-3a", "force amplitude ratio at 1 Hz", "good force tracking (no number)", 215,
          "force-1hz", None, "report", 0.0, "no number claimed", force_response(1.0, "ratio"), ("pneumactl",)),
    Claim("fig2-3.1hz.lag", "Fig. 2-3a", "force phase lag at 1 Hz [deg]", "good force tracking (no number)", 215,
          "force-1hz", None, "report", 0.0, "no number claimed", force_response(1.0, "lag"), ("pneumactl",)),
    Claim("fig2-3.20hz.ratio", "Fig. 2-3b", "force amplitude ratio at 20 Hz", "good force tracking up to 30 Hz", 215,
          "force-20hz", None, "report", 0.0, "no number claimed", force_response(20.0, "ratio"), ("pneumactl",)),
    Claim("fig2-3.20hz.lag", "Fig. 2-3b", "force phase lag at 20 Hz [deg]", "good force tracking up to 30 Hz", 215,
          "force-20hz", None, "report", 0.0, "no number claimed", force_response(20.0, "lag"), ("pneumactl",)),
    Claim("fig2-5.error", "Fig. 2-5", "max steady-state error, 20 mm steps [mm]",
          "The steady state error of step response is within 0.1 mm", 322, "step-20mm", 0.1, "<=", 0.0,
          "'within'", max_step_error_mm),
    Claim("fig2-6.error", "Fig. 2-6", "max steady-state error, 60 mm steps [mm]",
          "The steady state error of step response is within 0.1 mm", 322, "step-60mm", 0.1, "<=", 0.0,
          "'within'", max_step_error_mm),
    Claim("fig2-6.rise", "Fig. 2-6", "10-90 % rise time, 60 mm steps [ms]",
          "The rise time (10% to 90%) is about 200 ms for step inputs from -30mm to 30 mm", 322, "step-60mm",
          200.0, "~", *ABOUT, mean_rise_ms),
    Claim("fig2-7.error", "Fig. 2-7", "max tracking error, 0.5 Hz sine [mm]",
          "For the 0.5 Hz sinusoidal input, the tracking error is within 0.7 mm", 324, "sine-0.5hz", 0.7, "<=", 0.0,
          "'within'", tracking_max_mm(0.5)),
    Claim("fig2-8.error", "Fig. 2-8", "max tracking error, 1 Hz sine [mm]",
          "For the 1 Hz sinusoidal input, the tracking error is within 1 mm", 324, "sine-1hz", 1.0, "<=", 0.0,
          "'within'", tracking_max_mm(1.0)),
    Claim("fig2-9.cpos-before", "Fig. 2-6g / 2-9f", "F_cpos estimate before the payload change [N]",
          "the positive direction Coulomb friction has changed from 4.2 N", 328, "payload-step-60mm", 4.2, "~",
          *READ_OFF, estimate_at("f_cpos_hat_n", "before")),
    Claim("fig2-9.cpos-after", "Fig. 2-9f", "F_cpos estimate after the payload change [N]", "to -2.9 N", 328,
          "payload-step-60mm", -2.9, "~", *READ_OFF, estimate_at("f_cpos_hat_n", "after")),
    Claim("fig2-9.cpos-shift", "Fig. 2-9f", "shift of F_cpos [N]",
          "The difference is 7.1 N, which is exactly the gravity compensation error", 328, "payload-step-60mm", -7.1,
          "~", *EXACTLY, estimate_at("f_cpos_hat_n", "shift")),
    Claim("fig2-9.cneg-shift", "Fig. 2-9g", "shift of F_cneg [N]",
          "from 4.1 N to 11.2 N. The difference is also 7.1 N", 328, "payload-step-60mm", 7.1, "~", *EXACTLY,
          estimate_at("f_cneg_hat_n", "shift")),
    Claim("fig2-9.error", "Fig. 2-9", "max steady-state error after the payload change [mm]",
          "The steady state error with payload disturbance is still within 0.1 mm", 328, "payload-step-60mm", 0.1,
          "<=", 0.0, "'within'", max_step_error_after_payload_mm),
    Claim("fig2-10.cpos-shift", "Fig. 2-10", "shift of F_cpos with the payload, sine [N]",
          "can well accommodate the payload disturbance (no number; the paper's run is 1 Hz, our scenario 0.5 Hz)",
          326, "payload-sine-0.5hz", None, "report", 0.0, "no number claimed", estimate_at("f_cpos_hat_n", "shift")),
    # ch. II A2: contact without force feedback (no pneumactl variant of Eq. 37-38)
    Claim("fig2-14.final-force", "Fig. 2-14", "final contact force, 1e5 N/m wall where expected [N]",
          "Contact task with 90 N desired contact force", 494, "contact-sigmoid-90n", 90.0, "~", 0.10,
          "+-10 % (issue 9)", contact_value("final_force_n"), ("pneumactl",)),
    # ch. II A3: playback of a teach-peg recording (law "paper": Z replays the taught set-point alone)
    Claim("fig2-16.x-rms", "Fig. 2-16", "X position rms error of the replay [mm]",
          "The recorded position trajectory along X direction and force profile along Z direction are accurately "
          "repeated", 509, "playback-peg", None, "report", 0.0, "no number claimed; issue 9 asks under 1 mm",
          playback_value("x_rms_error_m", 1e3)),
    Claim("fig2-16.z-force", "Fig. 2-16", "Z force rms error of the replay / the taught push's rms [%]",
          "The recorded position trajectory along X direction and force profile along Z direction are accurately "
          "repeated", 509, "playback-peg", None, "report", 0.0, "no number claimed; issue 9 asks under 10 %",
          playback_value("z_force_rms_error_ratio", 100.0)),
    # ch. III: passive impact and force control (law: Eq. 42 as printed; no pneumactl variant)
    Claim("fig3-8.final-force", "Fig. 3-8", "final contact force, k_d = 0 [N]",
          "For a desired interaction force F_d = 40N ... Experimental results are shown below in Figure 3-8", 841,
          "impact-40n", 40.0, "~", 0.10, "+-10 % (as Fig. 3-9's)", contact_value("final_force_n"), ("pneumactl",)),
    Claim("fig3-8.approach", "Fig. 3-8", "approach velocity, k_d = 0 [m/s]",
          "typical of impact experiments ... in terms of approach velocity (no number)", 841, "impact-40n", None,
          "report", 0.0, "no number claimed", contact_value("approach_velocity_m_s"), ("pneumactl",)),
    Claim("fig3-8.velocity-after", "Fig. 3-8", "mean speed 20-50 ms after the impact / approach speed [%]",
          "The velocity of the actuator suddenly drops to zero right after the impact", 843, "impact-40n", None,
          "report", 0.0, "no number claimed", velocity_after_impact_percent, ("pneumactl",)),
    Claim("lemma3.two-port", "Lemma 3, Eq. 41", "-min int s2 dt / V(0) with F_d (passive: <= 1)",
          "A pneumatic actuator controlled by a four-way proportional valve is passive with respect to the supply "
          "rate (no number: passive means the ratio stays <= 1, the storage bound of Eq. 33 / 41)", 711,
          "impact-40n-damped", None, "report", 0.0, "a proof, not a number: the bound is reported against 1",
          two_port_supply_ratio, ("pneumactl",)),
    Claim("fig3-9.final-force", "Fig. 3-9", "final contact force [N]", "the desired contact force is 40 N", 856,
          "impact-40n-damped", 40.0, "~", 0.10, "+-10 % (issue 9)", contact_value("final_force_n"), ("pneumactl",)),
    Claim("fig3-9.approach", "Fig. 3-9", "approach velocity [m/s]", "the approach velocity is appreciable at 0.15 m/s",
          856, "impact-40n-damped", 0.15, "~", *ABOUT, contact_value("approach_velocity_m_s"), ("pneumactl",)),
    Claim("fig3-9.bounces", "Fig. 3-9", "separations from the wall after the impact",
          "the passive system can suppress the impact force (no number)", 856, "impact-40n-damped", None, "report",
          0.0, "no number claimed", contact_value("bounces"), ("pneumactl",)),
    Claim("fig3-9.decay", "Fig. 3-9", "valve command decay after the impact [s]",
          "the dissipative term can almost eliminate the valve oscillations after contact", 854, "impact-40n-damped",
          None, "report", 0.0, "no number claimed", contact_value("command_decay_time_s"), ("pneumactl",)),
    Claim("fig3-8.swing-left", "Fig. 3-8", "valve command swing left at the end, k_d = 0 (last 0.25 s / first 50 ms)",
          "the valve control voltage ... oscillates for quite a long period of time after the impact", 843,
          "impact-40n", None, "report", 0.0, "no number claimed", contact_value("command_swing_left"), ("pneumactl",)),
    Claim("fig3-9.swing-left", "Fig. 3-9", "valve command swing left at the end, with k_d (last 0.25 s / first 50 ms)",
          "the dissipative term can almost eliminate the valve oscillations after contact", 854, "impact-40n-damped",
          None, "report", 0.0, "no number claimed", contact_value("command_swing_left"), ("pneumactl",)),
    # ch. III A1-A3: pressure sliding-mode and impedance control (law "paper": sgn(s) in Eq. 49)
    Claim("fig3-13.ratio", "Fig. 3-13", "chamber-a pressure amplitude ratio at 10 Hz",
          "closed-loop pressure tracking on one side of the actuator at 10 Hz (no number)", 970, "pressure-10hz",
          None, "report", 0.0, "no number claimed; issue 9 asks within 10 %", pressure_response("amplitude_ratio")),
    Claim("fig3-13.lag", "Fig. 3-13", "chamber-a pressure phase lag at 10 Hz [deg]",
          "closed-loop pressure tracking on one side of the actuator at 10 Hz (no number)", 970, "pressure-10hz",
          None, "report", 0.0, "no number claimed; issue 9 asks under 30 deg", pressure_response("phase_lag_deg")),
    Claim("fig3-14.error", "Fig. 3-14", "max position error after the first period, 1.5 Hz, +-50 mm [mm]",
          "tracking a 1.5 Hz sinusoidal motion of +-50 mm (no number)", 981, "impedance-sine-1.5hz", None, "report",
          0.0, "no number claimed; issue 9 asks under 5 mm", tracking_max_mm(1.5)),
    Claim("fig3-15.peak", "Fig. 3-15", "peak contact force, m = 0.5 kg [N]", "17 N for m = 0.5 kg", 992,
          "impedance-contact-m0.5", 17.0, "~", 0.35, "+-35 % (issue 9)", contact_value("peak_force_n")),
    Claim("fig3-16.peak", "Fig. 3-16", "peak contact force, m = 1 kg [N]", "23 N for m = 1 kg", 992,
          "impedance-contact-m1", 23.0, "~", 0.35, "+-35 % (issue 9)", contact_value("peak_force_n")),
    Claim("fig3-17.peak", "Fig. 3-17", "peak contact force, m = 2 kg [N]", "44 N for m = 2 kg", 992,
          "impedance-contact-m2", 44.0, "~", 0.35, "+-35 % (issue 9)", contact_value("peak_force_n")),
    *[Claim(f"{fig}.final", f"Fig. {fig[3:]}", f"final force / k (60 - 55.6 mm), m = {m:g} kg",
            "The final steady state contact force is not zero because there is error between the actual wall "
            "position and estimated one", 992, f"impedance-contact-m{m:g}", 1.0, "~", 0.20, "+-20 % (issue 9)",
            contact_value("final/expected", 0.0044, k))
      for fig, m, k in (("fig3-15", 0.5, 800.0), ("fig3-16", 1.0, 1600.0), ("fig3-17", 2.0, 3200.0))],
    *[Claim(f"{fig}.tracking", f"Fig. {fig[3:]}", f"max position error of the free-space ramp, m = {m:g} kg [mm]",
            "Position tracking is good for all three cases (no number)", 992, f"impedance-contact-m{m:g}", None,
            "report", 0.0, "no number claimed", free_space_error_mm)
      for fig, m in (("fig3-15", 0.5), ("fig3-16", 1.0), ("fig3-17", 2.0))],
    Claim("fig3-17.peak-trend", "Figs. 3-15 ... 3-17", "smallest ratio of the peak contact force to the next "
          "lighter target inertia's (m = 0.5, 1, 2 kg)", "the peak contact force is seen to increase as the target "
          "inertia of the system is increased (17 N for m = 0.5 kg, 23 N for m = 1 kg, and 44 N for m = 2 kg)", 992,
          "impedance-contact-m2", None, "report", 0.0,
          "no ratio claimed; above 1: rising, as the paper's 17 < 23 < 44 N (smallest ratio 1.35)", peak_force_rise,
          compares=("impedance-contact-m1", "impedance-contact-m0.5")),
    Claim("fig4-5.linearity", "Fig. 4-5", "Eq. 51's x_d''(x), middle 80 % of the stroke: largest deviation from "
          "a line [% of its span]", "is very nearly linear for a large range of positions (80% of the total "
          "stroke of the actuator)", 1358, "", None, "report", 0.0,
          "no number claimed (a straight line would be 0 %)", acceleration_profile_nonlinearity_percent,
          ("pneumactl",)),
    # ch. IV: the energetic hopper (law = "paper": Eq. 44-72 with the rig's filtered x'' and no keep-foot-down rule)
    *_hop_claims("fig4-6", "Case I, designed 0.5 / 0.3 s", 1410, "hop-case-1", 0.48, 0.26, True),
    *_hop_claims("fig4-7", "Case II, designed 0.4 / 0.2 s", 1415, "hop-case-2", 0.39, 0.18, True),
    *_hop_claims("fig4-8", "Case III, designed 0.3 / 0.1 s", 1420, "hop-case-3", 0.3, 0.09, True),
    *_hop_claims("fig4-13", "solenoid Case I, designed 0.35 / 0.1 s", 1529, "hop-solenoid-case-1", 0.36, 0.14, False),
    *_hop_claims("fig4-14", "solenoid Case II, designed 0.4 / 0.2 s", 1534, "hop-solenoid-case-2", 0.46, 0.18, False),
    *_hop_claims("fig4-15", "solenoid Case III, designed 0.45 / 0.15 s", 1539, "hop-solenoid-case-3", 0.44, 0.17,
                 False),
    Claim("fig4-9.velocity-contact", "Fig. 4-9", "Case II: rms velocity error in stance [% of the rms x_d']",
          "Velocity tracking is achieved during contact only (no number)", 1425, "hop-case-2", None, "report", 0.0,
          "no number claimed", tracking_in_contact("xdot_m_s", "xdot_d_m_s", "contact")),
    Claim("fig4-9.contact-over-flight", "Fig. 4-9", "Case II: rms velocity error in stance / in flight",
          "Velocity tracking is achieved during contact only", 1425, "hop-case-2", None, "report", 0.0,
          "no number claimed (below 1: a smaller error on the ground than in the air)",
          tracking_in_contact("xdot_m_s", "xdot_d_m_s", "contact/flight")),
    Claim("fig4-11.flow-duty", "Fig. 4-11", "Case II: share of the time either commanded flow exceeds 10 % of "
          "its peak [%]", "As seen in Figure 4-11, the required mass flow comes only in short shots (no number)",
          1439, "hop-case-2", None, "report", 0.0, "no number claimed", flow_duty_percent),
    Claim("fig4-16.velocity-contact", "Fig. 4-16", "solenoid Case II: rms velocity error in stance [% of the "
          "rms x_d']", "the velocity tracking shown in Figure 4-16 is not very accurate (no number)", 1524,
          "hop-solenoid-case-2", None, "report", 0.0, "no number claimed",
          tracking_in_contact("xdot_m_s", "xdot_d_m_s", "contact")),
    Claim("fig4-16.contact-over-flight", "Fig. 4-16", "solenoid Case II: rms velocity error in stance / in flight",
          "Velocity tracking is achieved during contact only", 1544, "hop-solenoid-case-2", None, "report", 0.0,
          "no number claimed (below 1: a smaller error on the ground than in the air)",
          tracking_in_contact("xdot_m_s", "xdot_d_m_s", "contact/flight")),
    Claim("fig4-17.pressure-contact", "Fig. 4-17", "solenoid Case II: rms P_a error in stance [% of the rms P_ad]",
          "Pressure tracking is achieved during contact only (no number)", 1549, "hop-solenoid-case-2", None,
          "report", 0.0, "no number claimed", tracking_in_contact("p_a_pa", "p_ad_pa", "contact")),
    Claim("fig4-17.contact-over-flight", "Fig. 4-17", "solenoid Case II: rms P_a error in stance / in flight",
          "Pressure tracking is achieved during contact only", 1549, "hop-solenoid-case-2", None, "report", 0.0,
          "no number claimed (below 1: a smaller error on the ground than in the air)",
          tracking_in_contact("p_a_pa", "p_ad_pa", "contact/flight")),
    Claim("fig4-21.amplitude", "Fig. 4-21", "oscillator amplitude [mm]",
          "the amplitude of oscillation was set as x_max = 40 mm ... very regular", 1618, "oscillator-450kpa", 40.0,
          "~", 0.10, "+-10 % (issue 10)", oscillation_amplitude_mm, ("pneumactl",)),
    Claim("fig4-21.period-spread", "Fig. 4-21", "oscillator cycle-to-cycle spread of the period [%]",
          "the amplitude of oscillation and period of oscillation were very regular (no number)", 1618,
          "oscillator-450kpa", None, "report", 0.0, "no number claimed", oscillation_value("steady_period_spread", 100.0),
          ("pneumactl",)),
    Claim("fig4-21.amplitude-spread", "Fig. 4-21", "oscillator cycle-to-cycle spread of the amplitude [%]",
          "the amplitude of oscillation and period of oscillation were very regular (no number)", 1618,
          "oscillator-450kpa", None, "report", 0.0, "no number claimed",
          oscillation_value("steady_amplitude_spread", 100.0), ("pneumactl",)),
    Claim("fig4-21.period", "Fig. 4-21", "oscillator steady period [s]",
          "the amplitude of oscillation and period of oscillation were very regular (no number)", 1618,
          "oscillator-450kpa", None, "report", 0.0, "no number claimed", oscillation_value("steady_period_s"),
          ("pneumactl",)),
    Claim("fig4-21.air-per-cycle", "Fig. 4-21", "oscillator air drawn from the supply per cycle [g]",
          "the figure (no number)", 1618, "oscillator-450kpa", None, "report", 0.0, "no number claimed",
          oscillation_value("air_per_cycle_g"), ("pneumactl",)),
    Claim("fig4-22.commanded-flow", "Fig. 4-22", "oscillator: the laws' mean commanded abs(mdot_a) + abs(mdot_b) [g/s]",
          "Controlled mass flow rates for chamber a and b (the figure; no number)", 1630, "oscillator-450kpa", None,
          "report", 0.0, "no number claimed", commanded_flow_g_s, ("pneumactl",)),
    *[Claim(f"fig4-21.pinched-{key}", "Fig. 4-21", f"oscillator with the rod pinched (+5 N Coulomb each way): {what}",
            "when the system was subject to an external disturbance, such as letting the piston rod slide between "
            "two pinched fingers, the amplitude and frequency of oscillation remained quite accurate with higher "
            "resulting commanded mass flow rates" + ("" if value else " (no number)"), 1618, "oscillator-450kpa",
            value, "~" if value else "report", 0.10 if value else 0.0,
            "as fig4-21.amplitude: +-10 % (issue 10)" if value else "no number claimed; compare the undisturbed row",
            measure, ("pneumactl",), PINCHED_FINGERS)
      for key, what, value, measure in (
          ("amplitude", "amplitude [mm]", 40.0, oscillation_amplitude_mm),
          ("period", "steady period [s]", None, oscillation_value("steady_period_s")),
          ("air-per-cycle", "air drawn from the supply per cycle [g]", None, oscillation_value("air_per_cycle_g")),
          ("commanded-flow", "the laws' mean commanded abs(mdot_a) + abs(mdot_b) [g/s]", None, commanded_flow_g_s))],
    Claim("fig4-22.exhaust-share", "Fig. 4-22", "oscillator: share of samples chamber a's law exhausts [%]",
          "the mass flow rate from the pressure control law was only executed for positive mass flow rates given "
          "the leakage present in the system", 1625, "oscillator-450kpa", None, "report", 0.0,
          "no number claimed ('only ... positive' would be 0 %)",
          oscillator_flow_share("exhaust"), ("pneumactl",)),
    Claim("fig4-22.charge-share", "Fig. 4-22", "oscillator: share of samples chamber a is charged [%]",
          "Controlled mass flow rates for chamber a and b (the figure; no number)", 1630, "oscillator-450kpa", None,
          "report", 0.0, "no number claimed", oscillator_flow_share("charge"), ("pneumactl",)),
    Claim("fig4-14.apex-spread", "Fig. 4-14", "solenoid Case II: hop-to-hop spread of the housing apex [%]",
          "the total conservative energy is still compensated during contact, this is verified by the consistent "
          "hopping height shown in the position trajectories (no number)", 1524, "hop-solenoid-case-2", None,
          "report", 0.0, "no number claimed; issue 21 reads 'consistent' as under 15 %",
          hop_value("steady_apex_spread", 100.0)),
]


def find(ids: list[str]) -> list[Claim]:
    """Claims by id or by figure prefix (`fig2-9`, `table2-2`); all when none given."""
    from ..errors import UsageError

    if not ids:
        return list(CLAIMS)
    out = []
    for i in ids:
        hit = [c for c in CLAIMS if c.id == i or c.id.startswith(i.lower().rstrip(".") + ".")]
        if not hit:
            raise UsageError(f"no claim {i!r} (pneumactl paper list shows them)")
        out += [c for c in hit if c not in out]
    return out
