"""What every simulated plant is: compiled kernels of one fixed signature, its state and
parameters, and the names of what it reports.

A plant module (`plant/<name>.py`) exposes ``build(rig, substeps, options) -> Plant``. Its
kernels have the signatures below; the engine's block loop is composed around them by name
(`sim.compose`) and the `sim` driver calls them directly, so adding a plant never means editing
a dispatch: the rig recipe names the module (`[rig] plant`), and the engine imports it.

Every plant's parameter vector starts with the air block (`P_S` ... `V_MIN`), so the chamber
flow law (`chamber_flow`) is one function for all of them. Valves reach a plant as one row
per chamber of ``chamber_in`` (see `plant.valve_set`): the opening, the flow law and its
coefficients.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import njit, types
from ..physics import kernels
from ..physics.iso6358 import LAMINAR_RATIO, RHO0_KG_M3, T0_K
from ..physics.orifice import flow_constants

F8, I8 = types.float64, types.int64
VEC, MAT = types.float64[::1], types.float64[:, ::1]
# advance(t, s, p, chamber_in, dt, n_sub, scratch): integrate s over dt, inputs held
ADVANCE_SIG = types.void(F8, VEC, VEC, MAT, F8, I8, MAT)
# truth(t, s, p, chamber_in, out): the /sim/truth row of state s (out[0] = t_s); a function of t, s and p
# alone (the engine records the row a measurement was taken from as the next step's truth)
TRUTH_SIG = types.void(F8, VEC, VEC, MAT, VEC)

# the air block at the start of every plant's parameters (LEAK_*: the chambers' leaks, sonic
# conductances [m^3/(s Pa)] of [simulated_plant]: chamber a and b to atmosphere, a to b across the piston)
P_S, P_ATM, TEMP, R_GAS, POLY, K_HEAT, C1, C2, CR, V_MIN, LEAK_A, LEAK_B, LEAK_AB, LEAKS, N_AIR = range(15)
# chamber_in columns: opening (signed: + charge, - exhaust), flow law, law coefficients, and the
# leak flow into the chamber [kg/s] held over the control step (`hold_leaks`)
OPENING, LAW, COEF, ISO_B, ISO_M, LEAK_IN, N_CHAMBER_IN = range(7)
LAW_ORIFICE, LAW_ISO6358 = 0.0, 1.0  # Eq. (6)-(9), ch. II (opening in m^2) | ISO 6358 (opening -1 ... 1)
ISO_CHOKED = RHO0_KG_M3 * math.sqrt(T0_K)  # q = C Pu rho0 sqrt(T0/T)
# a leak is a small sharp-edged orifice: ISO 6358 with b near the ideal nozzle's 0.528 and the default m = 0.5
LEAK_CRITICAL_RATIO = 0.5


def air_block(rig, polytropic_index: float) -> np.ndarray:
    air = rig.air
    c1, c2, cr = flow_constants(air.heat_capacity_ratio, air.gas_constant_j_kg_k)
    out = np.zeros(N_AIR)
    out[P_S], out[P_ATM], out[TEMP], out[R_GAS] = air.p_supply_pa, air.p_atm_pa, air.temperature_k, air.gas_constant_j_kg_k
    out[POLY], out[K_HEAT], out[C1], out[C2], out[CR] = polytropic_index, air.heat_capacity_ratio, c1, c2, cr
    out[V_MIN] = 1e-9  # keeps a chamber volume positive at a stop
    sp = rig.simulated_plant
    out[LEAK_A], out[LEAK_B], out[LEAK_AB] = sp.leak_a_m3_s_pa, sp.leak_b_m3_s_pa, sp.leak_across_piston_m3_s_pa
    out[LEAKS] = 1.0 if sp.leaks else 0.0  # a tight plant skips `hold_leaks`
    return out


@njit(cache=True, fastmath=True)
def _iso6358(p_up, p_down, c, b, m, temperature):
    """ISO 6358-1 mass flow [kg/s] from p_up to p_down (as `physics.iso6358.iso6358_mass_flow`)."""
    if p_up <= 0.0 or p_down >= p_up:
        return 0.0
    r = p_down / p_up
    q = c * p_up * ISO_CHOKED / math.sqrt(temperature)
    if r <= b:
        return q
    if r > LAMINAR_RATIO:
        x = (LAMINAR_RATIO - b) / (1.0 - b)
        return q * (1.0 - x * x) ** m * (1.0 - r) / (1.0 - LAMINAR_RATIO)
    x = (r - b) / (1.0 - b)
    return q * (1.0 - x * x) ** m


@njit(cache=True, fastmath=True)
def _solenoid_flow(opening, p_chamber, c_iso, b_iso, m_iso, p_supply, p_atm, temperature):
    """A solenoid: ISO 6358 through the charge (+) or exhaust (-) path, a fraction of a step open."""
    if opening > 0.0:
        if p_chamber <= p_supply:
            return opening * _iso6358(p_supply, p_chamber, c_iso, b_iso, m_iso, temperature)
        return -opening * _iso6358(p_chamber, p_supply, c_iso, b_iso, m_iso, temperature)
    if p_chamber >= p_atm:
        return opening * _iso6358(p_chamber, p_atm, c_iso, b_iso, m_iso, temperature)
    return -opening * _iso6358(p_atm, p_chamber, c_iso, b_iso, m_iso, temperature)


@njit(cache=True, fastmath=True)
def chamber_flow(cin, c, p_chamber, p):
    """Mass flow [kg/s] into chamber c at pressure p_chamber through its valve. (Small on purpose,
    so it inlines: the laws behind it take scalars, since every array a call passes costs.)"""
    opening = cin[c, OPENING]
    if opening == 0.0:  # closed (a sealed chamber, a spool at its null)
        return 0.0
    if cin[c, LAW] == LAW_ORIFICE:  # Eq. (6)-(8), ch. II with a real valve's reverse flow
        return kernels.plant_mass_flow(opening, p_chamber, p[P_S], p[P_ATM], cin[c, COEF], p[TEMP], p[K_HEAT],
                                       p[C1], p[C2], p[CR])
    return _solenoid_flow(opening, p_chamber, cin[c, COEF], cin[c, ISO_B], cin[c, ISO_M], p[P_S], p[P_ATM], p[TEMP])


@njit(cache=True, fastmath=True)
def _leak_orifice(p_up, p_down, c, temperature):
    """ISO 6358-1 mass flow [kg/s] of a leak, b = 0.5 and m = 0.5 (`_iso6358` with the power
    written as a square root: the leaks are evaluated in every derivative of a leaking plant)."""
    r = p_down / p_up
    q = c * p_up * ISO_CHOKED / math.sqrt(temperature)
    if r <= LEAK_CRITICAL_RATIO:
        return q
    if r > LAMINAR_RATIO:
        x = (LAMINAR_RATIO - LEAK_CRITICAL_RATIO) / (1.0 - LEAK_CRITICAL_RATIO)
        return q * math.sqrt(1.0 - x * x) * (1.0 - r) / (1.0 - LAMINAR_RATIO)
    x = (r - LEAK_CRITICAL_RATIO) / (1.0 - LEAK_CRITICAL_RATIO)
    return q * math.sqrt(1.0 - x * x)


@njit(cache=True, fastmath=True)
def _orifice_between(p_1, p_2, c, temperature):
    """Mass flow [kg/s] from p_1 to p_2 (negative when it runs back) through a leak of sonic
    conductance c."""
    if p_1 > p_2:
        return _leak_orifice(p_1, p_2, c, temperature)
    if p_2 > p_1:
        return -_leak_orifice(p_2, p_1, c, temperature)
    return 0.0


@njit(cache=True, fastmath=True)
def leak_flows(pa, pb, p):
    """Mass flows [kg/s] into chambers a and b through their leaks: each to atmosphere (fittings,
    the rod seal) and a to b across the piston seal. The laws know of none; ch. IV's rig leaks
    (§6: "the control of side a is compensating mostly for leakage")."""
    into_a = into_b = 0.0
    if p[LEAK_A] > 0.0:
        into_a -= _orifice_between(pa, p[P_ATM], p[LEAK_A], p[TEMP])
    if p[LEAK_B] > 0.0:
        into_b -= _orifice_between(pb, p[P_ATM], p[LEAK_B], p[TEMP])
    if p[LEAK_AB] > 0.0:
        across = _orifice_between(pa, pb, p[LEAK_AB], p[TEMP])
        into_a -= across
        into_b += across
    return into_a, into_b


@njit(cache=True, fastmath=True)
def hold_leaks(cin, c_a, c_b, pa, pb, p):
    """The leak flows into chambers c_a, c_b at the start of a control step, written into
    chamber_in and held over it as the valve openings are: a leak empties a chamber in seconds, so
    a 1 ms hold is exact to a part in 10^4, and the derivatives do not evaluate three orifices
    each (a third of a leaking hopper's time)."""
    if p[LEAKS] > 0.0:
        cin[c_a, LEAK_IN], cin[c_b, LEAK_IN] = leak_flows(pa, pb, p)


@njit(cache=True, fastmath=True)
def pressure_rate(mdot, p_chamber, volume, volume_rate, p):
    """dP/dt of a chamber, Eq. (5), ch. II / Eq. (41)-(42), ch. IV with the plant's polytropic index."""
    return (p[POLY] * p[R_GAS] * p[TEMP] * mdot - p[POLY] * p_chamber * volume_rate) / volume


@njit(cache=True, fastmath=True)
def supply_draw(mdot, opening):
    """The part of a chamber's flow that came from the supply (for m_supply_kg)."""
    return max(mdot, 0.0) if opening > 0.0 else 0.0


@njit(cache=True, fastmath=True)
def rk4_stage(s, k, h, out):
    """out = s + h k: the state an RK4 stage evaluates its derivative at."""
    for i in range(s.shape[0]):
        out[i] = s[i] + h * k[i]


@njit(cache=True, fastmath=True)
def rk4_update(s, k1, k2, k3, k4, h):
    """The classic fourth-order Runge-Kutta step from its four stage derivatives."""
    for i in range(s.shape[0]):
        s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, fastmath=True)
