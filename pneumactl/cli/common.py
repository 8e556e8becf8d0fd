"""What every command shares: error handling at the boundary, tables, JSON."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

import typer

from ..errors import EXIT_FAILED, PneumactlError


def fail(message: str, code: int) -> typer.Exit:
    typer.echo(f"pneumactl: error: {message}", err=True)
    return typer.Exit(code)


OVERLAY_HELP = "A recipe overlay (identify --write): its [simulated_plant] values over the rig recipe's."


def overlay_sets(overlay: "Path | None") -> list[str]:
    """The rig overrides an --overlay file gives (none without one)."""
    if overlay is None:
        return []
    from ..rig.overlay import overlay_overrides

    return overlay_overrides(overlay)


def writable_file(path: Path, option: str) -> Path:
    """An output file the command can write (checked before the work, so a typo costs nothing):
    not a folder, its folder creatable, the file creatable. UsageError naming the option if not."""
    from ..errors import UsageError

    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT, 0o644))
        if not existed:
            path.unlink()
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write there: {exc.strerror or exc}") from None
    return path


def quiet_end_of_pipe() -> typer.Exit:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again; exit 0."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return typer.Exit(0)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so it unwinds as from Ctrl-C (exit 143)."""


def terminate_as_interrupt() -> None:
    """For a long command with helpers of its own (a process pool): SIGTERM ends it as Ctrl-C
    does, through its cleanup, instead of killing it and leaving the helpers behind. SIGINT is
    set explicitly too: a command started in the background (`cmd &`) inherits it ignored."""
    import signal

    def handler(signum, _frame):
        raise Terminated()

    try:
        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (a test runner's): leave the signals as they are
        pass


def handle_errors(command: Callable) -> Callable:
    """Turn domain errors into one line on stderr and their exit code — never a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except BrokenPipeError:  # `pneumactl ... | head`: the reader had enough, a normal end
            raise quiet_end_of_pipe() from None
        except PneumactlError as exc:
            raise fail(str(exc), exc.exit_code) from None
        except Terminated:
            raise fail("terminated (SIGTERM)", 143) from None
        except KeyboardInterrupt:
            raise fail("interrupted", 130) from None
        except Exception as exc:  # a bug: still one line, the traceback on request
            if os.environ.get("PNEUMACTL_DEBUG"):
                raise
            raise fail(f"internal error: {type(exc).__name__}: {exc} "
                       "(set PNEUMACTL_DEBUG=1 for the traceback)", EXIT_FAILED) from None

    return wrapper


def _clean(obj: Any) -> Any:
    """JSON has no NaN/inf: write them as null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return _clean(obj.item())
    return obj


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(_clean(obj), indent=2) + "\n")


def console(stderr: bool = False):
    """A console that prints text as written: markup off, so a unit such as `[ms]` or `[kPa]`
    in a header, a recipe value or a path is never taken for a style tag. Colour goes through
    `styled()` instead."""
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:  # rich's own exits 1; a closed pipe is a normal end
            self.quiet = True
            raise BrokenPipeError

    return _Console(stderr=stderr, highlight=False, markup=False)


def styled(*parts):
    """One line from plain strings and (text, style) pairs, e.g. styled(("warning:", "yellow"), " ", msg)."""
    from rich.text import Text

    return Text.assemble(*parts)


def new_app(**kwargs) -> typer.Typer:
    """A typer app whose help is printed as written (no rich markup: `[s]` and `[kPa]` stay); in a
    command list its whole one-line help is shown (click's own short help stops at the first full
    stop, which cut "Valve characterisation (ch." mid-citation)."""
    if "help" in kwargs and "short_help" not in kwargs:
        kwargs["short_help"] = kwargs["help"]
    return typer.Typer(rich_markup_mode=None, **kwargs)


def _cell_widths(cell) -> tuple[int, int]:
    """(longest word, longest line) of a cell as printed."""
    from rich.cells import cell_len

    text = cell.plain if hasattr(cell, "plain") else str(cell)
    words = [cell_len(w) for w in text.split()]
    return max(words, default=0), max((cell_len(line) for line in text.splitlines()), default=0)


