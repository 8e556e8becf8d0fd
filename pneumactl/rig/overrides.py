"""`section.key=value` overrides of a recipe's TOML document (`--set`, rig overrides, overlays):
a recipe concept, shared by rig and scenario recipes alike, so it lives with the recipes."""

from __future__ import annotations

from ..errors import UsageError
from .schema import Leaf


def _parse_value(text: str):
    import tomllib  # the stdlib's reader: a tenth of tomlkit's time, and a new value has no comment to keep

    try:
        return tomllib.loads(f"v = {text}")["v"]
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
        if isinstance(node, list) or not hasattr(node, "items"):  # [[valve]] without its number, or a value's value
            where = f"[{parts[0]}] is a list of tables: give its number, as {parts[0]}.0.key=value" \
                if isinstance(node, list) else f"{'.'.join(parts[:-1])} is a value, not a table"
            raise UsageError(f"{option} {item!r}: {where}")
        value, old = _parse_value(raw.strip()), node.get(parts[-1]) if hasattr(node, "get") else None
        # a plain document's value keeps its comment, as tomlkit keeps an overwritten item's
        node[parts[-1]] = Leaf(value, old.trivia.comment) if isinstance(old, Leaf) else value
        key = (f"{parts[0]}[{parts[1]}].{parts[2]}" if parts[1:2] and parts[1].isdigit() and len(parts) == 3
               else dotted.strip())
        applied[key] = item
    return applied
