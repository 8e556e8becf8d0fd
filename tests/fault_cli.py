"""The real `pneumactl` command in a process of its own, with one vendor's native layer
replaced by a stand-in that fails on cue (tests/vendor_devices.py):

    python tests/fault_cli.py SPEC.json pneumactl-args...

SPEC names the stand-ins and their faults ({"ni": {...}, "ul": {...}, "ljm": {...}}, each the
keyword arguments of NiBoard, UlLibrary, LjmLibrary) and a `report` path, where the values each
stand-in's outputs last received are written when the command has ended. A process of its
own, so that its stderr is all a user would see, interpreter shutdown included."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from vendor_devices import LjmLibrary, NiBoard, UlLibrary, import_uldaq_with  # noqa: E402

# festo-slt16's sensors at rest mid-stroke with both chambers near 4 bar (ch. II §5 scaling), 1 mV of noise
_REST_V = np.array([5.0, 3.0, 3.0])


def _volts(k: int) -> np.ndarray:
    return _REST_V + 1e-3 * np.random.default_rng(k).standard_normal(len(_REST_V))


def main() -> None:
    import pytest

    spec = json.loads(Path(sys.argv[1]).read_text())
    # numba's LLVM library is loaded through ctypes on first use: load it before the uldaq
    # stand-in replaces ctypes.CDLL
    import llvmlite.binding

    _ = llvmlite.binding.llvm_version_info
    patch = pytest.MonkeyPatch()
    board = lib = ljm = None
    if "ni" in spec:
        ni = dict(spec["ni"])
        if "late" in ni:  # JSON keys are strings
            ni["late"] = {int(k): tuple(v) for k, v in ni["late"].items()}
        board = NiBoard(volts=_volts, **ni)
        board.install(patch)
    if "ul" in spec:
        ul = dict(spec["ul"])
        ul["block_at"] = {int(k): v for k, v in ul.get("block_at", {}).items()}
        lib = UlLibrary(volts=lambda ch, k: float(_volts(k // 3)[ch % 3]), **ul)
        import_uldaq_with(lib, patch)
    if "ljm" in spec:
        lj = dict(spec["ljm"])
        lj["skip_at"] = {int(k): v for k, v in lj.get("skip_at", {}).items()}
        ljm = LjmLibrary(volts=_volts, **lj)
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # labjack.ljm prints that libLabJackM is absent
            ljm.install(patch)
    sys.argv = ["pneumactl", *sys.argv[2:]]
    from pneumactl.cli.main import main as cli

    code = 0
    try:
        cli()
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        report = {"exit": code}
        if board is not None:
            report["ni"] = {"outputs": board.outputs, "watchdog_cleared_after_s": board.watchdog_cleared_after,
                            "read_timeout_max_s": max(board.read_timeouts, default=None),
                            "cleared_expiration": any(e[0] == "watchdog_control" and e[1] == 1 for e in board.log)}
        if lib is not None:
            report["ul"] = {"outputs": {str(k): v for k, v in lib.outputs.items()}}
        if ljm is not None:
            report["ljm"] = {"outputs": ljm.outputs}
        Path(spec["report"]).write_text(json.dumps(report))
    sys.exit(code)


if __name__ == "__main__":
    main()
