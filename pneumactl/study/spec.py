"""What a study varies and asks, parsed strictly from the command line.

Keys are written as in the recipes (`controller.kp`, `reference.amplitude_mm`,
`friction.coulomb_pos_n`, `load.payload_mass_kg`): a key whose section is a scenario
section changes the scenario, any other the rig recipe. Values are in the key's own unit.
Metrics are the flat names of a run's report (`mean_rise_time_s`,
`max_steady_state_error_m`, ...), in SI.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import UsageError

SCENARIO_SECTIONS = {"scenario", "reference", "controller", "plant", "event"}


def is_scenario_key(key: str) -> bool:
    return key.split(".", 1)[0] in SCENARIO_SECTIONS


def _key(text: str, option: str) -> str:
    key = text.strip()
    if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z0-9_]+){1,2}", key):
        raise UsageError(f"{option} {text!r}: expected a recipe key such as controller.kp or friction.coulomb_pos_n")
    return key


def _number(text: str, option: str, item: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"{option} {item!r}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise UsageError(f"{option} {item!r}: {text!r} is not a finite number")
    return v


@dataclass(frozen=True)
class Param:
    """A value `tune` searches: KEY=LO:HI, or KEY=LO:HI:log for a log-uniform scale."""

    key: str
    low: float
    high: float
    log: bool = False

    @classmethod
    def parse(cls, item: str) -> "Param":
        if "=" not in item:
            raise UsageError(f"--param {item!r}: expected KEY=LO:HI or KEY=LO:HI:log")
        key, rng = item.split("=", 1)
        parts = rng.split(":")
        if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
            raise UsageError(f"--param {item!r}: expected KEY=LO:HI or KEY=LO:HI:log")
        low, high = _number(parts[0], "--param", item), _number(parts[1], "--param", item)
        log = len(parts) == 3
        if not low < high or (log and low <= 0):
            raise UsageError(f"--param {item!r}: expected LO < HI" + (" and LO > 0 for a log scale" if log else ""))
        return cls(_key(key, "--param"), low, high, log)

    def to_search(self, value: float) -> float:
        return math.log10(value) if self.log else value

    def from_search(self, x: float) -> float:
        return 10.0 ** x if self.log else x

    @property
    def bounds(self) -> tuple[float, float]:
        return self.to_search(self.low), self.to_search(self.high)


@dataclass(frozen=True)
class Vary:
    """A value `sweep` draws: uniform:LO:HI, normal:MU:SIGMA, choice:A,B,C or grid:LO:HI:N."""

    key: str
    kind: str
    args: tuple

    @classmethod
    def parse(cls, item: str) -> "Vary":
        if "=" not in item or ":" not in item.split("=", 1)[1]:
            raise UsageError(f"--vary {item!r}: expected KEY=uniform:LO:HI, normal:MU:SIGMA, choice:A,B or grid:LO:HI:N")
        key, dist = item.split("=", 1)
        kind, _, rest = dist.partition(":")
        parts = rest.split(":")
        if kind == "uniform" and len(parts) == 2:
            lo, hi = (_number(p, "--vary", item) for p in parts)
            if not lo < hi:
                raise UsageError(f"--vary {item!r}: expected LO < HI")
            return cls(_key(key, "--vary"), kind, (lo, hi))
        if kind == "normal" and len(parts) == 2:
            mu, sigma = (_number(p, "--vary", item) for p in parts)
            if not sigma > 0:
                raise UsageError(f"--vary {item!r}: expected a positive SIGMA")
            return cls(_key(key, "--vary"), kind, (mu, sigma))
        if kind == "choice" and len(parts) == 1 and parts[0]:
            return cls(_key(key, "--vary"), kind, tuple(_number(p, "--vary", item) for p in parts[0].split(",")))
        if kind == "grid" and len(parts) == 3:
            lo, hi = (_number(p, "--vary", item) for p in parts[:2])
            n = _number(parts[2], "--vary", item)
            if not (lo < hi and n >= 2 and n == int(n) and n <= 10_000):
                raise UsageError(f"--vary {item!r}: expected LO < HI and an integer N of 2 ... 10000")
            return cls(_key(key, "--vary"), kind, (lo, hi, int(n)))
        raise UsageError(f"--vary {item!r}: expected KEY=uniform:LO:HI, normal:MU:SIGMA, choice:A,B or grid:LO:HI:N")

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "normal":
            return float(rng.normal(*self.args))
        if self.kind == "choice":
            return float(self.args[int(rng.integers(len(self.args)))])
        raise ValueError("grid values are enumerated, not drawn")

    def grid(self) -> list[float]:
        return [float(v) for v in np.linspace(*self.args[:2], self.args[2])]


_REQUIRE = re.compile(r"^\s*([a-z_][a-z0-9_]*)\s*(<=|>=|<|>)\s*(\S+)\s*$")


def _bound(metric: str, text: str, item: str) -> float:
    """A requirement's bound in the metric's SI unit: a plain number is in it already; one with a
    unit (`300ms`, `0.1mm`, `5kpa`) is converted, if the unit measures what the metric does."""
    from ..units import SI_SUFFIX, UNITS, to_si

    m = re.fullmatch(r"([-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)\s*([a-z][a-z0-9_]*)", text.strip(), re.I)
    if m is None or m.group(2).lower() not in UNITS:
        return _number(text, "--require", item)
    unit = UNITS[m.group(2).lower()]
    metric_unit = max((sfx for sfx in SI_SUFFIX.values() if metric.endswith("_" + sfx)), key=len, default=None)
    if metric_unit is None or UNITS[metric_unit].dimension != unit.dimension:
        raise UsageError(f"--require {item!r}: {metric} is not a {unit.dimension} (its unit is "
                         f"{metric_unit or 'none'}); give the bound as a plain number in it")
    return _number(repr(to_si(float(m.group(1)), unit.suffix)), "--require", item)


@dataclass(frozen=True)
class Requirement:
    """METRIC<=VALUE (or >=, <, >), in the metric's SI unit."""

    metric: str
    op: str
    value: float

    @classmethod
    def parse(cls, item: str) -> "Requirement":
        m = _REQUIRE.match(item)
        if not m:
            raise UsageError(f"--require {item!r}: expected METRIC<=VALUE, e.g. 'mean_rise_time_s<=0.25'")
        return cls(m.group(1), m.group(2), _bound(m.group(1), m.group(3), item))

    def violation(self, metrics: dict) -> float:
        """0 when met; otherwise how far off, relative to the bound (NaN or missing: 1)."""
        v = metrics.get(self.metric)
        if v is None or not math.isfinite(v):
            return 1.0
        scale = max(abs(self.value), 1e-12)
        if self.op in ("<=", "<"):
            off = v - self.value
            bad = off > 0 or (self.op == "<" and off == 0)
        else:
            off = self.value - v
            bad = off > 0 or (self.op == ">" and off == 0)
        return max(off, 1e-12) / scale if bad else 0.0

    def __str__(self) -> str:
        return f"{self.metric}{self.op}{self.value:g}"


