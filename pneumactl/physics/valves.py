"""Valve models: a proportional spool valve of the Festo MPYE kind and 3-position
on/off solenoid valves.

Proportional valve (ch. II Addendum A1): the command voltage moves the spool
linearly (5 V closed, 10 V fully open, 0 V fully open the other way); the spool
edge uncovers round ports, so the orifice area is a circular segment per port
(Table 2-2, column 3).  The signed area follows Eq. (6)-(8), ch. II: positive
connects supply to chamber a (and chamber b to exhaust on a 4-way valve).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .iso6358 import iso6358_mass_flow
from .orifice import chamber_mass_flow


def round_port_open_area(opening_m, port_diameter_m: float):
    """Area [m^2] of a round port of diameter d uncovered by a straight edge moved
    ``opening`` across it: the circular segment r^2 acos((r-x)/r) - (r-x) sqrt(2rx - x^2)."""
    r = port_diameter_m / 2.0
    x = np.clip(np.asarray(opening_m, dtype=float), 0.0, 2.0 * r)
    a = r**2 * np.arccos((r - x) / r) - (r - x) * np.sqrt(np.clip(2.0 * r * x - x**2, 0.0, None))
    return a if a.ndim else float(a)


class _SpoolFlows:
    """Flow through the orifice a spool opens; needs ``discharge_coefficient``."""

    discharge_coefficient: float

    def four_way_mass_flows(self, area_m2, p_a_pa, p_b_pa, p_supply_pa, p_atm_pa, temperature_k):
        """(mdot_a, mdot_b) [kg/s] into each chamber of a 4-way valve, Eq. (6)-(8), ch. II."""
        cf = self.discharge_coefficient
        mdot_a = chamber_mass_flow(area_m2, p_a_pa, p_supply_pa, p_atm_pa, cf, temperature_k)  # Eq. (6), ch. II
        mdot_b = chamber_mass_flow(-np.asarray(area_m2), p_b_pa, p_supply_pa, p_atm_pa, cf, temperature_k)  # Eq. (7), ch. II
        return mdot_a, mdot_b

    def three_way_mass_flow(self, area_m2, p_pa, p_supply_pa, p_atm_pa, temperature_k):
        """mdot [kg/s] into the one chamber served by a valve used as 3-way (ch. III A1, ch. IV A1)."""
        return chamber_mass_flow(area_m2, p_pa, p_supply_pa, p_atm_pa,
                                 self.discharge_coefficient, temperature_k)  # Eq. (50), ch. III


@dataclass(frozen=True)
class ProportionalValve(_SpoolFlows):
    """A proportional spool valve driven by a voltage (MPYE-5-...-010-B kind)."""

    model: str
    port_diameter_m: float  # ch. II A1: "nominal bore size is 2mm (diameter)"
    port_count: int  # ch. II A1: "two holes for charging and discharging"
    null_voltage_v: float  # 5 V: spool centred, valve closed
    min_voltage_v: float  # 0 V
    max_voltage_v: float  # 10 V
    spool_gain_m_v: float  # spool travel per volt from null (2 mm / 5 V)
    discharge_coefficient: float  # Cf of Eq. (9), ch. II
    spool_offset_m: float = 0.0  # spool displacement at the null voltage (null error)
    spool_time_constant_s: float = 0.0  # first-order spool lag; 0 = ideal (ch. II A1)
    spool_bandwidth_hz: float = 0.0  # a second-order spool (datasheet bandwidth and damping); 0 = none
    spool_damping: float = 0.0

    @property
    def max_area_m2(self) -> float:
        return self.port_count * math.pi * self.port_diameter_m**2 / 4.0

    def saturate(self, u_v):
        """Command voltage clipped to the valve's input range (valve saturation)."""
        return np.clip(u_v, self.min_voltage_v, self.max_voltage_v)

    def spool_position(self, u_v):
        """Spool displacement [m] from centre for a (saturated) command voltage."""
        return (self.saturate(u_v) - self.null_voltage_v) * self.spool_gain_m_v + self.spool_offset_m

    def area_at_spool(self, spool_m):
        """Signed orifice area A_v [m^2] for a spool displacement (Table 2-2, col. 3)."""
        s = np.asarray(spool_m, dtype=float)
        a = np.sign(s) * self.port_count * round_port_open_area(np.abs(s), self.port_diameter_m)
        return a if a.ndim else float(a)

    def area(self, u_v):
        """Signed orifice area A_v [m^2] for a command voltage (no spool lag)."""
        return self.area_at_spool(self.spool_position(u_v))

    def voltage_for_area(self, area_m2):
        """Inverse of `area`: the voltage that opens a signed area (clipped to the range).

        This is the lookup of ch. II A1 ("a lookup table will be used to implement
        the nonlinear relationship between voltage and mass flow rate").
        """
        u_grid = np.linspace(self.min_voltage_v, self.max_voltage_v, 4001)
        a_grid = self.area(u_grid)
        a = np.clip(np.asarray(area_m2, dtype=float), a_grid[0], a_grid[-1])
        u = np.interp(a, a_grid, u_grid)
        return u if u.ndim else float(u)

    def spool_rate(self, spool_m, spool_cmd_m):
        """d(spool)/dt [m/s] of the optional first-order spool dynamics."""
        if self.spool_time_constant_s <= 0.0:
            raise ValueError("spool dynamics are off (spool_time_constant_s = 0)")
        return (spool_cmd_m - spool_m) / self.spool_time_constant_s



