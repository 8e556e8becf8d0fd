"""Rig and valve recipes: where they live, what they must say, and the frozen
parameters built from them.

A rig is named (``festo-slt16``) or given as a path to a user's own TOML file;
both go through the same validation.
"""

from __future__ import annotations

import functools
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RecipeError
from ..physics.constants import G_M_S2
from ..physics.cylinder import CylinderGeometry
from ..physics.valves import ProportionalValve, SolenoidState, SolenoidValve, TabulatedValve
from .schema import C, Entry, I, N, Q, S, Section, non_negative, positive, read_plain, read_recipe, read_toml, within

# --- where recipes live -------------------------------------------------------


@functools.lru_cache(maxsize=1)
def recipes_dir() -> Path:
    """The shipped recipes: inside the installed package, or the checkout's top level."""
    here = Path(__file__).resolve().parent.parent
    installed = here / "recipes"
    if installed.is_dir():
        return installed
    return here.parent / "recipes"


def _resolve(name_or_path: str | Path, kind: str) -> Path:
    """A recipe name (``festo-slt16``) or a path to a TOML file."""
    text = str(name_or_path)
    candidate = Path(text).expanduser()
    if text.endswith(".toml") or "/" in text or candidate.is_file():
        return candidate
    path = recipes_dir() / kind / f"{text}.toml"
    if not path.is_file():
        known = ", ".join(list_names(kind)) or "none"
        raise RecipeError(text, "", f"no such {kind[:-1]} recipe (shipped: {known}; or give a path to a .toml file)")
    return path


def list_names(kind: str) -> list[str]:
    folder = recipes_dir() / kind
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


# --- schemas ------------------------------------------------------------------

_PROPORTIONAL = Section((
    S("model"), C("kind", ["proportional"]), S("source"),
    within("port_diameter", "length", 1e-5, 0.2, "0.01 ... 200 mm"),
    I("port_count", check=lambda v: v >= 1, check_text="a positive"),
    Q("null_voltage", "voltage"), Q("min_voltage", "voltage"), Q("max_voltage", "voltage"),
    positive("spool_travel", "length"),
    positive("nominal_flow", "volume_flow"),
    positive("nominal_p_up", "pressure"), positive("nominal_p_down", "pressure"),
    positive("nominal_temperature", "temperature"), positive("reference_density", "density"),
    N("discharge_coefficient", required=False, check=lambda v: 0.0 < v <= 1.5, check_text="a positive"),
    Q("spool_offset", "length", required=False),
    non_negative("spool_time_constant", "time", required=False),
    positive("spool_bandwidth", "frequency", required=False),  # with spool_damping: a second-order spool
    N("spool_damping", required=False, check=lambda v: v > 0.0, check_text="a positive"),
))

_SOLENOID = Section((
    S("model"), C("kind", ["solenoid"]), S("source"),
    positive("sonic_conductance", "sonic_conductance"),
    N("critical_ratio", check=lambda v: 0.0 < v < 1.0, check_text="a (0, 1)"),
    N("subsonic_index", check=lambda v: v > 0.0, check_text="a positive"),
    non_negative("switching_time", "time"),
))

_SENSOR_DIMENSIONS = {"position": "length", "pressure": "pressure", "force": "force"}

