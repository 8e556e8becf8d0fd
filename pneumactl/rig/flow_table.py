"""A valve's measured flow table (ch. II A1, Table 2-2) and the voltage -> area lookups
`valve fit --export` writes: recipe data, read by the rig recipes (`[valve] lookup`,
`[simulated_plant] valve_characteristic`), the simulated plant's valves and `valve fit`."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import BadInputFile
from ..units import UNITS, split_suffix, to_si

if TYPE_CHECKING:
    import numpy as np

LOOKUP_HEADER = "# pneumactl valve lookup"  # the first line of a lookup table


def shipped_table() -> Path:
    """The dissertation's Table 2-2 (MPYE-5-M5-010-B), shipped with pneumactl."""
    from .recipe import recipes_dir

    return recipes_dir() / "valves" / "mpye-5-m5-010-b_table-2-2.csv"


@dataclass
class FlowTable:
    path: str
    voltage_v: np.ndarray
    measured_flow_m3_s: np.ndarray
    spool_position_m: np.ndarray | None = None
    paper_area_m2: np.ndarray | None = None
    paper_mass_flow_kg_s: np.ndarray | None = None
    paper_calc_flow_m3_s: np.ndarray | None = None


# Table columns: base name -> (dimension(s) allowed, FlowTable attribute)
_COLUMNS = {
    "voltage": (("voltage",), "voltage_v"),
    "measured_flow": (("volume_flow", "mass_flow"), "measured_flow_m3_s"),
    "spool_position": (("length",), "spool_position_m"),
    "paper_orifice_area": (("area",), "paper_area_m2"),
    "paper_mass_flow": (("mass_flow",), "paper_mass_flow_kg_s"),
    "paper_calc_flow": (("volume_flow",), "paper_calc_flow_m3_s"),
}


def load_flow_table(path: str | Path, density_kg_m3: float) -> FlowTable:
    """Read a flow table CSV with unit-suffixed headers (``voltage_v``, ``measured_flow_l_min``...).

    Read once per file version: a study builds a plant per sample, and parsing the CSV each time
    was a tenth of a 5 s run's cost. The arrays are shared, so they are read-only."""
    p = Path(path)
    if not p.is_file():
        raise BadInputFile(f"{p}: no such file")
    st = p.stat()
    return _read_flow_table(str(p), st.st_mtime_ns, st.st_size, float(density_kg_m3))


@functools.lru_cache(maxsize=32)
def _read_flow_table(path: str, mtime_ns: int, size: int, density_kg_m3: float) -> FlowTable:
    import numpy as np  # (lazily: the CLI imports this module to name the shipped table)
    import pandas as pd

    p = Path(path)
    try:
        frame = pd.read_csv(p, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise BadInputFile(f"{p}: not a readable CSV table ({str(exc).splitlines()[0]})") from None
    values: dict[str, np.ndarray] = {}
    for column in frame.columns:
        split = split_suffix(str(column).strip().lower(), set(_COLUMNS))
        if split is None:
            raise BadInputFile(f"{p}: column '{column}': unknown column; expected "
                               + ", ".join(f"{b}_<unit>" for b in _COLUMNS))
        base, suffix = split
        dims, attr = _COLUMNS[base]
        unit = UNITS.get(suffix)
        if unit is None or unit.dimension not in dims:
            raise BadInputFile(f"{p}: column '{column}': unit '{suffix}' is not a {' or '.join(dims)} unit")
        data = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
        if not np.isfinite(data).all():
            row = int(np.flatnonzero(~np.isfinite(data))[0]) + 2  # the header is line 1
            raise BadInputFile(f"{p}: column '{column}', line {row}: not a finite number")
        si = to_si(data, suffix)
        if base == "measured_flow" and unit.dimension == "mass_flow":
            si = si / density_kg_m3
        values[attr] = si
    for required in ("voltage_v", "measured_flow_m3_s"):
        if required not in values:
            base = next(b for b, (_, a) in _COLUMNS.items() if a == required)
            raise BadInputFile(f"{p}: missing column {base}_<unit>")
    if len(values["voltage_v"]) < 4:
        raise BadInputFile(f"{p}: needs at least 4 rows to fit 3 parameters, has {len(values['voltage_v'])}")
    distinct = len(np.unique(values["voltage_v"]))
    if distinct < 4:
        raise BadInputFile(f"{p}: needs at least 4 different voltages to fit 3 parameters, has {distinct}")
    if not np.any(values["measured_flow_m3_s"] != 0.0):
        raise BadInputFile(f"{p}: the measured flow is zero on every row: nothing to fit")
    for array in values.values():
        array.setflags(write=False)
    return FlowTable(path=str(p), **values)


