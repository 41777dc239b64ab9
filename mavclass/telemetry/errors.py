"""The one error the log readers raise, in a module every reader imports (no reader imports another)."""

from __future__ import annotations


class TelemetryFileError(ValueError):
    """A log that cannot be read as telemetry; the message names the file and the reason."""


def require_log_file(path: str) -> None:
    """Raise :class:`TelemetryFileError` for a path that is no file, or an empty one (every reader's first check)."""
    import os

    if not os.path.isfile(path):
        raise TelemetryFileError(f"{path}: no such file")
    if os.path.getsize(path) == 0:
        raise TelemetryFileError(f"{path}: empty file")