RIG_SCHEMA: dict[str, Section] = {
    "rig": Section((
        S("name"), S("title"), S("source"), C("orientation", ["vertical-up", "vertical-down", "horizontal"]),
        within("control_rate", "frequency", 1.0, 1e5, "1 Hz ... 100 kHz"),
        N("polytropic_index", check=lambda v: v >= 1.0, check_text="a >= 1"),
        S("chapter", required=False),
        S("plant", required=False),  # the plant model, pneumactl/plant/<plant>.py (default: cylinder)
    )),
    "air": Section((
        within("supply_pressure", "pressure", 1e3, 1e8, "1 kPa ... 1000 bar"),
        within("atmosphere", "pressure", 1e3, 1e6, "1 kPa ... 10 bar"),
        within("temperature", "temperature", 100.0, 1000.0, "100 ... 1000 K"),
        within("gas_constant", "gas_constant", 10.0, 1e5, "10 ... 100000 J/(kg K)"),
        N("heat_capacity_ratio", check=lambda v: v > 1.0, check_text="a > 1"),
    )),
    "cylinder": Section((
        S("model"), within("bore", "length", 1e-3, 1.0, "1 mm ... 1 m"),
        within("rod", "length", 1e-4, 1.0, "0.1 mm ... 1 m"),
        within("stroke", "length", 1e-3, 20.0, "1 mm ... 20 m"),
        within("dead_volume_a", "volume", 0.0, 1.0, "0 ... 1 m3"),
        within("dead_volume_b", "volume", 0.0, 1.0, "0 ... 1 m3"),
    )),
    "load": Section((
        within("moving_mass", "mass", 1e-4, 1e5, "0.1 g ... 100 t"),
        within("payload_mass", "mass", 0.0, 1e5, "0 ... 100 t"),
        within("foot_mass", "mass", 1e-4, 1e5, "0.1 g ... 100 t", required=False),
    )),
    "friction": Section((
        C("model", ["asymmetric", "stribeck", "stribeck-asymmetric", "none"]),
        non_negative("viscous", "damping"),
        non_negative("coulomb_pos", "force", required=False), non_negative("coulomb_neg", "force", required=False),
        non_negative("coulomb", "force", required=False), non_negative("stribeck", "force", required=False),
        positive("stribeck_velocity", "velocity", required=False),
    )),
    "axis_z": Section((  # a second, vertical cylinder (the 2-DOF arm of ch. II A3)
        S("model"), within("bore", "length", 1e-3, 1.0, "1 mm ... 1 m"),
        within("rod", "length", 1e-4, 1.0, "0.1 mm ... 1 m"),
        within("stroke", "length", 1e-3, 20.0, "1 mm ... 20 m"),
        within("dead_volume_a", "volume", 0.0, 1.0, "0 ... 1 m3"),
        within("dead_volume_b", "volume", 0.0, 1.0, "0 ... 1 m3"),
        within("moving_mass", "mass", 1e-4, 1e5, "0.1 g ... 100 t"),
        non_negative("viscous", "damping"), non_negative("coulomb", "force"),
    ), required=False),
    "end_stops": Section((positive("stiffness", "stiffness"), non_negative("damping", "damping"))),
    "ground": Section((positive("stiffness", "stiffness"), non_negative("damping", "damping")), required=False),
    "valve": Section((
        S("name"), S("model"), C("connection", ["4-way", "3-way-a", "3-way-b"]), S("driver"),
        S("channel", required=False), S("charge_line", required=False), S("exhaust_line", required=False),
        Q("safe_voltage", "voltage", required=False),
        C("safe_state", ["seal", "exhaust", "charge"], required=False),
        S("lookup", required=False),
        C("axis", ["x", "z"], required=False),  # the cylinder it drives on a 2-DOF rig (default x)
    ), many="array"),
    "sensors": Section((
        C("quantity", list(_SENSOR_DIMENSIONS)), S("measures"), S("model"), S("driver"), S("channel"),
        Q("volts_low", "voltage"), Q("volts_high", "voltage"),
        Q("value_low", dimension_from="quantity"), Q("value_high", dimension_from="quantity"),
        I("adc_bits", check=lambda v: 1 <= v <= 32, check_text="1-32"),
        Q("adc_low", "voltage"), Q("adc_high", "voltage"),
        non_negative("noise_rms", "voltage"),
    ), many="named", dimension_map=_SENSOR_DIMENSIONS),
    "filters": Section((
        positive("velocity_cutoff", "frequency"), positive("acceleration_cutoff", "frequency"),
    )),
    "daq": Section((
        S("analog_input_driver"), S("analog_input_board"),
        S("analog_output_driver", required=False), S("analog_output_board", required=False),
        S("digital_output_driver", required=False), S("digital_output_board", required=False),
    )),
    "simulated_plant": Section((
        N("polytropic_index", required=False, check=lambda v: v >= 1.0, check_text="a >= 1"),
        S("valve_characteristic", required=False),
        within("spool_time_constant", "time", 0.0, 1.0, "0 ... 1 s", required=False),
        # the plant's own friction, in [friction]'s terms ("law": [friction]'s, which the laws know)
        C("friction_model", ["asymmetric", "stribeck", "stribeck-asymmetric", "none", "law"], required=False),
        non_negative("viscous", "damping", required=False),
        non_negative("coulomb_pos", "force", required=False), non_negative("coulomb_neg", "force", required=False),
        non_negative("coulomb", "force", required=False), non_negative("stribeck", "force", required=False),
        positive("stribeck_velocity", "velocity", required=False),
        # leaks (ISO 6358 sonic conductances): chamber a and b to atmosphere, a to b across the piston
        within("leak_a", "sonic_conductance", 0.0, 1e-6, "0 ... 100 l/(s bar)", required=False),
        within("leak_b", "sonic_conductance", 0.0, 1e-6, "0 ... 100 l/(s bar)", required=False),
        within("leak_across_piston", "sonic_conductance", 0.0, 1e-6, "0 ... 100 l/(s bar)", required=False),
        positive("ground_stiffness", "stiffness", required=False),  # the floor under a hopper's foot
        non_negative("ground_damping", "damping", required=False),
        within("dead_volume_a", "volume", 0.0, 1.0, "0 ... 1 m3", required=False),  # the plant's plumbing
        within("dead_volume_b", "volume", 0.0, 1.0, "0 ... 1 m3", required=False),
        N("valve_flow_scale", required=False, check=lambda v: 0.05 <= v <= 20.0, check_text="a 0.05 ... 20 x"),
        # a proportional valve's null error: its spool is centred at the law's null + this (every such valve)
        within("valve_null_offset", "voltage", -2.0, 2.0, "-2 ... 2 V", required=False),
        # what each sensor reads beyond its recipe's calibration (the sensor of x, y, P_a, P_b)
        within("sensor_offset_x", "length", -0.1, 0.1, "-100 ... 100 mm", required=False),
        within("sensor_offset_y", "length", -0.1, 0.1, "-100 ... 100 mm", required=False),
        within("sensor_offset_p_a", "pressure", -1e5, 1e5, "-1 ... 1 bar", required=False),
        within("sensor_offset_p_b", "pressure", -1e5, 1e5, "-1 ... 1 bar", required=False),
        within("payload_mass", "mass", 0.0, 1e5, "0 ... 100 t", required=False),  # what the plant really carries
        non_negative("axis_z_viscous", "damping", required=False),  # a 2-DOF rig's Z slide
        non_negative("axis_z_coulomb", "force", required=False),
        non_negative("axis_z_stribeck", "force", required=False),
        positive("axis_z_stribeck_velocity", "velocity", required=False),
    ), required=False),
    "limits": Section((
        Q("x_min", "length"), Q("x_max", "length"), positive("p_max", "pressure"),
        positive("f_max", "force", required=False),
        positive("f_contact_max", "force", required=False),  # a load cell's contact force (default: f_max)
        non_negative("contact_overload", "time", required=False),  # how long the contact force may stay beyond it
        Q("y_min", "length", required=False), Q("y_max", "length", required=False),  # the hopper's foot
        Q("z_min", "length", required=False), Q("z_max", "length", required=False),  # a 2-DOF rig's Z axis
        I("max_consecutive_late_cycles", check=lambda v: v >= 1, check_text="a positive"),
        I("max_stuck_cycles", check=lambda v: v >= 2, check_text="a >= 2"),
    )),
}

