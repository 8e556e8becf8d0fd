"""What every command shares: error handling at the boundary, tables, JSON."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
from typing import Any, Callable

import typer

from ..errors import EXIT_FAILED, PneumactlError


def fail(message: str, code: int) -> typer.Exit:
    typer.echo(f"pneumactl: error: {message}", err=True)
    return typer.Exit(code)


def handle_errors(command: Callable) -> Callable:
    """Turn domain errors into one line on stderr and their exit code — never a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (typer.Exit, typer.Abort):
            raise
        except PneumactlError as exc:
            raise fail(str(exc), exc.exit_code) from None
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
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


def table(title: str, columns: list[str]):
    from rich.table import Table

    t = Table(title=title, title_justify="left", show_lines=False)
    for c in columns:
        if c == "value":
            t.add_column(c, justify="right", overflow="fold", max_width=30)
        elif c == "key":
            t.add_column(c, no_wrap=True)
        else:
            t.add_column(c, justify="right" if c == "unit" else "left", overflow="fold")
    return t


def fmt(x: float, digits: int = 6) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.{digits}g}"


def warn_lines(warnings: list[str]) -> None:
    c = console(stderr=True)
    for w in warnings:
        c.print(f"[yellow]warning:[/yellow] {w}")