def stop_force(x, v, x_min, x_max, k, b):
    """A stiff one-sided spring-damper at each end of a stroke."""
    if x > x_max:
        return min(-k * (x - x_max) - b * v, 0.0)
    if x < x_min:
        return max(-k * (x - x_min) - b * v, 0.0)
    return 0.0


@dataclass
class Plant:
    """A built plant: state, parameters, kernels and what it reports."""

    name: str
    s: np.ndarray
    p: np.ndarray
    advance_kernel: object  # njit(ADVANCE_SIG)
    truth_kernel: object  # njit(TRUTH_SIG)
    truth_fields: tuple[str, ...]  # /sim/truth fields, t_s first
    chambers: tuple[str, ...]  # chamber names, in chamber_in row order ("a", "b", ...)
    substeps: int
    params: dict = field(default_factory=dict)  # what built it, for the log's parameters
    mass_index: int = -1  # the parameter a payload event changes (-1: none)
    force_index: int = -1  # the parameter an external push sets (-1: none)
    range_check: object = None  # (truth rows) -> (i, why) | None

    def __post_init__(self):
        self.scratch = np.zeros((5, len(self.s)))
        self.chamber_in = np.zeros((len(self.chambers), N_CHAMBER_IN))
        self.truth_row = np.zeros(len(self.truth_fields))

    def truth_index(self, name: str) -> int:
        return self.truth_fields.index(name) if name in self.truth_fields else -1

    def sensor_source(self, measures: str) -> int:
        """The truth column a sensor measuring ``measures`` (x, y, p_a, f_ext, ...) reads, or -1."""
        for f in self.truth_fields:
            if f == measures or f.startswith(measures + "_") and f[len(measures) + 1:] in (
                    "m", "pa", "n", "kg", "m_s"):
                return self.truth_fields.index(f)
        return -1

    def set_mass(self, mass_kg: float) -> None:
        if self.mass_index >= 0:
            self.p[self.mass_index] = mass_kg

    def set_external_force(self, force_n: float) -> None:
        if self.force_index >= 0:
            self.p[self.force_index] = force_n

    def advance(self, t_s: float, dt_s: float, substeps: int | None = None) -> None:
        self.advance_kernel(t_s, self.s, self.p, self.chamber_in, dt_s, substeps or self.substeps, self.scratch)

    def truth(self, t_s: float) -> np.ndarray:
        self.truth_kernel(t_s, self.s, self.p, self.chamber_in, self.truth_row)
        return self.truth_row


