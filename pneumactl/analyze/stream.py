"""`analyze` of a log too long to hold: the report read as a few passes over the log's chunks, each
section an accumulator, so memory is that of a chunk and of the events found (steps, hops),
whatever the length of the run (issue 24: a 24-hour run and its report in fixed memory).

The reports are defined by the in-memory code (`log_report`, `report`, `metrics`, `hopping`): the
accumulators here compute the same numbers from the same samples. Maxima, minima, crossings and
counts are exact; a mean over a window is taken over the window's samples gathered, as the
in-memory code takes it, so it is bit-identical; a mean over the whole run (the tracking error's
rms) is summed block by block and may differ from numpy's pairwise sum in the last bits, and so
may a frequency fit's (normal equations summed block by block, not one lstsq).
tests/test_analyze_stream.py holds both paths to the same report on every sample log.

A pass reads only what the report reads (`columns`). Pass 1 finds what the report's later passes
depend on (the reference's range and steps, the foot's flights, the contacts, the last sample's
time); passes 2 to 4 measure the windows those define (a contact's final force before its settling,
the command's final value before its decay). A log that cannot be streamed exactly is read whole
instead (`NotStreamable`): one without an intact summary (a damaged or cut log), channels of
unequal length (lost messages), NaN samples or rows out of time order.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..log import schemas
from ..log.reader import RunLog, channel_plan, stream_log

# topics whose rows are paired index by index (one row per control step, as the in-memory report
# pairs them); the others (the plant truth) are read as their own streams
PAIRED_TOPICS = (schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.ESTIMATE_TOPIC, schemas.COMMAND_TOPIC)
# at most this many of one kind of event are kept (reference jumps, distinct time steps); a log with
# more is read whole
MAX_EVENTS = 1 << 20
SPLIT_ROWS: int | None = None  # blocks of at most this many rows (None: a chunk's); for tests


class NotStreamable(Exception):
    """This log's report cannot be computed exactly in passes: read it whole."""


class Block:
    """The next rows of the paired topics, aligned: row i of every column is the same control step."""

    def __init__(self, start: int, columns: dict[tuple[str, str], np.ndarray]):
        self.start, self.columns = start, columns
        self.n = len(next(iter(columns.values()))) if columns else 0

    def col(self, topic: str, field: str) -> np.ndarray:
        return self.columns[(topic, field)]


class _Aligner:
    """Rows of the paired topics as they come, chunk by chunk, handed on as aligned blocks."""

    def __init__(self, fields: dict[str, tuple[str, ...]], on_block):
        self.fields = {t: f for t, f in fields.items() if f}
        self.pending: dict[str, list[np.ndarray]] = {t: [] for t in self.fields}
        self.held = dict.fromkeys(self.fields, 0)
        self.emitted = 0
        self.on_block = on_block

    def add(self, topic: str, rows: np.ndarray) -> None:
        if topic not in self.pending or not len(rows):
            return
        self.pending[topic].append(rows)
        self.held[topic] += len(rows)
        k = min(self.held.values())
        while k:  # (in pieces of at most SPLIT_ROWS: tests cut the blocks small to try every boundary)
            step = min(k, SPLIT_ROWS or k)
            self._emit(step)
            k -= step

    def _emit(self, k: int) -> None:
        columns = {}
        for topic, parts in self.pending.items():
            rows = parts[0] if len(parts) == 1 else np.concatenate(parts)
            head, rest = rows[:k], rows[k:]
            self.pending[topic] = [rest] if len(rest) else []
            self.held[topic] = len(rest)
            if np.isnan(head).any():
                raise NotStreamable("NaN samples")
            for j, f in enumerate(self.fields[topic]):
                columns[(topic, f)] = head[:, j]
        self.on_block(Block(self.emitted, columns))
        self.emitted += k

    def finish(self) -> None:
        if any(self.held.values()):
            raise NotStreamable("channels of unequal length")


