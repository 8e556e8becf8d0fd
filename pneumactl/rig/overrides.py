"""`section.key=value` overrides of a recipe's TOML document (`--set`, rig overrides, overlays):
a recipe concept, shared by rig and scenario recipes alike, so it lives with the recipes."""

from __future__ import annotations

from ..errors import UsageError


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