# --- parameters ---------------------------------------------------------------


@dataclass(frozen=True)
class AirSupply:
    p_supply_pa: float
    p_atm_pa: float
    temperature_k: float
    gas_constant_j_kg_k: float
    heat_capacity_ratio: float
    polytropic_index: float  # 1 isothermal (ch. II, III) ... gamma adiabatic (ch. IV)


@dataclass(frozen=True)
class Load:
    moving_mass_kg: float
    payload_mass_kg: float
    foot_mass_kg: float | None  # the hopper's piston, rod and foot (ch. IV: m)

    @property
    def total_mass_kg(self) -> float:
        return self.moving_mass_kg + self.payload_mass_kg


@dataclass(frozen=True)
class Friction:
    model: str  # "asymmetric" (Eq. 2, ch. II), "stribeck" (Eq. 1, ch. II), "stribeck-asymmetric" (both) or "none"
    viscous_n_s_m: float
    coulomb_pos_n: float = 0.0
    coulomb_neg_n: float = 0.0
    coulomb_n: float = 0.0
    stribeck_n: float = 0.0
    stribeck_velocity_m_s: float = math.inf


@dataclass(frozen=True)
class Contact:
    stiffness_n_m: float
    damping_n_s_m: float


@dataclass(frozen=True)
class ValveBinding:
    name: str
    connection: str  # "4-way", "3-way-a", "3-way-b"
    valve: ProportionalValve | TabulatedValve | SolenoidValve
    driver: str
    channel: str | None
    charge_line: str | None
    exhaust_line: str | None
    safe_voltage_v: float | None
    safe_state: SolenoidState | None
    valve_entries: tuple[Entry, ...] = field(repr=False, default=())  # the valve recipe's values
    axis: str = "x"  # the cylinder it drives ("z": the second axis of a 2-DOF rig)

    @property
    def is_solenoid(self) -> bool:
        return self.safe_state is not None

    @property
    def command_field(self) -> str:
        """Its field in /controller/command: volts or a solenoid state."""
        return f"s_{self.name}" if self.is_solenoid else f"u_{self.name}_v"

    @property
    def safe_command(self) -> float:
        """What it is sent to be safe: the recipe's closed voltage, or its solenoid state."""
        return float(int(self.safe_state)) if self.is_solenoid else float(self.safe_voltage_v)


@dataclass(frozen=True)
class Sensor:
    name: str
    quantity: str  # position | pressure | force
    measures: str  # x, y, p_a, p_b, f_ext
    model: str
    driver: str
    channel: str
    volts_low_v: float
    volts_high_v: float
    value_low: float  # SI
    value_high: float
    adc_bits: int
    adc_low_v: float
    adc_high_v: float
    noise_rms_v: float

    @property
    def si_per_volt(self) -> float:
        return (self.value_high - self.value_low) / (self.volts_high_v - self.volts_low_v)

    def to_si(self, volts):
        return self.value_low + (volts - self.volts_low_v) * self.si_per_volt

    def to_volts(self, value):
        return self.volts_low_v + (value - self.value_low) / self.si_per_volt

    @property
    def lsb_v(self) -> float:
        return (self.adc_high_v - self.adc_low_v) / 2**self.adc_bits


@dataclass(frozen=True)
class Filters:
    """First-order differentiating filters for velocity and acceleration (ch. II §5)."""

    velocity_cutoff_hz: float
    acceleration_cutoff_hz: float


@dataclass(frozen=True)
class Limits:
    x_min_m: float
    x_max_m: float
    p_max_pa: float
    f_max_n: float | None
    max_consecutive_late_cycles: int
    max_stuck_cycles: int  # identical readings in a row that count as a dead sensor
    y_min_m: float | None = None  # the hopper's foot (ch. IV: y = 0 on the ground)
    y_max_m: float | None = None
    z_min_m: float | None = None  # a 2-DOF rig's Z axis
    z_max_m: float | None = None
    f_contact_max_n: float | None = None  # the load cell's contact force; None: f_max_n
    contact_overload_s: float = 0.0  # the contact force may stay beyond f_contact_max this long (an impact's spike)