def plant_module(name: str):
    """The module of a plant named by a rig recipe (`[rig] plant`): pneumactl/plant/<name>.py, or
    the module an installed package names in the entry-point group `pneumactl.plants`. A plant
    module offers `build(rig, substeps, options) -> Plant` (see `Plant`)."""
    from importlib.metadata import entry_points

    from ..errors import UsageError
    from ..rig.recipe import PLANT_ENTRY_POINTS

    if importlib.util.find_spec(f"{__package__}.{name}") is not None:
        return importlib.import_module(f"{__package__}.{name}")
    for ep in entry_points(group=PLANT_ENTRY_POINTS):
        if ep.name == name:
            return ep.load()
    raise UsageError(f"no plant model {name!r} (pneumactl/plant/{name}.py, or an entry point of "
                     f"'{PLANT_ENTRY_POINTS}')")


def build_plant(rig, substeps: int, options: dict | None = None) -> Plant:
    """The simulated plant of a rig, at rest as the options say (scenario [plant]/[initial])."""
    return plant_module(rig.plant).build(rig, substeps, options or {})


def range_fault_from(truth_fields, checks):
    """A range check over truth rows from (field, low, high, text) limits: the first sample
    beyond one (or not finite) -> (i, why)."""
    cols = [(truth_fields.index(f), lo, hi, text) for f, lo, hi, text in checks]

    def check(truth: np.ndarray):
        # every block of every run passes: first its reductions alone (no temporaries; a NaN or an
        # infinity anywhere makes the sum, or a column's extreme, fail its test), the rows only then
        if truth.size == 0 or (math.isfinite(truth.sum()) and all(
                truth[:, col].min() >= lo and truth[:, col].max() <= hi for col, lo, hi, _ in cols)):
            return None
        bad = ~np.isfinite(truth).all(axis=1)
        for col, lo, hi, _ in cols:
            bad |= ~((truth[:, col] >= lo) & (truth[:, col] <= hi))
        hits = np.flatnonzero(bad)
        if hits.size == 0:
            return None
        i = int(hits[0])
        row = truth[i]
        why = "a state of the plant is not finite"
        if np.isfinite(row).all():
            for col, lo, hi, text in cols:
                if not lo <= row[col] <= hi:
                    why = text(row[col])
                    break
        return i, f"the plant left its physical range at t = {row[0]:.3f} s: {why}"

    return check