# one term of an objective: a sign, a weight (1e-3, .5, 2) and its '*', a metric name
_TERM = re.compile(r"\s*([+-]?)\s*(?:((?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*\*\s*)?([a-z_][a-z0-9_]*)\s*")


@dataclass(frozen=True)
class Objective:
    """A metric, or a weighted sum such as `rms_tracking_error_m+0.5*max_steady_state_error_m`."""

    terms: tuple[tuple[float, str], ...]

    @classmethod
    def parse(cls, text: str) -> "Objective":
        terms, pos, body = [], 0, text.strip()
        while pos < len(body):  # [+|-][WEIGHT*]METRIC, the sign needed from the second term on
            m = _TERM.match(body, pos)
            if m is None or (terms and not m.group(1)):
                raise UsageError(f"--objective {text!r}: expected METRIC or a sum of [WEIGHT*]METRIC terms, "
                                 "e.g. 'rms_tracking_error_m+0.5*max_overshoot_pct' or '-1e-3*peak_force_n'")
            weight = _number(m.group(2), "--objective", text) if m.group(2) else 1.0
            terms.append((-weight if m.group(1) == "-" else weight, m.group(3)))
            pos = m.end()
        if not terms:
            raise UsageError(f"--objective {text!r}: expected a metric name")
        return cls(tuple(terms))

    def value(self, metrics: dict) -> float:
        total = 0.0
        for w, name in self.terms:
            v = metrics.get(name)
            if v is None or not math.isfinite(v):
                return math.nan
            total += w * v
        return total

    def __str__(self) -> str:
        return " + ".join(name if w == 1 else f"{w:g}*{name}" for w, name in self.terms)
