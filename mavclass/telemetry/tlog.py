"""The names existing callers import from ``mavclass.telemetry.tlog``, each from the module that owns it.

- :func:`read_tlog`, :func:`open_tlog`: the .tlog reader (:mod:`.tlog_reader`);
- :func:`read_log`, :func:`sniff_log`: any log by content (:mod:`.logfile`);
- :class:`TelemetryFileError`: the readers' one error (:mod:`.errors`);
- ``NON_VEHICLE_TYPES``: MAV_TYPEs that are never vehicles (:mod:`.declared`).

Nothing imports this module back, so it closes no import circle.
"""

from __future__ import annotations

from mavclass.telemetry.declared import NON_VEHICLE_TYPES
from mavclass.telemetry.errors import TelemetryFileError
from mavclass.telemetry.logfile import read_log, sniff_log
from mavclass.telemetry.tlog_reader import MAX_FILE_VEHICLES, TLOG_TYPES, open_tlog, read_tlog

__all__ = ["MAX_FILE_VEHICLES", "NON_VEHICLE_TYPES", "TLOG_TYPES", "TelemetryFileError", "open_tlog", "read_log",
           "read_tlog", "sniff_log"]
