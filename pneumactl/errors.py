"""The one domain exception the CLI turns into a single line and an exit code."""

from __future__ import annotations

# Exit codes shared by every command (see README "Exit codes").
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DATA_LOSS = 3
EXIT_BAD_INPUT_FILE = 65
EXIT_UNAVAILABLE = 69
EXIT_IO_ERROR = 74  # sysexits' EX_IOERR: the disk filled (or refused a write) during the work


class PneumactlError(Exception):
    """An error meant for the user: one line, one exit code."""

    exit_code = EXIT_FAILED

    def __init__(self, message: str, exit_code: int | None = None):
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


class UsageError(PneumactlError):
    """Arguments that cannot be satisfied (bad combination or value)."""

    exit_code = EXIT_USAGE


class BadInputFile(PneumactlError):
    """A recipe, table or log that is missing, malformed or unphysical."""

    exit_code = EXIT_BAD_INPUT_FILE


class RecipeError(BadInputFile):
    """A rig, valve or scenario recipe that fails validation.

    The message always names the file and the key, and says what was expected.
    """

    def __init__(self, path: object, key: str, expected: str):
        self.path = str(path)
        self.key = key
        self.expected = expected
        where = f"{self.path}: {key}: " if key else f"{self.path}: "
        super().__init__(where + expected)


class DiskFull(PneumactlError):
    """The disk filled while a log was written: what reached the disk is kept (exit code 74)."""

    exit_code = EXIT_IO_ERROR


def disk_full(path, exc: OSError | None = None) -> DiskFull:
    why = (exc.strerror if exc is not None and exc.strerror else "No space left on device")
    return DiskFull(f"disk full: {path}: {why}")


def is_disk_full(exc: BaseException) -> bool:
    import errno

    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)
