"""Any log file -> Tracks: what a file holds (from its first bytes) and the reader for it.

Here rather than in one of the readers so that no reader imports another:
the readers (tlog_reader.py, dataflash.py, ulog.py) import ``errors`` and
``track``, never this module; this module imports them.
``mavclass.telemetry.tlog`` re-exports ``read_log`` for existing callers.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from mavclass.telemetry.errors import TelemetryFileError
from mavclass.telemetry.track import FILE_CAPACITY, Track

_DATAFLASH_HEAD = b"\xa3\x95"
_ULOG_HEAD = b"ULog"
_SIGNATURES = {
    b"\x89PNG": "a PNG image", b"\xff\xd8\xff": "a JPEG image", b"PK\x03\x04": "a zip archive",
    b"%PDF": "a PDF document", b"\x1f\x8b": "a gzip archive",
}


def ulog_supported() -> bool:
    """True when the PX4 ULog reader (mavclass.telemetry.ulog) is installed in this tree."""
    try:
        return importlib.util.find_spec(f"{__package__}.ulog") is not None
    except (ImportError, ValueError):
        return False


def sniff_log(path: str | os.PathLike, probe: int = 4096) -> str:
    """What a file holds, from its first bytes: "tlog", "dataflash", "dataflash-text", "ulog" or "empty".

    Raises :class:`TelemetryFileError` with the reason for anything else
    (a PX4 ULog too, while the ULog reader is absent).
    """
    p = str(path)
    if not os.path.isfile(p):
        raise TelemetryFileError(f"{p}: " + ("not a regular file" if os.path.exists(p) else "no such file"))
    try:
        with open(p, "rb") as f:
            head = f.read(probe)
    except OSError as exc:  # permissions, I/O errors
        raise TelemetryFileError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if not head:
        return "empty"
    if head.startswith(_ULOG_HEAD):
        if ulog_supported():
            return "ulog"
        raise TelemetryFileError(f"{p}: this is a PX4 ULog (not supported), not a MAVLink telemetry or DataFlash log")
    for sig, what in _SIGNATURES.items():
        if head.startswith(sig):
            raise TelemetryFileError(f"{p}: this is {what}, not a MAVLink telemetry log, a DataFlash log or a PX4 ULog")
    if head.startswith(_DATAFLASH_HEAD):
        return "dataflash"
    if head.startswith(b"FMT,") or head.lstrip().startswith(b"FMT,"):
        return "dataflash-text"
    if len(head) >= 9 and head[8] in (0xFE, 0xFD):
        return "tlog"
    suffix = Path(p).suffix.lower()
    if suffix == ".bin" and _DATAFLASH_HEAD in head:
        return "dataflash"
    if suffix in (".tlog", ".mavlink", ".raw") and (b"\xfe" in head or b"\xfd" in head):
        return "tlog"  # starts mid-record: pymavlink resynchronises
    raise TelemetryFileError(f"{p}: not a log this tool reads: a .tlog (timestamped MAVLink packets), "
                             "a DataFlash .bin or a PX4 .ulg")


_KIND_NAMES = {"tlog": "telemetry log (.tlog)", "ulog": "PX4 ULog", "dataflash": "DataFlash log",
               "dataflash-text": "DataFlash text log"}  # "this tlog log" read twice
_WHAT = {
    "tlog": "HEARTBEAT/LOCAL_POSITION_NED/GLOBAL_POSITION_INT/ATTITUDE",
    "ulog": "vehicle_local_position/vehicle_attitude",
}


def read_log(path: str | os.PathLike, capacity: int = FILE_CAPACITY, stats: dict | None = None) -> dict[tuple[int, int], Track]:
    """Read any supported log (.tlog, DataFlash .bin / text .log, PX4 ULog) into Tracks, chosen by content.

    Raises :class:`TelemetryFileError` (a one-line reason naming the file) for
    empty, unreadable or wrong-format files and for logs with no telemetry.
    """
    kind = sniff_log(path)
    if kind == "empty":
        raise TelemetryFileError(f"{path}: empty file")
    if kind == "tlog":
        from mavclass.telemetry.tlog_reader import read_tlog

        tracks = read_tlog(path, capacity=capacity, stats=stats)
    elif kind == "ulog":
        from mavclass.telemetry.ulog import (
            read_ulog,  # written alongside; imported only when a ULog is met
        )

        tracks = read_ulog(path, capacity=capacity, stats=stats)
    else:
        from mavclass.telemetry.dataflash import read_dataflash

        tracks = read_dataflash(path, capacity=capacity, stats=stats)
    if not any(len(t.position) or len(t.attitude) for t in tracks.values()):
        what = _WHAT.get(kind, "ATT/EKF1/NKF1/XKF1/POS/GPS")
        raise TelemetryFileError(f"{path}: no usable telemetry ({what}) in this {_KIND_NAMES.get(kind, kind)}")
    return tracks