@dataclass(frozen=True)
class Rig:
    name: str
    title: str
    source: str
    path: str
    orientation: str
    control_rate_hz: float
    cylinder_model: str
    cylinder: CylinderGeometry
    air: AirSupply
    load: Load
    friction: Friction
    end_stops: Contact
    ground: Contact | None
    valves: tuple[ValveBinding, ...]
    sensors: dict[str, Sensor]
    daq: dict[str, str]
    filters: Filters
    limits: Limits
    entries: tuple[Entry, ...] = field(repr=False, default=())
    simulated_plant: "SimulatedPlant" = field(default_factory=lambda: SimulatedPlant())
    plant: str = "cylinder"  # the plant model: pneumactl/plant/<plant>.py
    axis_z: "AxisZ | None" = None  # the vertical axis of a 2-DOF rig

    @property
    def plant_friction(self) -> Friction:
        """The simulated plant's friction: [simulated_plant]'s, else [friction] (what the laws know)."""
        return self.simulated_plant.friction or self.friction

    @property
    def plant_cylinder(self) -> CylinderGeometry:
        """The simulated plant's cylinder: [cylinder] with [simulated_plant]'s dead volumes."""
        sp, c = self.simulated_plant, self.cylinder
        if sp.dead_volume_a_m3 is None and sp.dead_volume_b_m3 is None:
            return c
        return CylinderGeometry(c.bore_m, c.rod_m, c.stroke_m,
                                c.dead_volume_a_m3 if sp.dead_volume_a_m3 is None else sp.dead_volume_a_m3,
                                c.dead_volume_b_m3 if sp.dead_volume_b_m3 is None else sp.dead_volume_b_m3)

    @property
    def plant_mass_kg(self) -> float:
        """What the simulated plant's cylinder moves: [load] with [simulated_plant]'s payload."""
        sp = self.simulated_plant
        return self.load.moving_mass_kg + (self.load.payload_mass_kg if sp.payload_mass_kg is None else sp.payload_mass_kg)

    @property
    def plant_ground(self) -> "Contact | None":
        """The floor the simulated plant stands on: [simulated_plant] ground_*, else [ground]."""
        sp, g = self.simulated_plant, self.ground
        if g is None or (sp.ground_stiffness_n_m is None and sp.ground_damping_n_s_m is None):
            return g
        return Contact(g.stiffness_n_m if sp.ground_stiffness_n_m is None else sp.ground_stiffness_n_m,
                       g.damping_n_s_m if sp.ground_damping_n_s_m is None else sp.ground_damping_n_s_m)

    @property
    def gravity_m_s2(self) -> float:
        """Magnitude of gravity along the axis: 9.81 for a vertical rig, 0 for a horizontal one."""
        return 0.0 if self.orientation == "horizontal" else G_M_S2

    @property
    def gravity_along_x_m_s2(self) -> float:
        """Signed gravity along +x: negative when +x points up ("vertical-up")."""
        return {"vertical-up": -G_M_S2, "vertical-down": G_M_S2}.get(self.orientation, 0.0)


@dataclass(frozen=True)
class AxisZ:
    """The second (vertical) cylinder of a 2-DOF rig and the mass it carries."""

    model: str
    cylinder: CylinderGeometry
    moving_mass_kg: float
    viscous_n_s_m: float
    coulomb_n: float


@dataclass(frozen=True)
class SimulatedPlant:
    """What the embedded simulated rig is beyond what the controller is told ([simulated_plant]):
    None or empty means "as the rest of the recipe says"."""

    polytropic_index: float | None = None  # the plant's air (the controller keeps rig.polytropic_index)
    valve_characteristic: str | None = None  # a measured flow table: the plant's true valve (path)
    spool_time_constant_s: float | None = None  # the plant's spool lag (None: the valve recipe's)
    friction: Friction | None = None  # the plant's friction (None: [friction], the laws' model)
    leak_a_m3_s_pa: float = 0.0  # sonic conductance of chamber a's leak to atmosphere
    leak_b_m3_s_pa: float = 0.0  # chamber b to atmosphere
    leak_across_piston_m3_s_pa: float = 0.0  # a to b past the piston seal
    ground_stiffness_n_m: float | None = None  # the hopper's floor (None: [ground], the law's Eq. 62)
    ground_damping_n_s_m: float | None = None
    axis_z_viscous_n_s_m: float | None = None  # a 2-DOF rig's Z slide (None: [axis_z])
    axis_z_coulomb_n: float | None = None
    axis_z_stribeck_n: float = 0.0
    axis_z_stribeck_velocity_m_s: float = 1.0
    dead_volume_a_m3: float | None = None  # the plant's dead volumes (None: [cylinder]'s, which the laws use)
    dead_volume_b_m3: float | None = None
    valve_flow_scale: float = 1.0  # every valve's flow (area or sonic conductance) times this: C_f / C_f,law
    payload_mass_kg: float | None = None  # the plant's payload (None: [load]'s, which the laws assume)
    valve_null_offset_v: float = 0.0  # every proportional valve's spool is centred at null + this
    # (sensor `measures`, what that sensor reads beyond the truth: its calibration's offset, SI)
    sensor_offsets: tuple[tuple[str, float], ...] = ()

    def sensor_offset(self, measures: str) -> float:
        return dict(self.sensor_offsets).get(measures, 0.0)

    @property
    def leaks(self) -> bool:
        return bool(self.leak_a_m3_s_pa or self.leak_b_m3_s_pa or self.leak_across_piston_m3_s_pa)