def run_pass(path: Path, columns: dict[str, tuple[str, ...]], fields: dict[str, tuple[str, ...]],
             sections: list, on_rows=None) -> RunLog:
    """One read of the log: every section's `block` with each aligned block, `free` with each block of
    the other topics; ``on_rows(rows read so far)`` after each block (progress). Raises NotStreamable
    for rows out of time order."""
    paired = {t: f for t, f in fields.items() if t in PAIRED_TOPICS}

    def on_block(blk: Block) -> None:
        for s in sections:
            s.block(blk)
        if on_rows is not None:
            on_rows(blk.start + blk.n)

    aligner = _Aligner(paired, on_block)
    last_time: dict[str, int] = {}

    def sink(topic: str, names: tuple[str, ...], times: np.ndarray, rows: np.ndarray) -> None:
        if len(times):
            if (times[0] < last_time.get(topic, 0)) or (len(times) > 1 and bool(np.any(times[1:] < times[:-1]))):
                raise NotStreamable("messages out of time order")
            last_time[topic] = int(times[-1])
        if topic in paired:
            aligner.add(topic, rows)
        else:
            for lo in range(0, len(rows), SPLIT_ROWS or max(len(rows), 1)):
                for s in sections:
                    s.free(topic, names, rows[lo:lo + (SPLIT_ROWS or len(rows))])

    log = stream_log(path, columns, sink)
    aligner.finish()
    return log


class _Section:
    """An accumulator: `block` and `free` during a pass, `plan(log)` after the first, `end_pass`
    after each (True: it wants another), `result` at the end."""

    def __init__(self, fields: dict[str, tuple[str, ...]]):
        self.fields = fields
        self.pass_no = 1

    def has(self, topic: str, field: str) -> bool:
        return field in self.fields.get(topic, ())

    def block(self, blk: Block) -> None:
        pass

    def free(self, topic: str, names: tuple[str, ...], rows: np.ndarray) -> None:
        pass

    def plan(self, log: RunLog) -> None:
        pass

    def end_pass(self) -> bool:
        self.pass_no += 1
        return False


class DiffMedian:
    """np.median(np.diff(t)) of a column streamed: the distinct steps and their counts (a control
    grid has a handful)."""

    def __init__(self):
        self.counts: dict[float, int] = {}
        self.last: float | None = None
        self.n = 0

    def feed(self, t: np.ndarray) -> None:
        if not len(t):
            return
        d = np.diff(t) if self.last is None else np.diff(t, prepend=self.last)
        self.last = float(t[-1])
        values, counts = np.unique(d, return_counts=True)
        for v, c in zip(values.tolist(), counts.tolist()):
            self.counts[v] = self.counts.get(v, 0) + c
        self.n += len(d)
        if len(self.counts) > MAX_EVENTS:
            raise NotStreamable("too many distinct time steps")

    def median(self) -> float:
        if not self.n:
            return math.nan
        keys = sorted(self.counts)
        cum = np.cumsum([self.counts[k] for k in keys])
        lo, hi = (self.n - 1) // 2, self.n // 2
        a, b = keys[int(np.searchsorted(cum, lo, side="right"))], keys[int(np.searchsorted(cum, hi, side="right"))]
        return float(np.mean(np.array([a, b]))) if lo != hi else float(a)


class TimeStats:
    """First and last sample, count and median step of a time column."""

    def __init__(self):
        self.n, self.first, self.last = 0, math.nan, math.nan
        self.steps = DiffMedian()

    def feed(self, t: np.ndarray) -> None:
        if not len(t):
            return
        if not self.n:
            self.first = float(t[0])
        self.last = float(t[-1])
        self.n += len(t)
        self.steps.feed(t)


class _LastOutside:
    """The last index where a condition held and the time one sample after it, streamed (for
    "the first time after which it stays inside")."""

    def __init__(self):
        self.last = -1
        self.t_after: float | None = None
        self.pending = False

    def feed(self, start: int, mask: np.ndarray, t: np.ndarray) -> None:
        if not len(t):
            return
        if self.pending:
            self.t_after, self.pending = float(t[0]), False
        idx = np.flatnonzero(mask)
        if len(idx):
            k = int(idx[-1])
            self.last = start + k
            if k + 1 < len(t):
                self.t_after, self.pending = float(t[k + 1]), False
            else:
                self.t_after, self.pending = None, True


class _Gather:
    """The samples of a column inside a window [lo, hi) of time (or of index), gathered: a window
    mean taken as the in-memory code takes it."""

    def __init__(self):
        self.parts: list[np.ndarray] = []

    def add(self, values: np.ndarray) -> None:
        if len(values):
            self.parts.append(np.array(values))

    def values(self) -> np.ndarray:
        return np.concatenate(self.parts) if self.parts else np.zeros(0)