@dataclass(frozen=True)
class TabulatedValve(_SpoolFlows):
    """A proportional valve whose voltage -> area map is a measured lookup table
    (the export of ``pneumactl valve fit``; ch. II A1 uses such a table)."""

    model: str
    voltage_v: tuple[float, ...]
    area_m2: tuple[float, ...]
    discharge_coefficient: float
    null_voltage_v: float
    source: str = ""

    @property
    def min_voltage_v(self) -> float:
        return self.voltage_v[0]

    @property
    def max_voltage_v(self) -> float:
        return self.voltage_v[-1]

    @property
    def max_area_m2(self) -> float:
        return max(abs(a) for a in self.area_m2)

    def saturate(self, u_v):
        return np.clip(u_v, self.min_voltage_v, self.max_voltage_v)

    def area(self, u_v):
        a = np.interp(self.saturate(u_v), self.voltage_v, self.area_m2)
        return a if np.ndim(a) else float(a)

    def voltage_for_area(self, area_m2):
        a_grid = np.asarray(self.area_m2)
        a = np.clip(np.asarray(area_m2, dtype=float), a_grid[0], a_grid[-1])
        u = np.interp(a, a_grid, self.voltage_v)
        return u if u.ndim else float(u)


class SolenoidState(enum.IntEnum):
    """The three positions of an on/off solenoid valve (ch. IV §6, Eq. 71)."""

    EXHAUST = -1  # u_b = P_atm
    SEAL = 0  # u_b = P_b
    CHARGE = 1  # u_b = P_s


@dataclass(frozen=True)
class SolenoidValve:
    """A 3-position (charge / seal / exhaust) on/off valve with ISO 6358 flow."""

    model: str
    sonic_conductance_m3_s_pa: float
    critical_ratio: float
    subsonic_index: float = 0.5
    switching_time_s: float = 0.0

    def mass_flow(self, state, p_pa, p_supply_pa, p_atm_pa, temperature_k):
        """mdot [kg/s] into the chamber for a valve state."""
        state = SolenoidState(int(state))
        if state is SolenoidState.CHARGE:
            return iso6358_mass_flow(p_supply_pa, p_pa, self.sonic_conductance_m3_s_pa,
                                     self.critical_ratio, temperature_k, self.subsonic_index)
        if state is SolenoidState.EXHAUST:
            return -iso6358_mass_flow(p_pa, p_atm_pa, self.sonic_conductance_m3_s_pa,
                                      self.critical_ratio, temperature_k, self.subsonic_index)
        return 0.0


def linearised_valve_flows(x_v_m, p_a_pa, p_b_pa, c1_kg_s_m: float, c2_kg_s_pa: float = 0.0):
    """(mdot_a, mdot_b) of the linearised 4-way valve, Eq. (15)-(18), ch. III.

    With c2 = 0 (choked flow) this is Eq. (17)-(18): mdot = +-C1 x_v.
    """
    mdot_a = c1_kg_s_m * x_v_m - c2_kg_s_pa * p_a_pa  # Eq. (15), ch. III
    mdot_b = -c1_kg_s_m * x_v_m - c2_kg_s_pa * p_b_pa  # Eq. (16), ch. III
    return mdot_a, mdot_b