@dataclass(frozen=True)
class ValveRecipe:
    valve: ProportionalValve | SolenoidValve
    path: str
    entries: tuple[Entry, ...]
    nominal_flow_m3_s: float | None = None
    nominal_p_up_pa: float | None = None
    nominal_p_down_pa: float | None = None
    nominal_temperature_k: float | None = None
    reference_density_kg_m3: float | None = None


def _values(entries, prefix: str) -> dict:
    """Base name -> value for the entries directly under ``prefix``."""
    n = len(prefix) + 1
    return {e.key[n:]: e.value for e in entries if e.key.startswith(prefix + ".") and "." not in e.key[n:]}


class _Sections(dict):
    """`_values` of every prefix at once, from one pass over the entries (a rig's load asked for
    some fifteen prefixes, each a scan of all its entries: a sweep's evaluation spent 9 % of
    its overhead there)."""

    def __init__(self, entries):
        super().__init__()
        for e in entries:
            prefix, _, base = e.key.rpartition(".")
            self.setdefault(prefix, {})[base] = e.value

    def __call__(self, prefix: str) -> dict:
        return dict(self.get(prefix, {}))


# --- loading ------------------------------------------------------------------


def load_valve(name_or_path: str | Path) -> ValveRecipe:
    path = _resolve(name_or_path, "valves")
    try:
        st = path.stat()
    except OSError:
        return _load_valve(path, None)  # read_toml says why
    return _load_valve(path, (os.path.abspath(path), st.st_size, st.st_mtime_ns))


@functools.lru_cache(maxsize=64)
def _load_valve(path: Path, file_version) -> ValveRecipe:
    """One valve recipe per file version (a ValveRecipe is frozen): a rig loaded for every
    sample of a study reads its valves once."""
    from ..physics.orifice import discharge_coefficient_from_nominal

    doc = read_toml(path)
    kind = doc.get("valve", {}).get("kind") if hasattr(doc.get("valve", {}), "get") else None
    schema = {"valve": _SOLENOID if kind == "solenoid" else _PROPORTIONAL}
    if kind not in ("proportional", "solenoid"):
        raise RecipeError(path, "valve.kind", f"expected 'proportional' or 'solenoid', got {kind!r}")
    entries, _ = read_recipe(path, schema)
    v = _values(entries, "valve")
    if kind == "solenoid":
        valve = SolenoidValve(v["model"], v["sonic_conductance"], v["critical_ratio"], v["subsonic_index"],
                              v["switching_time"])
        return ValveRecipe(valve, str(path), tuple(entries))
    if not v["min_voltage"] < v["null_voltage"] < v["max_voltage"]:
        raise RecipeError(path, "valve.null_voltage", "expected min_voltage < null_voltage < max_voltage")
    if v["spool_travel"] > v["port_diameter"] * 1.0001:
        raise RecipeError(path, "valve.spool_travel", "expected a travel no larger than the port diameter "
                          "(the port is fully open at one diameter)")
    if v["nominal_p_down"] >= v["nominal_p_up"]:
        raise RecipeError(path, "valve.nominal_p_down", "expected a downstream pressure below nominal_p_up")
    gain = v["spool_travel"] / (v["max_voltage"] - v["null_voltage"])
    area_max = v["port_count"] * math.pi * v["port_diameter"] ** 2 / 4.0
    cf = v.get("discharge_coefficient")
    if cf is None:  # Eq. (36), ch. II from the catalogue's nominal point
        cf = discharge_coefficient_from_nominal(v["nominal_flow"] * v["reference_density"], area_max,
                                                v["nominal_p_up"], v["nominal_p_down"], v["nominal_temperature"])
    valve = ProportionalValve(
        model=v["model"], port_diameter_m=v["port_diameter"], port_count=v["port_count"],
        null_voltage_v=v["null_voltage"], min_voltage_v=v["min_voltage"], max_voltage_v=v["max_voltage"],
        spool_gain_m_v=gain, discharge_coefficient=cf, spool_offset_m=v.get("spool_offset", 0.0),
        spool_time_constant_s=v.get("spool_time_constant", 0.0), spool_bandwidth_hz=v.get("spool_bandwidth", 0.0),
        spool_damping=v.get("spool_damping", 0.0))
    if ("spool_bandwidth" in v) != ("spool_damping" in v):
        raise RecipeError(path, "valve.spool_damping", "a second-order spool needs spool_bandwidth and spool_damping")
    return ValveRecipe(valve, str(path), tuple(entries), v["nominal_flow"], v["nominal_p_up"],
                       v["nominal_p_down"], v["nominal_temperature"], v["reference_density"])