class _Crossings:
    """Crossing times of a column's mid-level (report._period_s), streamed."""

    def __init__(self, mid: float):
        self.mid = mid
        self.carry: tuple[float, float] | None = None  # (t, centred) of the sample before the block
        self.times: list[np.ndarray] = []
        self.count = 0

    def feed(self, t: np.ndarray, x: np.ndarray) -> None:
        if not len(t):
            return
        centred = x - self.mid
        if self.carry is not None:
            tt, cc = np.concatenate(([self.carry[0]], t)), np.concatenate(([self.carry[1]], centred))
        else:
            tt, cc = t, centred
        above = cc >= 0
        i = np.flatnonzero(above[:-1] != above[1:])
        if len(i):
            self.times.append(tt[i] + (tt[i + 1] - tt[i]) * cc[i] / (cc[i] - cc[i + 1]))
            self.count += len(i)
            if self.count > MAX_EVENTS:
                raise NotStreamable("too many crossings of the reference's mid-level")
        self.carry = (float(t[-1]), float(centred[-1]))

    def period(self) -> float:
        if self.count < 2:
            return math.nan
        return float(2.0 * np.median(np.diff(np.concatenate(self.times))))


class GeneralStream(_Section):
    """What `log_report.general` reads of the samples: the state's time column (or the reference's)."""

    def __init__(self, fields):
        super().__init__(fields)
        st = schemas.STATE_TOPIC
        self.topic = st if st in fields and "t_s" in fields[st] else schemas.REFERENCE_TOPIC
        self.times = TimeStats()

    def block(self, blk: Block) -> None:
        if self.pass_no == 1 and self.has(self.topic, "t_s"):
            self.times.feed(blk.col(self.topic, "t_s"))

    def result(self) -> tuple[int, float, float, float]:
        """(samples, first t, last t, median step) for log_report.general."""
        s = self.times
        return s.n, s.first, s.last, s.steps.median() if s.n > 2 else math.nan


# log_report.SECTIONS that have an accumulator (stream_sections.py), in stream_report's order
STREAMED_SECTIONS = ("chapter2", "hopping", "oscillation", "contact", "passivity", "pressure_tracking", "playback")


def stream_report(path: str | Path, columns: dict[str, tuple[str, ...]], max_listed: int | None = None,
                  plan: dict | None = None, on_progress=None) -> dict:
    """The `analyze` report of a log, read in passes (see the module's docstring); NotStreamable when
    it cannot be streamed exactly. ``max_listed``: list at most so many steps, hops and cycles
    (log_report.limit_listed), so that a day's summary does not hold fifty thousand. ``plan``: the
    log's `channel_plan` for these columns, when the caller has read it. ``on_progress(pass, rows read,
    rows)`` as each pass goes (a day's log takes a minute)."""
    from .log_report import SECTIONS, report_from_sections
    from .stream_sections import (
        Chapter2Stream,
        ContactStream,
        HoppingStream,
        OscillationStream,
        PassivityStream,
        PlaybackStream,
        PressureTrackingStream,
    )

    unstreamed = [name for name, _ in SECTIONS if name not in STREAMED_SECTIONS]
    if unstreamed:  # (a section added to log_report without its accumulator here: read whole, not left out)
        raise NotStreamable(f"no accumulator for the {', '.join(unstreamed)} report")
    plan = plan if plan is not None else channel_plan(path, columns)
    if plan is None:
        raise NotStreamable("no intact summary")
    fields = {t: f for t, (f, _) in plan.items()}
    counts = {plan[t][1] for t in plan if t in PAIRED_TOPICS and plan[t][0]}
    if len(counts) > 1:
        raise NotStreamable("channels of unequal length")
    general = GeneralStream(fields)
    chapter2, hopping = Chapter2Stream(fields, max_listed), HoppingStream(fields, max_listed)
    oscillation = OscillationStream(fields, max_listed)
    pressure, playback, passivity = PressureTrackingStream(fields), PlaybackStream(fields), PassivityStream(fields)
    contact = ContactStream(fields)
    sections = [general, chapter2, hopping, oscillation, contact, passivity, pressure, playback]
    rows = max(counts, default=0)

    def progress(k: int):
        return None if on_progress is None else (lambda done: on_progress(k, done, rows))

    log = run_pass(Path(path), columns, fields, sections, progress(1))
    if log.partial or not log.complete:
        raise NotStreamable("the log is damaged")
    for s in sections:
        s.plan(log)
    more, k = [s for s in sections if s.end_pass()], 1
    while more:
        k += 1
        run_pass(Path(path), columns, fields, more, progress(k))
        more = [s for s in more if s.end_pass()]
    named = dict(zip(STREAMED_SECTIONS, (chapter2, hopping, oscillation, contact, passivity, pressure, playback)))
    return report_from_sections(log, general.result(), **{name: s.result(log) for name, s in named.items()})

