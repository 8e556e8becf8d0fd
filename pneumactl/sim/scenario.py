"""Scenarios as data (`recipes/scenarios/*.toml`): reference, gains, plant options,
events, duration — with `--set section.key=value` overrides layered on top."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RecipeError, UsageError
from ..rig.recipe import _resolve, _values, list_names
from ..rig.schema import B, C, Entry, I, N, Q, S, Section, non_negative, read_recipe, read_toml, within

_BASE = {
    "scenario": Section((
        S("name"), S("title"), S("source"), S("controller"), S("rig"),
        within("duration", "time", 1e-3, 86400.0, "1 ms ... 24 h"), I("seed", check=lambda v: v >= 0, check_text="a non-negative"),
    )),
    "reference": Section((
        C("quantity", ["position", "force"]), C("kind", ["constant", "square", "sine"]),
        Q("offset", dimension_from="quantity"), Q("amplitude", dimension_from="quantity"),
        non_negative("frequency", "frequency"),
    ), dimension_map={"position": "length", "force": "force"}),
    "plant": Section((
        B("fixed_rod"), B("sensor_noise"), B("friction"), B("valve_saturation"),
        within("substep_rate", "frequency", 1.0, 1e6, "1 Hz ... 1 MHz"),
        Q("initial_position", "length", required=False),
    )),
    "event": Section((non_negative("t", "time"), non_negative("payload_mass", "mass")), required=False, many="array"),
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


def _parse_value(text: str):
    import tomlkit

    try:
        return tomlkit.parse(f"v = {text}")["v"]
    except Exception:
        return text  # a bare word is a string


def apply_overrides(doc, overrides: list[str], path, what: str = "scenario", option: str = "--set") -> dict[str, str]:
    """``section.key=value`` or ``section.N.key=value`` (N indexes [[event]] tables).
    Returns the recipe key of each override (as a RecipeError names it) -> the --set text."""
    applied = {}
    for item in overrides:
        if "=" not in item:
            raise UsageError(f"{option} {item!r}: expected section.key=value")
        dotted, raw = item.split("=", 1)
        parts = dotted.strip().split(".")
        if len(parts) not in (2, 3):
            raise UsageError(f"{option} {item!r}: expected section.key=value or section.N.key=value")
        node = doc.get(parts[0])
        if node is None:
            raise UsageError(f"{option} {item!r}: the {what} has no [{parts[0]}] section")
        if len(parts) == 3:
            try:  # [[event]] tables by number, [sensors.position] tables by name
                node = node[int(parts[1])] if parts[1].isdigit() else node[parts[1]]
            except (ValueError, IndexError, KeyError, TypeError):
                raise UsageError(f"{option} {item!r}: no [{parts[0]}] table {parts[1]}") from None
        node[parts[-1]] = _parse_value(raw.strip())
        key = (f"{parts[0]}[{parts[1]}].{parts[2]}" if parts[1:2] and parts[1].isdigit() and len(parts) == 3
               else dotted.strip())
        applied[key] = item
    return applied


def load_scenario(name_or_path: str | Path, overrides: list[str] | None = None) -> Scenario:
    import tomlkit

    from ..control.registry import CONTROLLERS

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
    entries, _ = read_recipe(path, schema, doc)
    sc, ref, plant = _values(entries, "scenario"), _values(entries, "reference"), _values(entries, "plant")
    if ref["quantity"] != spec.reference_quantity:
        raise RecipeError(path, "reference.quantity", f"controller {controller} tracks a {spec.reference_quantity}")
    if ref["kind"] != "constant" and ref["frequency"] <= 0:
        raise RecipeError(path, "reference.frequency", f"a {ref['kind']} reference needs a positive frequency")
    n_events = sum(1 for e in entries if e.key.startswith("event[") and e.key.endswith("].t"))
    events = tuple(sorted((PayloadChange(v["t"], v["payload_mass"])
                           for v in (_values(entries, f"event[{i}]") for i in range(n_events))), key=lambda e: e.t_s))
    return Scenario(
        name=sc["name"], title=sc["title"], source=sc["source"], controller=controller, rig=sc["rig"],
        duration_s=sc["duration"], seed=sc["seed"], reference=ref, controller_settings=_values(entries, "controller"),
        fixed_rod=plant["fixed_rod"], sensor_noise=plant["sensor_noise"], friction=plant["friction"],
        valve_saturation=plant["valve_saturation"], substep_rate_hz=plant["substep_rate"],
        initial_position_m=plant.get("initial_position"), events=events, path=str(path),
        text=tomlkit.dumps(doc), entries=tuple(entries))


def check_fits_rig(sc: Scenario, rig) -> None:
    """A position reference (and a given start) inside the rig's travel limits, a force
    reference inside its force limit: anything else cannot be run on that rig (exit 2)."""
    from ..errors import UsageError

    ref, lim = sc.reference, rig.limits
    reach = abs(ref["amplitude"]) if ref["kind"] != "constant" else 0.0
    low, high = ref["offset"] - reach, ref["offset"] + reach
    if ref["quantity"] == "position":
        if low < lim.x_min_m or high > lim.x_max_m:
            raise UsageError(f"scenario {sc.name}: the position reference spans {low * 1e3:g} ... {high * 1e3:g} mm, "
                             f"beyond the travel limits of {rig.name} ({lim.x_min_m * 1e3:g} ... "
                             f"{lim.x_max_m * 1e3:g} mm)")
    elif lim.f_max_n is not None and max(abs(low), abs(high)) > lim.f_max_n:
        raise UsageError(f"scenario {sc.name}: the force reference reaches {max(abs(low), abs(high)):g} N, beyond "
                         f"the force limit of {rig.name} ({lim.f_max_n:g} N)")
    x0 = sc.initial_position_m
    if x0 is not None and not lim.x_min_m <= x0 <= lim.x_max_m:
        raise UsageError(f"scenario {sc.name}: plant.initial_position {x0 * 1e3:g} mm is outside the travel limits of "
                         f"{rig.name} ({lim.x_min_m * 1e3:g} ... {lim.x_max_m * 1e3:g} mm)")


def list_scenarios() -> list[str]:
    return list_names("scenarios")