def load_lookup(path: Path, recipe_path: Path, key: str, model: str) -> TabulatedValve:
    """A voltage -> area table written by ``pneumactl valve fit --export``."""
    import numpy as np

    from .flow_table import LOOKUP_HEADER

    if not path.is_file():
        raise RecipeError(recipe_path, key, f"lookup table {path} does not exist")
    lines = path.read_text().splitlines()
    if not lines or not lines[0].startswith(LOOKUP_HEADER):
        raise RecipeError(recipe_path, key, f"{path} is not a pneumactl valve lookup (first line '{LOOKUP_HEADER}: ...')")
    meta = dict(re.findall(r'(\w+)=("[^"]*"|\S+)', lines[0]))
    try:
        cf = float(meta["discharge_coefficient"])
        data = np.loadtxt(path, delimiter=",", skiprows=2, ndmin=2)
        u, area = data[:, 0], data[:, 2]
    except (KeyError, ValueError, IndexError) as exc:
        raise RecipeError(recipe_path, key, f"{path}: unreadable lookup table ({exc})") from None
    if np.any(np.diff(u) <= 0) or np.any(np.diff(area) < 0):
        raise RecipeError(recipe_path, key, f"{path}: voltage must increase and area must not decrease")
    null = float(np.interp(0.0, area, u)) if area[0] < 0 < area[-1] else float(u[0])
    return TabulatedValve(model, tuple(u), tuple(area), cf, null, str(path))


PLANT_ENTRY_POINTS = "pneumactl.plants"  # an installed package's plant: `name = "package.module"`


def _plugin_plant(name: str) -> bool:
    from importlib.metadata import entry_points

    return any(ep.name == name for ep in entry_points(group=PLANT_ENTRY_POINTS))


def load_rig(name_or_path: str | Path, overrides: list[str] | None = None) -> Rig:
    """A rig recipe, validated; ``overrides`` (``section.key=value``, as in the file) change
    values first, e.g. ``friction.coulomb_pos_n=6`` for a robustness sweep."""
    path = _resolve(name_or_path, "rigs")
    if not overrides:
        return _load_rig(path, read_plain(path))
    from ..errors import UsageError
    from .overrides import apply_overrides

    doc = read_plain(path)
    applied = apply_overrides(doc, overrides, path, what="rig recipe", option="rig override")
    try:
        return _load_rig(path, doc)
    except RecipeError as exc:
        if exc.key in applied:
            raise UsageError(f"rig override {applied[exc.key]!r}: {exc.expected}") from None
        raise


