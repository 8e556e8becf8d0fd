"""Strict TOML recipe reading: every key known, every quantity with its unit suffix.

A schema is data: sections of fields.  Reading a recipe yields flat `Entry`s (SI
value, dimension, the key as written, and the trailing comment, which is the
value's source) or raises `RecipeError` naming the file, the key and what was
expected.  Nothing here knows about rigs; `rig.recipe` builds parameters from it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..errors import RecipeError
from ..units import SI_SUFFIX, UNITS, split_suffix, to_si, units_of


@dataclass(frozen=True)
class Field:
    """One key of a section.

    kind: "quantity" (number with unit suffix), "number" (dimensionless float),
    "integer", "string", "choice", "strings" (list of strings).
    """

    name: str
    kind: str
    dimension: str | None = None  # for quantities; None with dimension_from
    dimension_from: str | None = None  # name of a choice field that sets the dimension
    required: bool = True
    check: Callable[[float], bool] | None = None
    check_text: str = ""  # "a positive", "a non-negative", ...
    choices: tuple[str, ...] = ()
    range_text: str = ""  # "1 mm ... 1 m": the range a `within` quantity must lie in


def Q(name, dimension=None, required=True, check=None, check_text="", dimension_from=None) -> Field:
    return Field(name, "quantity", dimension, dimension_from, required, check, check_text)


def positive(name, dimension, required=True) -> Field:
    return Q(name, dimension, required, lambda v: v > 0.0, "a positive")


def within(name, dimension, low_si, high_si, text, required=True) -> Field:
    """A quantity inside the range the models are built for (SI bounds; ``text`` says them in
    the units a person reads, e.g. "1 mm ... 1 m"): a value beyond it is a typo or a wrong
    unit, and would only overflow or divide by zero deeper down."""
    sign = "a positive" if low_si > 0.0 else "a non-negative" if low_si == 0.0 else "a"
    return Field(name, "quantity", dimension, None, required, lambda v: low_si <= v <= high_si, sign,
                 range_text=text)


def non_negative(name, dimension, required=True) -> Field:
    return Q(name, dimension, required, lambda v: v >= 0.0, "a non-negative")


def S(name, required=True) -> Field:
    return Field(name, "string", required=required)


def C(name, choices, required=True) -> Field:
    return Field(name, "choice", required=required, choices=tuple(choices))


def N(name, required=True, check=None, check_text="") -> Field:
    return Field(name, "number", required=required, check=check, check_text=check_text)


def B(name, required=True) -> Field:
    return Field(name, "boolean", required=required)


def I(name, required=True, check=None, check_text="") -> Field:  # noqa: E743 - reads like the others
    return Field(name, "integer", required=required, check=check, check_text=check_text)


@dataclass(frozen=True)
class Section:
    fields: tuple[Field, ...]
    required: bool = True
    many: str = ""  # "" one table; "array" [[name]]; "named" [name.<sub>] tables
    dimension_map: dict[str, str] = field(default_factory=dict)  # choice value -> dimension


@dataclass(frozen=True)
class Entry:
    key: str  # dotted path with the base name: "cylinder.bore", "sensors.position.volts_low"
    written: str  # the key as written, with its unit: "bore_mm"
    value: Any  # SI float, int, str, or list
    dimension: str | None
    source: str  # the trailing comment, without "#"

    @property
    def si_suffix(self) -> str:
        return SI_SUFFIX.get(self.dimension, "") if self.dimension else ""


def _comment(item) -> str:
    trivia = getattr(item, "trivia", None)
    text = trivia.comment if trivia is not None else ""
    return text.lstrip("#").strip()


def _expected(f: Field, dimension: str | None) -> str:
    if f.kind == "quantity":
        units = ", ".join(units_of(dimension)) if dimension else "?"
        what = f"{f.check_text} {dimension}" if f.check_text else f"a {dimension}"
        if f.range_text:
            what += f" of {f.range_text}"
        return f"expected {what.strip()} as {f.name}_<unit> with unit one of {units}"
    if f.kind == "choice":
        return "expected one of " + ", ".join(repr(c) for c in f.choices)
    if f.kind == "string":
        return "expected a string"
    if f.kind == "strings":
        return "expected a list of strings"
    if f.kind == "boolean":
        return "expected true or false"
    if f.kind == "integer":
        return f"expected {f.check_text or 'an'} integer".replace("  ", " ")
    return f"expected {f.check_text or 'a'} number".replace("  ", " ")


# parsed recipes by (path, size, mtime): tomlkit takes ~15 ms a file, a pickled copy ~1 ms,
# which is what a tuning or sweep study loading the same recipes thousands of times needs
_PARSED: dict[tuple, bytes] = {}


def read_toml(path: Path):
    """The recipe as a tomlkit document (comments kept: they are the values' sources); each
    call returns a fresh document the caller may change."""
    import pickle

    import tomlkit
    from tomlkit.exceptions import TOMLKitError

    try:
        st = path.stat()
        key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)  # (no realpath: a study reads one file thousands of times)
        if key in _PARSED:
            return pickle.loads(_PARSED[key])
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecipeError(path, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecipeError(path, "", f"cannot read: {exc}") from None
    try:
        doc = tomlkit.parse(text)
    except TOMLKitError as exc:
        raise RecipeError(path, "", f"invalid TOML: {exc}") from None
    except Exception as exc:  # tomlkit raises plain errors on some malformed input
        raise RecipeError(path, "", f"invalid TOML: {type(exc).__name__}: {exc}") from None
    try:
        _PARSED[key] = pickle.dumps(doc, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # an unpicklable document is just not cached
        pass
    return doc


class Leaf:
    """A recipe value and its comment, without tomlkit: what `read_plain` holds."""

    __slots__ = ("value", "trivia")

    class _Trivia:
        __slots__ = ("comment",)

        def __init__(self, comment: str):
            self.comment = comment

    def __init__(self, value, comment: str):
        self.value, self.trivia = value, Leaf._Trivia(comment)

    def unwrap(self):
        return self.value


def _plain(node):
    import tomlkit.items as ti
    from tomlkit.container import Container

    if isinstance(node, (Container, ti.Table, ti.InlineTable)):
        return {k: _plain(v) for k, v in node.items()}
    if isinstance(node, ti.AoT):
        return [_plain(t) for t in node]
    return Leaf(node.unwrap() if hasattr(node, "unwrap") else node, node.trivia.comment if hasattr(node, "trivia") else "")


_PLAIN: dict[tuple, dict] = {}


def read_plain(path: Path) -> dict:
    """The recipe as plain dicts and lists of values with their comments: what `read_recipe`
    reads ten times faster than a tomlkit document, for a study that loads one recipe with
    new values thousands of times. Each call returns a fresh tree (the values shared) that
    the caller may change, as `apply_overrides` does."""
    try:
        st = path.stat()
        key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)  # (no realpath: a study reads one file thousands of times)
    except FileNotFoundError:
        raise RecipeError(path, "", "no such file") from None
    except OSError as exc:
        raise RecipeError(path, "", f"cannot read: {exc}") from None
    if key not in _PLAIN:
        _PLAIN[key] = _plain(read_toml(path))
    return _tree_copy(_PLAIN[key])


def _tree_copy(node):
    if isinstance(node, dict):
        return {k: _tree_copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_tree_copy(v) for v in node]
    return node


_SECTIONS: dict[tuple, list[Entry]] = {}  # validated sections of plain trees, by their content
_SECTIONS_MAX = 4096


def _frozen(node):
    """A hashable key of a plain tree's content (`read_plain`), exact to the type and the last bit
    (True is not 1, -0.0 not 0.0); TypeError for anything else (a tomlkit item keeps its comment
    where this would not see it)."""
    kind = type(node)
    if kind is Leaf:
        return ("leaf", _frozen(node.value), node.trivia.comment)
    if kind is dict:
        return ("table", tuple((k, _frozen(v)) for k, v in node.items()))
    if kind is list:
        return ("array", tuple(_frozen(v) for v in node))
    if kind in (bool, int, float):
        return (kind.__name__, repr(node))
    if kind is str:
        return ("str", node)
    raise TypeError(kind)


def _table_key(table):
    """`_frozen`, but a leaf of the cached plain tree (every value `apply_overrides` did not
    replace) stands for itself: the key holds it, so it lives, and its identity is its content."""
    if type(table) is not dict:
        raise TypeError(type(table))
    items = tuple(table.items())
    for _, v in items:
        if type(v) is not Leaf:
            return _frozen(table)
    return items


def _read_section_once(path: Path, prefix: str, table, section: Section) -> list[Entry]:
    """`_read_section`, remembered for a plain table: a study loads one recipe with a few new
    values thousands of times, and every section it did not change validates as before."""
    try:
        key = (str(path), prefix, id(section), _table_key(table))
    except TypeError:
        return _read_section(path, prefix, table, section)
    entries = _SECTIONS.get(key)
    if entries is None:
        entries = _read_section(path, prefix, table, section)  # (a refused table raises: nothing kept)
        if len(_SECTIONS) >= _SECTIONS_MAX:
            _SECTIONS.clear()
        _SECTIONS[key] = entries
    return list(entries)


def _read_section(path: Path, prefix: str, table, section: Section) -> list[Entry]:
    fields = {f.name: f for f in section.fields}
    quantity_bases = {f.name for f in section.fields if f.kind == "quantity"}
    entries: dict[str, Entry] = {}
    raw_choice: dict[str, str] = {}
    if not hasattr(table, "items") or isinstance(table, str):
        raise RecipeError(path, prefix, "expected a table")
    # choices first: a quantity's dimension may depend on one
    items = list(table.items())
    for key, item in items:
        f = fields.get(key)
        if f is not None and f.kind == "choice":
            value = item.unwrap() if hasattr(item, "unwrap") else item
            if not isinstance(value, str) or value not in f.choices:
                raise RecipeError(path, f"{prefix}.{key}", _expected(f, None) + f", got {value!r}")
            raw_choice[key] = value
    for key, item in items:
        full = f"{prefix}.{key}"
        value = item.unwrap() if hasattr(item, "unwrap") else item
        f = fields.get(key)
        if f is not None and f.kind == "quantity":
            raise RecipeError(path, full, "a quantity needs its unit in the key; " + _expected(f, _dim(f, raw_choice, section)))
        if f is None:
            split = split_suffix(key, quantity_bases)
            if split is None:
                known = ", ".join(sorted(fields))
                raise RecipeError(path, full, f"unknown key (known in [{prefix}]: {known})")
            base, suffix = split
            f = fields[base]
            dim = _dim(f, raw_choice, section)
            unit = UNITS.get(suffix)
            if unit is None:
                raise RecipeError(path, full, f"unknown unit '{suffix}'; " + _expected(f, dim))
            if unit.dimension != dim:
                raise RecipeError(path, full, f"wrong unit: '{suffix}' is a {unit.dimension} unit; " + _expected(f, dim))
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise RecipeError(path, full, _expected(f, dim) + f", got {value!r}")
            si = to_si(float(value), suffix)
            if not math.isfinite(si) or (f.check is not None and not f.check(si)):
                raise RecipeError(path, full, _expected(f, dim) + f", got {value!r}")
            entry = Entry(f"{prefix}.{base}", key, si, dim, _comment(item))
            name = base
        else:
            name = key
            if f.kind == "choice":
                entry = Entry(full, key, raw_choice[key], None, _comment(item))
            elif f.kind == "string":
                if not isinstance(value, str) or not value.strip():
                    raise RecipeError(path, full, _expected(f, None) + f", got {value!r}")
                entry = Entry(full, key, value, None, _comment(item))
            elif f.kind == "boolean":
                if not isinstance(value, bool):
                    raise RecipeError(path, full, f"expected true or false, got {value!r}")
                entry = Entry(full, key, bool(value), None, _comment(item))
            elif f.kind == "strings":
                if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                    raise RecipeError(path, full, _expected(f, None) + f", got {value!r}")
                entry = Entry(full, key, list(value), None, _comment(item))
            else:
                ok_type = isinstance(value, int) if f.kind == "integer" else isinstance(value, (int, float))
                if isinstance(value, bool) or not ok_type or (f.kind == "number" and not math.isfinite(value)):
                    raise RecipeError(path, full, _expected(f, None) + f", got {value!r}")
                if f.check is not None and not f.check(value):
                    raise RecipeError(path, full, _expected(f, None) + f", got {value!r}")
                entry = Entry(full, key, int(value) if f.kind == "integer" else float(value), None, _comment(item))
        if name in entries:
            raise RecipeError(path, full, f"given twice (also as {entries[name].written})")
        entries[name] = entry
    for f in section.fields:
        if f.required and f.name not in entries:
            written = f"{f.name}_<unit>" if f.kind == "quantity" else f.name
            raise RecipeError(path, f"{prefix}.{written}",
                              "missing; " + _expected(f, _dim(f, raw_choice, section)))
    return list(entries.values())


def _dim(f: Field, raw_choice: dict[str, str], section: Section) -> str | None:
    if f.dimension_from is None:
        return f.dimension
    choice = raw_choice.get(f.dimension_from)
    return section.dimension_map.get(choice) if choice else None


def read_recipe(path: Path, schema: dict[str, Section], doc=None) -> tuple[list[Entry], Any]:
    """Validate a recipe (or an already parsed and overridden document) against a schema."""
    doc = read_toml(path) if doc is None else doc
    entries: list[Entry] = []
    for name in doc:
        if name not in schema:
            raise RecipeError(path, f"[{name}]", "unknown section (known: " + ", ".join(schema) + ")")
    for name, section in schema.items():
        if name not in doc:
            if section.required:
                raise RecipeError(path, f"[{name}]", "missing section")
            continue
        node = doc[name]
        if section.many == "array":
            if not isinstance(node, list):
                raise RecipeError(path, f"[[{name}]]", "expected an array of tables")
            for i, table in enumerate(node):
                entries += _read_section_once(path, f"{name}[{i}]", table, section)
        elif section.many == "named":
            if not hasattr(node, "items"):
                raise RecipeError(path, f"[{name}]", "expected tables")
            for sub, table in node.items():
                entries += _read_section_once(path, f"{name}.{sub}", table, section)
        else:
            entries += _read_section_once(path, name, node, section)
    return entries, doc