def _word_widths(columns: list, rows: list[tuple], budget: int) -> list[int] | None:
    """Column widths within `budget` that never cut a word: each column gets its longest word, and
    what is left goes to the columns that would wrap, in proportion to what they lack. None when
    everything fits as it is, or when even the words alone do not fit (rich folds then)."""
    need = [_cell_widths(c.header) for c in columns]
    for row in rows:
        for i, cell in enumerate(row):
            word, line = _cell_widths(cell)
            need[i] = (max(need[i][0], word), max(need[i][1], line))
    low, high = [n[0] for n in need], [max(n) for n in need]
    if sum(high) <= budget or sum(low) > budget:
        return None
    spare, lack = budget - sum(low), [h - lo for h, lo in zip(high, low)]
    widths = [lo + int(spare * d / sum(lack)) for lo, d in zip(low, lack)]
    return widths


def table(title: str, columns: list[str]):
    """A table for a terminal: at its natural width when that fits, else wrapped at spaces so that
    no name (a scenario, a rig, a key, a header word) is cut in two."""
    from rich.table import Table

    class _Table(Table):
        def add_row(self, *cells, **kwargs):
            super().add_row(*cells, **kwargs)
            self._cells = getattr(self, "_cells", [])
            self._cells.append(cells)

        def __rich_console__(self, console, options):
            borders = len(self.columns) + 1 if self.box else 0
            budget = options.max_width - borders - sum(2 for _ in self.columns)  # a space each side
            widths = _word_widths(self.columns, getattr(self, "_cells", []), budget)
            for column, width in zip(self.columns, widths or ()):
                column.width, column.max_width = width, None
            yield from super().__rich_console__(console, options)

    t = _Table(title=title, title_justify="left", show_lines=False)
    for c in columns:
        if c == "value":
            t.add_column(c, justify="right", overflow="fold", max_width=30)
        elif c == "key":
            t.add_column(c, no_wrap=True)
        else:
            t.add_column(c, justify="right" if c == "unit" else "left", overflow="fold")
    return t


def fmt(x: float, digits: int = 6, missing: str = "-") -> str:
    """A number for a table; None and NaN (not measured) print as `missing`, never `nan`."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return missing
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def warn_lines(warnings: list[str]) -> None:
    c = console(stderr=True)
    for w in warnings:
        c.print(styled(("warning:", "yellow"), " ", w))


class ProgressBar:
    """The one progress display of every long command: a bar with an M/N count (or a percentage)
    and a note (e.g. the best score so far) on a terminal; a plain line every few seconds otherwise
    (a pipe, a CI log). ``after_s``: nothing until the work has taken that long (a short
    simulation shows none); ``percent``: the share done instead of the count."""

    PLAIN_EVERY_S = 5.0

    def __init__(self, label: str, total: int, *, after_s: float = 0.0, percent: bool = False):
        self.label, self.total, self.t0, self.tty = label, total, time.perf_counter(), sys.stderr.isatty()
        self.after_s, self.percent = after_s, percent
        self.bar = self.task = None
        self.next_line = after_s  # the first update past it prints: the work has started

    def update(self, done: int, extra: str = "", total: int | None = None) -> None:
        self.total = total if total is not None else self.total
        elapsed = time.perf_counter() - self.t0
        if elapsed < self.after_s or not self.total:
            return
        if not self.tty:
            if elapsed >= self.next_line or done >= self.total:
                self.next_line = elapsed + self.PLAIN_EVERY_S
                count = f"{100.0 * done / self.total:.0f} %" if self.percent else f"{done}/{self.total}"
                typer.echo(f"pneumactl: {self.label}: {count} after {elapsed:.0f} s {extra}".rstrip(), err=True)
            return
        if self.bar is None:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            count = TextColumn("{task.percentage:>3.0f}%") if self.percent else MofNCompleteColumn()
            self.bar = Progress(TextColumn(self.label), BarColumn(), count, TimeRemainingColumn(),
                                TextColumn("{task.fields[extra]}"), console=console(stderr=True), transient=True)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=self.total, extra="")
        self.bar.update(self.task, completed=done, total=self.total, extra=extra)

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def report_with_progress(path: Path, columns: dict, **options) -> dict:
    """log_report.analyze_file, with a progress bar while a long log is reported in passes."""
    from ..analyze.log_report import analyze_file

    bar = ProgressBar(f"analyze {path.name}", 0, after_s=1.0, percent=True)
    try:
        return analyze_file(path, columns, on_progress=lambda k, done, rows: bar.update(done, f"pass {k}", total=rows),
                            **options)
    finally:
        bar.stop()
