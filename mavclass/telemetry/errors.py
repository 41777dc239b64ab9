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


TRUNCATED = "truncated"
"""The note a log cut mid-record gets (``label``'s note / reason): the reader kept what came before."""


def mark_truncated(tracks: dict, cut: bool, stats: dict | None = None) -> None:
    """Record on every Track (``track.truncated``) and in ``stats`` whether the file ends mid-record."""
    for tr in tracks.values():
        tr.truncated = bool(cut)
    if stats is not None:
        stats[TRUNCATED] = bool(cut)


def tlog_ends_mid_record(conn, last_message, path: str) -> bool:
    """True when a .tlog read to its end stops inside a record: pymavlink holds a partial packet, or
    bytes (a cut timestamp) follow the last packet read."""
    import os

    if conn.mav.buf_len() > 0:
        return True
    if last_message is None:
        return False
    tail = bytes(last_message.get_msgbuf())
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            f.seek(max(0, size - len(tail)))
            return f.read() != tail
    except OSError:
        return False


def dataflash_ends_mid_record(reader) -> bool:
    """True when DFReader stopped before the end of a binary log inside a record: the bytes left are
    the start of a record header, or the body of a record whose header it read but could not complete."""
    offset, size, data = getattr(reader, "offset", None), getattr(reader, "data_len", None), \
        getattr(reader, "data_map", None)
    formats = getattr(reader, "formats", {})
    if offset is None or size is None or data is None or offset >= size:
        return False
    try:
        left = size - offset
        if left < 3 and data[offset] == 0xA3:
            return True
        hdr = bytes(data[max(offset - 3, 0):offset])
        fmt = formats.get(hdr[2]) if len(hdr) == 3 and hdr[:2] == b"\xa3\x95" else None
        return fmt is not None and left < fmt.len - 3
    except (ValueError, TypeError, IndexError, AttributeError):  # a closed map, an odd reader
        return False
