"""Strict unit suffixes for recipe keys and table columns.

A recipe writes a quantity as ``<name>_<unit> = number`` (``bore_mm = 16``,
``supply_pressure_barg = 6``); this module is the one place that knows how each
suffix converts to SI.  A suffix of the wrong dimension is an error, never a guess.

Chosen over `pint`: recipe keys carry their unit in the name (the project's log
and JSON convention), so all that is needed is a table of ~40 suffixes with a
scale and offset; pint would add an import and a parser for strings we do not use.
"""

from __future__ import annotations

from dataclasses import dataclass

# Standard atmosphere, used only to turn gauge units (barg, psig, ...) into absolute
# pressure.  Rig recipes state their own ambient pressure for the physics.
P_STANDARD_ATM_PA = 101_325.0


@dataclass(frozen=True)
class Unit:
    suffix: str
    dimension: str
    scale: float  # SI = value * scale + offset
    offset: float = 0.0


_BAR = 1e5
_PSI = 6894.757293168
_INCH = 0.0254
_LB = 0.45359237
_LBF = 4.4482216152605

_UNITS = [
    # length
    Unit("m", "length", 1.0),
    Unit("mm", "length", 1e-3),
    Unit("cm", "length", 1e-2),
    Unit("um", "length", 1e-6),
    Unit("in", "length", _INCH),
    # area
    Unit("m2", "area", 1.0),
    Unit("cm2", "area", 1e-4),
    Unit("mm2", "area", 1e-6),
    Unit("in2", "area", _INCH**2),
    # volume
    Unit("m3", "volume", 1.0),
    Unit("l", "volume", 1e-3),
    Unit("cm3", "volume", 1e-6),
    Unit("mm3", "volume", 1e-9),
    Unit("in3", "volume", _INCH**3),
    # mass
    Unit("kg", "mass", 1.0),
    Unit("g", "mass", 1e-3),
    Unit("lb", "mass", _LB),
    # force
    Unit("n", "force", 1.0),
    Unit("lbf", "force", _LBF),
    # absolute pressure
    Unit("pa", "pressure", 1.0),
    Unit("kpa", "pressure", 1e3),
    Unit("mpa", "pressure", 1e6),
    Unit("bar", "pressure", _BAR),
    Unit("psi", "pressure", _PSI),
    # gauge pressure: converted to absolute with the standard atmosphere
    Unit("pag", "pressure", 1.0, P_STANDARD_ATM_PA),
    Unit("kpag", "pressure", 1e3, P_STANDARD_ATM_PA),
    Unit("barg", "pressure", _BAR, P_STANDARD_ATM_PA),
    Unit("psig", "pressure", _PSI, P_STANDARD_ATM_PA),
    # time, frequency
    Unit("s", "time", 1.0),
    Unit("ms", "time", 1e-3),
    Unit("us", "time", 1e-6),
    Unit("hz", "frequency", 1.0),
    Unit("khz", "frequency", 1e3),
    # electrical
    Unit("v", "voltage", 1.0),
    Unit("mv", "voltage", 1e-3),
    # temperature
    Unit("k", "temperature", 1.0),
    Unit("degc", "temperature", 1.0, 273.15),
    # mechanics
    Unit("m_s", "velocity", 1.0),
    Unit("mm_s", "velocity", 1e-3),
    Unit("n_s_m", "damping", 1.0),
    Unit("n_m", "stiffness", 1.0),
    Unit("n_mm", "stiffness", 1e3),
    # flows
    Unit("kg_s", "mass_flow", 1.0),
    Unit("g_s", "mass_flow", 1e-3),
    Unit("m3_s", "volume_flow", 1.0),
    Unit("l_min", "volume_flow", 1e-3 / 60.0),
    # ISO 6358 sonic conductance: m^3/(s Pa); datasheets use dm^3/(s bar)
    Unit("m3_s_pa", "sonic_conductance", 1.0),
    Unit("l_s_bar", "sonic_conductance", 1e-3 / _BAR),
    # thermodynamics
    Unit("j_kg_k", "gas_constant", 1.0),
    Unit("kg_m3", "density", 1.0),
    Unit("m_v", "length_per_volt", 1.0),
    Unit("mm_v", "length_per_volt", 1e-3),
    Unit("j", "energy", 1.0),
    # a loop gain in time per length (the hop-height servo: seconds of thrust per metre of height)
    Unit("s_m", "time_per_length", 1.0),
    Unit("ms_mm", "time_per_length", 1.0),
]

UNITS: dict[str, Unit] = {u.suffix: u for u in _UNITS}

# The SI suffix each dimension is reported in (log fields, JSON keys, `rigs show`).
SI_SUFFIX = {
    "length": "m",
    "area": "m2",
    "volume": "m3",
    "mass": "kg",
    "force": "n",
    "pressure": "pa",
    "time": "s",
    "frequency": "hz",
    "voltage": "v",
    "temperature": "k",
    "velocity": "m_s",
    "damping": "n_s_m",
    "stiffness": "n_m",
    "mass_flow": "kg_s",
    "volume_flow": "m3_s",
    "sonic_conductance": "m3_s_pa",
    "gas_constant": "j_kg_k",
    "density": "kg_m3",
    "length_per_volt": "m_v",
    "time_per_length": "s_m",
    "energy": "j",
}


def units_of(dimension: str) -> list[str]:
    """All suffixes accepted for a dimension, for error messages."""
    return [u.suffix for u in _UNITS if u.dimension == dimension]


def to_si(value: float, suffix: str) -> float:
    unit = UNITS[suffix]
    return value * unit.scale + unit.offset


def from_si(value: float, suffix: str) -> float:
    unit = UNITS[suffix]
    return (value - unit.offset) / unit.scale


def split_suffix(key: str, bases: set[str]) -> tuple[str, str] | None:
    """Split ``bore_mm`` into (``bore``, ``mm``) given the known base names.

    The longest base that is followed by ``_`` wins, so ``dead_volume_a_cm3``
    splits as (``dead_volume_a``, ``cm3``).  Returns None when no base matches.
    """
    best = None
    for base in bases:
        if key.startswith(base + "_") and (best is None or len(base) > len(best)):
            best = base
    if best is None:
        return None
    return best, key[len(best) + 1 :]


# How an SI suffix is written for a person to read (tables; JSON keeps the suffix itself).
_SYMBOLS = {
    "m": "m", "m2": "m²", "m3": "m³", "kg": "kg", "n": "N", "pa": "Pa", "s": "s", "hz": "Hz",
    "v": "V", "k": "K", "m_s": "m/s", "m_s2": "m/s²", "n_s_m": "N s/m", "n_m": "N/m",
    "kg_s": "kg/s", "m3_s": "m³/s", "m3_s_pa": "m³/(s Pa)", "j_kg_k": "J/(kg K)",
    "kg_m3": "kg/m³", "m_v": "m/V", "s_m": "s/m", "j": "J", "w": "W", "deg": "deg", "pct": "%",
}


def unit_symbol(suffix: str) -> str:
    """`n_s_m` -> `N s/m`, `pa` -> `Pa`: the unit as printed, never a lowercased suffix."""
    return _SYMBOLS.get(suffix, suffix)
