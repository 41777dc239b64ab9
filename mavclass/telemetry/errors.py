"""The one error the log readers raise, in a module every reader imports (no reader imports another)."""

from __future__ import annotations


class TelemetryFileError(ValueError):
    """A log that cannot be read as telemetry; the message names the file and the reason."""
