"""One row of the benchmark table (`python -m pneumactl.bench`): a measured figure beside its
target and the anchor it is compared with, measured in the same run."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Row:
    benchmark: str  # the module: sim, analyze, loop, study, identify, soak
    measure: str  # what was timed
    value: float
    unit: str  # x (a multiple, e.g. of real time), s, ms, us, %, MB
    target: str = ""  # ">= 400", "<= 2.5" in the row's unit; "" for a figure reported beside another
    anchor: str = ""  # what the ratio is against (another row's measure, measured side by side)
    ratio: float | None = None

    @property
    def meets(self) -> bool | None:
        if not self.target or not math.isfinite(self.value):
            return None
        op, bound = self.target.split()
        return self.value >= float(bound) if op == ">=" else self.value <= float(bound)


def markdown(rows: list[Row], title: str, judge: bool = True) -> str:
    """The table; judge=False (a tiny run) leaves the verdicts out: targets hold for the full sizes."""
    lines = [f"### {title}", "", "| benchmark | measure | value | target | meets | ratio (anchor) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        meets = {True: "yes", False: "**no**", None: ""}[r.meets] if judge else ""
        ratio = f"{r.ratio:.3g} ({r.anchor})" if r.ratio is not None else r.anchor
        lines.append(f"| {r.benchmark} | {r.measure} | {r.value:.4g} {r.unit} | {r.target} {r.unit if r.target else ''} "
                     f"| {meets} | {ratio} |")
    return "\n".join(lines) + "\n"


def to_json(rows: list[Row], meta: dict, judge: bool = True) -> str:
    return json.dumps({**meta, "rows": [{**asdict(r), "meets": r.meets if judge else None} for r in rows]},
                      indent=2) + "\n"