def _load_rig(path: Path, doc) -> Rig:
    entries, _ = read_recipe(path, RIG_SCHEMA, doc)
    values = _Sections(entries)
    r, air, cyl = values("rig"), values("air"), values("cylinder")
    load, fr, stops = values("load"), values("friction"), values("end_stops")
    lim, daq = values("limits"), values("daq")

    if cyl["rod"] >= cyl["bore"]:
        raise RecipeError(path, "cylinder.rod", f"expected a rod smaller than the bore "
                          f"({cyl['rod'] * 1e3:g} mm >= {cyl['bore'] * 1e3:g} mm)")
    if air["supply_pressure"] <= air["atmosphere"]:
        raise RecipeError(path, "air.supply_pressure", f"expected a supply above atmosphere "
                          f"({air['supply_pressure']:g} Pa <= {air['atmosphere']:g} Pa absolute)")
    if r["polytropic_index"] > air["heat_capacity_ratio"] + 1e-12:
        raise RecipeError(path, "rig.polytropic_index", "expected 1 (isothermal) up to air.heat_capacity_ratio (adiabatic)")
    if not lim["x_min"] < lim["x_max"]:
        raise RecipeError(path, "limits.x_min", "expected x_min < x_max")
    # the hopper's x is its housing over the ground, which flies above the stroke; elsewhere x is the rod's
    if r.get("plant") != "hopper" and (lim["x_min"] < -cyl["stroke"] / 2 - 1e-12
                                       or lim["x_max"] > cyl["stroke"] / 2 + 1e-12):
        raise RecipeError(path, "limits.x_max", "expected position limits inside the stroke (x = 0 at mid-stroke)")

    friction = _friction(path, "friction", fr, fr["model"])

    valves = []
    n_valves = sum(1 for e in entries if e.key.startswith("valve[") and e.key.endswith("].name"))
    if n_valves == 0:
        raise RecipeError(path, "[[valve]]", "missing: a rig needs at least one valve")
    for i in range(n_valves):
        vb = values(f"valve[{i}]")
        key = f"valve[{i}]"
        recipe = load_valve(vb["model"]) if "/" not in vb["model"] else load_valve(path.parent / vb["model"])
        valve = recipe.valve
        if "lookup" in vb:
            valve = load_lookup((path.parent / vb["lookup"]).resolve(), path, f"{key}.lookup", valve.model)
        if isinstance(valve, SolenoidValve):
            if "charge_line" not in vb or "exhaust_line" not in vb or "safe_state" not in vb:
                raise RecipeError(path, key, "a solenoid valve needs charge_line, exhaust_line and safe_state")
            safe_state = SolenoidState[vb["safe_state"].upper()]
            safe_v = None
        else:
            if "channel" not in vb or "safe_voltage" not in vb:
                raise RecipeError(path, key, "a proportional valve needs channel and safe_voltage")
            safe_v = vb["safe_voltage"]
            if not valve.min_voltage_v <= safe_v <= valve.max_voltage_v:
                raise RecipeError(path, f"{key}.safe_voltage", f"expected a voltage within the valve's "
                                  f"{valve.min_voltage_v:g}-{valve.max_voltage_v:g} V")
            safe_state = None
        valves.append(ValveBinding(vb["name"], vb["connection"], valve, vb["driver"], vb.get("channel"),
                                   vb.get("charge_line"), vb.get("exhaust_line"), safe_v, safe_state,
                                   recipe.entries, vb.get("axis", "x")))
    if len({vb.name for vb in valves}) != len(valves):
        raise RecipeError(path, "[[valve]]", "expected a different name for every valve")

    sensors = {}
    names = sorted({e.key.split(".")[1] for e in entries if e.key.startswith("sensors.")})
    for name in names:
        s = values(f"sensors.{name}")
        if s["volts_low"] == s["volts_high"]:
            raise RecipeError(path, f"sensors.{name}.volts_high", "expected volts_high different from volts_low")
        if s["value_low"] == s["value_high"]:  # a zero span: no reading could be told from another
            raise RecipeError(path, f"sensors.{name}.value_high", "expected value_high different from value_low")
        if not s["adc_low"] < s["adc_high"]:
            raise RecipeError(path, f"sensors.{name}.adc_high", "expected adc_high above adc_low")
        sensors[name] = Sensor(name, s["quantity"], s["measures"], s["model"], s["driver"], s["channel"],
                               s["volts_low"], s["volts_high"], s["value_low"], s["value_high"], s["adc_bits"],
                               s["adc_low"], s["adc_high"], s["noise_rms"])
    _check_own_channels(path, sensors, valves)
    geometry = CylinderGeometry(cyl["bore"], cyl["rod"], cyl["stroke"], cyl["dead_volume_a"], cyl["dead_volume_b"])
    ground = None
    if any(e.key.startswith("ground.") for e in entries):
        g = values("ground")
        ground = Contact(g["stiffness"], g["damping"])
    return Rig(
        name=r["name"], title=r["title"], source=r["source"], path=str(path), orientation=r["orientation"],
        control_rate_hz=r["control_rate"], cylinder_model=cyl["model"], cylinder=geometry,
        air=AirSupply(air["supply_pressure"], air["atmosphere"], air["temperature"], air["gas_constant"],
                      air["heat_capacity_ratio"], r["polytropic_index"]),
        load=Load(load["moving_mass"], load["payload_mass"], load.get("foot_mass")),
        friction=friction, end_stops=Contact(stops["stiffness"], stops["damping"]), ground=ground,
        valves=tuple(valves), sensors=sensors, daq=dict(daq),
        filters=Filters(values("filters")["velocity_cutoff"], values("filters")["acceleration_cutoff"]),
        limits=Limits(lim["x_min"], lim["x_max"], lim["p_max"], lim.get("f_max"), lim["max_consecutive_late_cycles"],
                      lim["max_stuck_cycles"], lim.get("y_min"), lim.get("y_max"), lim.get("z_min"), lim.get("z_max"),
                      lim.get("f_contact_max"), lim.get("contact_overload") or 0.0),
        entries=tuple(entries), simulated_plant=_simulated_plant(path, entries, air, r),
        plant=_plant_name(path, r), axis_z=_axis_z(path, entries, valves))


def _friction(path, section: str, fr: dict, model: str) -> Friction:
    """A friction model from its recipe values (SI), each model's terms required."""
    if model == "asymmetric" and ("coulomb_pos" not in fr or "coulomb_neg" not in fr):
        raise RecipeError(path, f"{section}.coulomb_pos", "the asymmetric model (Eq. 2, ch. II) needs coulomb_pos and coulomb_neg")
    if model == "stribeck-asymmetric" and not {"coulomb_pos", "coulomb_neg", "stribeck", "stribeck_velocity"} <= set(fr):
        raise RecipeError(path, f"{section}.stribeck", "the stribeck-asymmetric model needs coulomb_pos, coulomb_neg, "
                          "stribeck and stribeck_velocity")
    if model == "stribeck" and not {"coulomb", "stribeck", "stribeck_velocity"} <= set(fr):
        raise RecipeError(path, f"{section}.stribeck", "the Stribeck model (Eq. 1, ch. II) needs coulomb, stribeck and stribeck_velocity")
    if "viscous" not in fr:
        raise RecipeError(path, f"{section}.viscous", "missing: the friction model needs its viscous term")
    return Friction(model, fr["viscous"], fr.get("coulomb_pos", 0.0), fr.get("coulomb_neg", 0.0),
                    fr.get("coulomb", 0.0), fr.get("stribeck", 0.0), fr.get("stribeck_velocity", math.inf))


_PLANT_FRICTION_KEYS = ("viscous", "coulomb_pos", "coulomb_neg", "coulomb", "stribeck", "stribeck_velocity")


@functools.lru_cache(maxsize=64)
def _is_plant(name: str) -> bool:
    return name.isidentifier() and ((Path(__file__).resolve().parent.parent / "plant" / f"{name}.py").is_file()
                                    or _plugin_plant(name))


def _plant_name(path, r) -> str:
    name = r.get("plant", "cylinder")
    if not _is_plant(name):
        raise RecipeError(path, "rig.plant", f"expected a plant model of pneumactl/plant/ or of an installed "
                          f"package's entry points '{PLANT_ENTRY_POINTS}', got {name!r}")
    return name


