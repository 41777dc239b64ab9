"""``.tlog`` files: what a ground station records, one timestamped MAVLink packet after another.

A record is the 8-byte big-endian UNIX time in microseconds, then the packet
bytes, the layout pymavlink's ``mavutil.mavlink_connection(path)`` and
MAVProxy use.

:func:`write_tlog` writes a whole file atomically (:mod:`sim.atomic`):
a stream that fails part-way leaves the previous file, not half a log.
:class:`TlogRecorder` is a live recording, read while it grows (the
``sim --record`` file appears as soon as streaming starts), so it writes to
its path directly.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from ..atomic import atomic_write, with_parent

_STAMP = struct.Struct(">Q")


def _record(packet: bytes, unix_time: float) -> bytes:
    """One .tlog record: the µs timestamp, then the packet."""
    return _STAMP.pack(int(round(unix_time * 1e6))) + packet


class TlogRecorder:
    """Appends timestamped packets to a ``.tlog`` as they are sent (used by the live streamer)."""

    def __init__(self, path: str | Path, clock: Callable[[], float] | None = None) -> None:
        self.path = with_parent(path)
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self.packets = 0
        self.clock = clock  # stamps of packets written without a time (e.g. the simulated time)

    def write(self, packet: bytes, unix_time: float | None = None) -> None:
        """Record one packet at ``unix_time`` seconds (default: ``clock()``, else now)."""
        t = unix_time if unix_time is not None else self.clock() if self.clock is not None else time.time()
        self._file.write(_record(packet, t))
        self.packets += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TlogRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def write_tlog(path: str | Path, stream: Iterable[tuple[float, bytes]],
               start_unix: float | None = None) -> int:
    """Write a (t seconds, packet) stream to a ``.tlog``; packet t is stamped ``start_unix + t``.

    ``start_unix`` defaults to now; pass a fixed value for reproducible files.
    Returns the number of packets written.
    """
    start = time.time() if start_unix is None else float(start_unix)
    n = 0
    with atomic_write(path, "wb") as f:
        for t, packet in stream:
            f.write(_record(packet, start + t))
            n += 1
    return n
