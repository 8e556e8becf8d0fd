"""Where a run's log goes: claimed before the run starts, never over an earlier log.

A log is the record of a run that cannot be repeated (a live run above all), so an
existing file is replaced only with `--force`, and two runs started in the same second
get two names: the name is claimed by creating the file exclusively.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

from ..errors import UsageError

DEFAULT_DIR = Path("runs")


def default_name(controller: str, scenario: str, now: _dt.datetime | None = None) -> str:
    now = now or _dt.datetime.now()
    return f"{now:%Y%m%d-%H%M%S}-{controller}-{scenario}.mcap"


def claim_log_path(output: Path | None, controller: str, scenario: str, force: bool = False,
                   option: str = "-o") -> Path:
    """Create the log file (empty) and return its path.

    No ``output``: ``runs/<time>-<controller>-<scenario>.mcap``, with ``-2``, ``-3`` ... when
    taken. An existing directory: the same name inside it. A file that exists: refused unless
    ``force``. Anything that cannot be written is a UsageError naming the path and why."""
    if output is None or output.is_dir():
        folder = DEFAULT_DIR if output is None else output
        stem = default_name(controller, scenario)[:-len(".mcap")]
        _make_folder(folder, option)
        for n in range(1, 1000):
            path = folder / (stem + ("" if n == 1 else f"-{n}") + ".mcap")
            if _create(path, exclusive=True, option=option):
                return path
        raise UsageError(f"{option} {folder}: no free log name for {stem}")
    if output.exists() and not force:
        raise UsageError(f"{option} {output}: the file exists (an earlier log?); pass --force to replace it "
                         "or give another name")
    _make_folder(output.parent, option)
    _create(output, exclusive=False, option=option)
    return output


def _make_folder(folder: Path, option: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{option} {folder}: cannot create the folder: {exc.strerror or exc}") from None


def _create(path: Path, exclusive: bool, option: str) -> bool:
    flags = os.O_WRONLY | os.O_CREAT | (os.O_EXCL if exclusive else os.O_TRUNC)
    try:
        os.close(os.open(path, flags, 0o644))
    except FileExistsError:
        return False
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot write the log there: {exc.strerror or exc}") from None
    return True


def release_if_empty(path: Path) -> None:
    """Give a claimed name back when the run failed before writing anything into it."""
    try:
        if path.stat().st_size == 0:
            path.unlink()
    except OSError:
        pass