def _axis_z(path, entries, valves) -> "AxisZ | None":
    if not any(e.key.startswith("axis_z.") for e in entries):
        if any(vb.axis == "z" for vb in valves):
            raise RecipeError(path, "[axis_z]", "missing: a valve drives axis z")
        return None
    z = _values(entries, "axis_z")
    if z["rod"] >= z["bore"]:
        raise RecipeError(path, "axis_z.rod", "expected a rod smaller than the bore")
    return AxisZ(z["model"], CylinderGeometry(z["bore"], z["rod"], z["stroke"], z["dead_volume_a"],
                                              z["dead_volume_b"]), z["moving_mass"], z["viscous"], z["coulomb"])


def _simulated_plant(path, entries, air, r) -> SimulatedPlant:
    sp = _values(entries, "simulated_plant")
    if not sp:
        return SimulatedPlant()
    n = sp.get("polytropic_index")
    if n is not None and not 1.0 <= n <= air["heat_capacity_ratio"] + 1e-12:
        raise RecipeError(path, "simulated_plant.polytropic_index",
                          "expected 1 (isothermal) up to air.heat_capacity_ratio (adiabatic)")
    table = sp.get("valve_characteristic")
    if table == "catalogue":  # the valve recipe's own model, as the controller has it
        table = None
    if table is not None:
        found = Path(path).parent / table
        if not found.is_file():
            found = recipes_dir() / "valves" / table
        if not found.is_file():
            raise RecipeError(path, "simulated_plant.valve_characteristic",
                              f"no such flow table {table!r} (beside the recipe or in the shipped recipes/valves)")
        table = str(found)
    model = sp.get("friction_model")
    given = [k for k in _PLANT_FRICTION_KEYS if k in sp]
    friction = None
    if model is None and given:
        raise RecipeError(path, "simulated_plant.friction_model", f"missing: simulated_plant.{given[0]} "
                          "needs the plant's friction_model")
    if model not in (None, "law"):
        friction = _friction(path, "simulated_plant", {k: sp[k] for k in given}, model)
    if sp.get("axis_z_stribeck") and "axis_z_stribeck_velocity" not in sp:
        raise RecipeError(path, "simulated_plant.axis_z_stribeck_velocity", "missing: a Stribeck excess needs its velocity")
    return SimulatedPlant(n, table, sp.get("spool_time_constant"), friction, sp.get("leak_a", 0.0),
                          sp.get("leak_b", 0.0), sp.get("leak_across_piston", 0.0), sp.get("ground_stiffness"),
                          sp.get("ground_damping"), sp.get("axis_z_viscous"), sp.get("axis_z_coulomb"),
                          sp.get("axis_z_stribeck", 0.0), sp.get("axis_z_stribeck_velocity", 1.0),
                          sp.get("dead_volume_a"), sp.get("dead_volume_b"), sp.get("valve_flow_scale", 1.0),
                          sp.get("payload_mass"), sp.get("valve_null_offset", 0.0),
                          tuple((m, sp[f"sensor_offset_{m}"]) for m in SENSOR_OFFSETS if f"sensor_offset_{m}" in sp))


SENSOR_OFFSETS = ("x", "y", "p_a", "p_b")  # the sensors ([sensors] `measures`) a [simulated_plant] may offset


def _check_own_channels(path, sensors: dict, valves: list) -> None:
    """Each channel must be a name of the driver the recipe gives it (exit 65 naming the key)."""
    from types import SimpleNamespace

    from .channels import channel_problem, rig_channel_keys

    for key, driver, role, channel in rig_channel_keys(SimpleNamespace(sensors=sensors, valves=valves)):
        problem = channel_problem(driver, role, channel)
        if problem:
            raise RecipeError(path, key, problem)


def derived_values(rig: Rig) -> list[tuple[str, float, str, str]]:
    """Quantities computed from the recipe, shown by ``rigs show``: (key, SI value, unit, how)."""
    c = rig.cylinder
    rows = [
        ("cylinder.a_a", c.a_a_m2, "m2", "pi/4 bore^2"),
        ("cylinder.a_b", c.a_b_m2, "m2", "A_a - A_r (Eq. 3, ch. II)"),
        ("cylinder.a_r", c.a_r_m2, "m2", "pi/4 rod^2"),
        ("cylinder.v_mid_a", c.v_mid_a_m3, "m3", "A_a stroke/2 + dead volume a"),
        ("cylinder.v_mid_b", c.v_mid_b_m3, "m3", "A_b stroke/2 + dead volume b"),
        ("load.total_mass", rig.load.total_mass_kg, "kg", "moving + payload"),
        ("rig.gravity", rig.gravity_m_s2, "m_s2", f"{rig.orientation} axis"),
    ]
    for vb in rig.valves:
        v = vb.valve
        if hasattr(v, "discharge_coefficient"):
            rows.append((f"valve.{vb.name}.discharge_coefficient", v.discharge_coefficient, "",
                         "Eq. (36), ch. II from the catalogue point" if not isinstance(v, TabulatedValve)
                         else f"lookup {Path(v.source).name}"))
            rows.append((f"valve.{vb.name}.max_area", v.max_area_m2, "m2", "all ports fully open"))
    return rows
