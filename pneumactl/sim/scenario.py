"""Scenarios as data (`recipes/scenarios/*.toml`): reference, gains, plant options,
events, duration — with `--set section.key=value` overrides layered on top."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RecipeError, UsageError
from ..rig.overrides import apply_overrides
from ..rig.recipe import _resolve, _values, list_names
from ..rig.schema import B, C, Entry, I, N, Q, S, Section, non_negative, positive, read_recipe, read_toml, within

_BASE = {
    "scenario": Section((
        S("name"), S("title"), S("source"), S("controller"), S("rig"),
        within("duration", "time", 1e-3, 86400.0, "1 ms ... 24 h"), I("seed", check=lambda v: v >= 0, check_text="a non-negative"),
    )),
    "reference": Section((
        C("quantity", ["position", "force", "pressure"]), C("kind", ["constant", "square", "sine", "ramp", "excitation"]),
        Q("offset", dimension_from="quantity"), Q("amplitude", dimension_from="quantity"),
        non_negative("frequency", "frequency"),
        # a ramp's speed: per second in the quantity's unit (mm_s for a position)
        Q("rate", "velocity", required=False),
    ), dimension_map={"position": "length", "force": "force", "pressure": "pressure"}),
    "plant": Section((
        B("fixed_rod"), B("sensor_noise"), B("friction"), B("valve_saturation"),
        within("substep_rate", "frequency", 1.0, 1e6, "1 Hz ... 1 MHz"),
        Q("initial_position", "length", required=False),
        # the plant's own air, separate from what a controller assumes (a model mismatch on purpose)
        N("polytropic_index", required=False, check=lambda v: 1.0 <= v <= 1.4, check_text="a 1 ... 1.4"),
    )),
    "event": Section((non_negative("t", "time"), non_negative("payload_mass", "mass")), required=False, many="array"),
    "initial": Section((  # a start other than at rest holding itself (all optional)
        Q("x", "length", required=False), Q("y", "length", required=False), Q("z", "length", required=False),
        Q("xdot", "velocity", required=False), Q("ydot", "velocity", required=False),
        within("p_a", "pressure", 1e3, 1e8, "1 kPa ... 1000 bar", required=False),
        within("p_b", "pressure", 1e3, 1e8, "1 kPa ... 1000 bar", required=False),
    ), required=False),
    "environment": Section((  # a wall the rod meets (ch. III), free space before it
        Q("wall_position", "length"), within("wall_stiffness", "stiffness", 1e3, 1e6, "1e3 ... 1e6 N/m"),
        non_negative("wall_damping", "damping"),
    ), required=False),
    "hand": Section((  # an operator's hand on a 2-DOF rig's end effector: a spring-damper to a scripted path
        positive("stiffness", "stiffness"), non_negative("damping", "damping"),
    ), required=False),
    "hand_point": Section((non_negative("t", "time"), Q("x", "length"), Q("z", "length")), required=False,
                          many="array"),
    "work_surface": Section((  # a surface under a 2-DOF rig's tool (ch. II A3, Fig. 2-16), with [[hole]]s in it
        Q("z", "length"), within("stiffness", "stiffness", 1e3, 1e6, "1e3 ... 1e6 N/m"),
        non_negative("damping", "damping"),
    ), required=False),
    "hole": Section((Q("x_min", "length"), Q("x_max", "length"), positive("depth", "length")), required=False,
                    many="array"),
    "command": Section((  # the open-loop controller's schedule, per valve ("*": every valve)
        S("valve"), non_negative("t", "time"),
        N("opening", required=False, check=lambda v: -1.0 <= v <= 1.0, check_text="a -1 ... 1"),
        Q("volts", "voltage", required=False), B("ramp", required=False),
        # an identification signal about `opening` (`pneumactl identify`): a chirp from 0.25 Hz
        # to `frequency`, or a PRBS on `slot` slots, of +- `amplitude`, for `duration`
        C("signal", ["step", "chirp", "prbs"], required=False),
        within("duration", "time", 1e-3, 3600.0, "1 ms ... 1 h", required=False),
        N("amplitude", required=False, check=lambda v: 0.0 < v <= 1.0, check_text="a 0 ... 1 (an opening)"),
        within("frequency", "frequency", 0.01, 500.0, "0.01 ... 500 Hz", required=False),
        within("slot", "time", 1e-3, 60.0, "1 ms ... 60 s", required=False),
    ), required=False, many="array"),
}


@dataclass(frozen=True)
class PayloadChange:
    t_s: float
    payload_mass_kg: float


@dataclass(frozen=True)
class Scenario:
    name: str
    title: str
    source: str
    controller: str
    rig: str
    duration_s: float
    seed: int
    reference: dict
    controller_settings: dict
    fixed_rod: bool
    sensor_noise: bool
    friction: bool
    valve_saturation: bool
    substep_rate_hz: float
    initial_position_m: float | None
    events: tuple[PayloadChange, ...]
    path: str
    text: str  # the recipe as used, after overrides (attached to the log)
    entries: tuple[Entry, ...] = field(repr=False, default=())
    plant_options: dict = field(default_factory=dict)  # initial state, environment, hand, plant air
    commands: tuple[dict, ...] = ()  # [[command]] tables, in time order


def load_scenario(name_or_path: str | Path, overrides: list[str] | None = None) -> Scenario:
    path = _resolve(name_or_path, "scenarios")
    doc = read_toml(path)
    applied = apply_overrides(doc, overrides or [], path)
    try:
        return _scenario(path, doc)
    except RecipeError as exc:
        if exc.key in applied:  # the bad value came from the command line, not the file
            raise UsageError(f"--set {applied[exc.key]!r}: {exc.expected}") from None
        raise


def _scenario(path: Path, doc) -> Scenario:
    import tomlkit

    from ..control.registry import CONTROLLERS

    controller = doc.get("scenario", {}).get("controller") if hasattr(doc.get("scenario", {}), "get") else None
    if controller not in CONTROLLERS:
        raise RecipeError(path, "scenario.controller", f"expected one of {', '.join(CONTROLLERS)}, got {controller!r}")
    spec = CONTROLLERS[controller]
    schema = dict(_BASE)
    schema["controller"] = spec.settings
    if spec.reference_quantity is None:  # open loop: nothing to track
        schema["reference"] = Section(schema["reference"].fields, required=False,
                                      dimension_map=schema["reference"].dimension_map)
    entries, _ = read_recipe(path, schema, doc)
    sc, ref, plant = _values(entries, "scenario"), _values(entries, "reference"), _values(entries, "plant")
    if spec.reference_quantity is not None and ref["quantity"] != spec.reference_quantity:
        raise RecipeError(path, "reference.quantity", f"controller {controller} tracks a {spec.reference_quantity}")
    if ref and ref["kind"] == "ramp" and not ref.get("rate"):
        raise RecipeError(path, "reference.rate", "a ramp reference needs a non-zero rate (rate_mm_s for a position)")
    if ref and ref["kind"] not in ("constant", "ramp") and ref["frequency"] <= 0:
        raise RecipeError(path, "reference.frequency", f"a {ref['kind']} reference needs a positive frequency")
    n_events = sum(1 for e in entries if e.key.startswith("event[") and e.key.endswith("].t"))
    events = tuple(sorted((PayloadChange(v["t"], v["payload_mass"])
                           for v in (_values(entries, f"event[{i}]") for i in range(n_events))), key=lambda e: e.t_s))
    commands = _commands(path, entries)
    if spec.plays_commands and not commands:
        raise RecipeError(path, "[[command]]", f"missing: the {controller} controller plays the [[command]] tables")
    return Scenario(
        name=sc["name"], title=sc["title"], source=sc["source"], controller=controller, rig=sc["rig"],
        duration_s=sc["duration"], seed=sc["seed"], reference=ref, controller_settings=_values(entries, "controller"),
        fixed_rod=plant["fixed_rod"], sensor_noise=plant["sensor_noise"], friction=plant["friction"],
        valve_saturation=plant["valve_saturation"], substep_rate_hz=plant["substep_rate"],
        initial_position_m=plant.get("initial_position"), events=events, path=str(path),
        text=tomlkit.dumps(doc), entries=tuple(entries), plant_options=_plant_options(path, entries, plant),
        commands=commands)


def _commands(path, entries) -> tuple[dict, ...]:
    n = sum(1 for e in entries if e.key.startswith("command[") and e.key.endswith("].valve"))
    out = []
    for i in range(n):
        c = _values(entries, f"command[{i}]")
        if ("opening" in c) == ("volts" in c):
            raise RecipeError(path, f"command[{i}]", "expected one of opening (-1 ... 1) or volts")
        signal = c.get("signal", "step")
        if signal == "step":
            out.append({"valve": c["valve"], "t_s": c["t"], "opening": c.get("opening"), "volts": c.get("volts"),
                        "ramp": bool(c.get("ramp", False))})
            continue
        need = ("opening", "amplitude", "duration", "frequency" if signal == "chirp" else "slot")
        missing = [k for k in need if k not in c]
        if missing:
            raise RecipeError(path, f"command[{i}].{missing[0]}", f"missing: a {signal} needs {', '.join(need)}")
        out += [{"valve": c["valve"], "t_s": t, "opening": o, "volts": None, "ramp": ramp, "signal_of": i}
                for t, o, ramp in signal_points(signal, c["t"], c["opening"], c["amplitude"], c["duration"],
                                                c.get("frequency"), c.get("slot"))]
    out.sort(key=lambda c: c["t_s"])
    spans: dict[int, list] = {}  # signal -> [valve, first t, last t]
    for c in out:
        if "signal_of" in c:
            span = spans.setdefault(c["signal_of"], [c["valve"], c["t_s"], c["t_s"]])
            span[2] = c["t_s"]
    for i, (valve, t0, t1) in spans.items():
        for c in out:
            same_valve = "*" in (valve, c["valve"]) or c["valve"] == valve
            if same_valve and c.get("signal_of") != i and t0 <= c["t_s"] <= t1:
                raise RecipeError(path, f"command[{i}]", f"another [[command]] for valve {c['valve']} falls "
                                  f"inside this {t0:g} ... {t1:g} s signal")
    return tuple(out)


CHIRP_F0_HZ = 0.25  # a [[command]] chirp starts here (as the excitation reference's)
CHIRP_POINTS_PER_CYCLE = 20  # the chirp as line segments: 20 per cycle at its top frequency


def signal_points(signal: str, t0: float, centre: float, amplitude: float, duration: float, f1, slot):
    """A [[command]] signal as (t, opening, ramp) points: a chirp as line segments (to its last zero
    crossing), a PRBS as steps (the excitation reference's x^7 + x^6 + 1 sequence), then the centre."""
    import math

    from ..control.references import prbs_bit

    def clip(opening: float) -> float:
        return min(max(opening, -1.0), 1.0)

    points = []
    if signal == "chirp":
        k = (f1 - CHIRP_F0_HZ) / duration
        # it ends at its last zero crossing inside the duration, so the line back to the centre is the sine's
        half_cycles = math.floor(2.0 * (CHIRP_F0_HZ * duration + 0.5 * k * duration * duration))
        end = (-CHIRP_F0_HZ + math.sqrt(CHIRP_F0_HZ**2 + k * half_cycles)) / k if k > 0 else half_cycles / (2 * CHIRP_F0_HZ)
        n = max(2, int(math.ceil(end * f1 * CHIRP_POINTS_PER_CYCLE)))
        for j in range(n):
            s = end * j / n
            phase = 2.0 * math.pi * (CHIRP_F0_HZ * s + 0.5 * k * s * s)
            points.append((t0 + s, clip(centre + amplitude * math.sin(phase)), j > 0))
        points.append((t0 + end, clip(centre), True))
    else:
        n = max(1, int(round(duration / slot)))
        points = [(t0 + j * slot, clip(centre + (amplitude if prbs_bit(j) else -amplitude)), False) for j in range(n)]
        points.append((t0 + n * slot, clip(centre), False))
    return points


def _plant_options(path, entries, plant: dict) -> dict:
    """What the scenario says of the plant beyond the rig: its air, start, wall and hand."""
    opts: dict = {}
    if plant.get("polytropic_index") is not None:
        opts["polytropic_index"] = plant["polytropic_index"]
    init = _values(entries, "initial")
    for key, name in (("x", "x0_m"), ("y", "y0_m"), ("z", "z0_m"), ("xdot", "xdot0_m_s"), ("ydot", "ydot0_m_s"), ("p_a", "p_a0_pa"),
                      ("p_b", "p_b0_pa")):
        if key in init:
            opts[name] = init[key]
    env = _values(entries, "environment")
    if env:
        opts["wall"] = (env["wall_position"], env["wall_stiffness"], env["wall_damping"])
    hand = _values(entries, "hand")
    n = sum(1 for e in entries if e.key.startswith("hand_point[") and e.key.endswith("].t"))
    points = sorted((_values(entries, f"hand_point[{i}]") for i in range(n)), key=lambda v: v["t"])
    if hand:
        if not points:
            raise RecipeError(path, "[[hand_point]]", "missing: the hand follows a path of [[hand_point]] tables")
        opts["hand"] = (hand["stiffness"], hand["damping"], tuple((v["t"], v["x"], v["z"]) for v in points))
    surface = _values(entries, "work_surface")
    n = sum(1 for e in entries if e.key.startswith("hole[") and e.key.endswith("].depth"))
    holes = [_values(entries, f"hole[{i}]") for i in range(n)]
    if holes and not surface:
        raise RecipeError(path, "[[hole]]", "holes need the [work_surface] they are in")
    for i, h in enumerate(holes):
        if not h["x_min"] < h["x_max"]:
            raise RecipeError(path, f"hole[{i}].x_min", "expected x_min < x_max")
    if surface:
        opts["surface"] = (surface["z"], surface["stiffness"], surface["damping"],
                           tuple((h["x_min"], h["x_max"], h["depth"]) for h in holes))
    return opts


def check_fits_rig(sc: Scenario, rig) -> None:
    """A position reference (and a given start) inside the rig's travel limits, a force
    reference inside its force limit: anything else cannot be run on that rig (exit 2)."""
    from ..errors import UsageError

    ref, lim = sc.reference, rig.limits
    if not ref:  # open loop: only its start must be inside the travel
        ref = {"quantity": "position", "kind": "constant", "offset": sc.initial_position_m or 0.0, "amplitude": 0.0}
    reach = abs(ref["amplitude"]) if ref["kind"] != "constant" else 0.0
    low, high = ref["offset"] - reach, ref["offset"] + reach
    if ref["kind"] == "ramp":  # from the offset by the amplitude, one way
        low, high = sorted((ref["offset"], ref["offset"] + ref["amplitude"]))
    if ref["quantity"] == "pressure":
        if low < rig.air.p_atm_pa or high > rig.air.p_supply_pa:
            raise UsageError(f"scenario {sc.name}: the pressure reference spans {low / 1e3:g} ... {high / 1e3:g} kPa abs, "
                             f"outside what rig {rig.name}'s valves can make ({rig.air.p_atm_pa / 1e3:g} ... "
                             f"{rig.air.p_supply_pa / 1e3:g} kPa abs)")
        return
    if ref["quantity"] == "position":
        if low < lim.x_min_m or high > lim.x_max_m:
            raise UsageError(f"scenario {sc.name}: the position reference spans {low * 1e3:g} ... {high * 1e3:g} mm, "
                             f"beyond the travel limits of {rig.name} ({lim.x_min_m * 1e3:g} ... "
                             f"{lim.x_max_m * 1e3:g} mm)")
    elif lim.f_max_n is not None and max(abs(low), abs(high)) > lim.f_max_n:
        raise UsageError(f"scenario {sc.name}: the force reference reaches {max(abs(low), abs(high)):g} N, beyond "
                         f"the force limit of {rig.name} ({lim.f_max_n:g} N)")
    from ..control.registry import controller_spec

    wall = sc.plant_options.get("wall")
    if wall is not None and controller_spec(sc.controller).presses_on_a_wall and not lim.x_min_m <= wall[0] <= lim.x_max_m:
        raise UsageError(f"scenario {sc.name}: environment.wall_position {wall[0] * 1e3:g} mm is beyond the travel "
                         f"limits of {rig.name} ({lim.x_min_m * 1e3:g} ... {lim.x_max_m * 1e3:g} mm): "
                         f"{sc.controller} would never meet it")
    x0 = sc.initial_position_m
    if x0 is not None and not lim.x_min_m <= x0 <= lim.x_max_m:
        raise UsageError(f"scenario {sc.name}: plant.initial_position {x0 * 1e3:g} mm is outside the travel limits of "
                         f"{rig.name} ({lim.x_min_m * 1e3:g} ... {lim.x_max_m * 1e3:g} mm)")


def list_scenarios() -> list[str]:
    return list_names("scenarios")
