"""Send simulated vehicles' MAVLink to any pymavlink connection, paced by the wall clock.

The loop lives here, not in the CLI, so ``mavclass sim``, a later
``mavclass demo`` and tests can all run it, in a thread if they like, and
stop it with an event.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from .encoder import EmittedVehicle, encode_stream
from .tlog_writer import TlogRecorder


class PacketSink(Protocol):
    """Anything with ``write(bytes)``: a pymavlink connection, a socket wrapper, a test double."""

    def write(self, buf: bytes) -> object: ...


@dataclass
class StreamStats:
    """What a streaming run sent."""

    packets: int = 0
    bytes: int = 0
    per_sysid: dict[int, int] = field(default_factory=dict)
    sim_seconds: float = 0.0  # trajectory time covered
    wall_seconds: float = 0.0
    stopped: bool = False  # True if the stop event ended it early


def open_output(to: str) -> PacketSink:
    """A pymavlink connection for writing (``udpout:127.0.0.1:14550``, ``tcp:...``, a serial device, a raw file)."""
    import os
    import stat

    from pymavlink import mavutil

    if to.endswith(".tlog"):
        raise ValueError("a .tlog needs timestamps: send to a link and use record=FILE.tlog (--record)")
    is_device = os.path.exists(to) and stat.S_ISCHR(os.stat(to).st_mode)
    if ":" not in to and not is_device:
        # a plain path: raw MAVLink bytes, as pymavlink writes a log file
        return mavutil.mavlogfile(to, write=True, notimestamps=True)
    return mavutil.mavlink_connection(to, source_system=255, autoreconnect=True)


def stream_vehicles(
    vehicles: Sequence[EmittedVehicle],
    out: PacketSink | str,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    record: str | Path | None = None,
    on_packet: Callable[[float, bytes], None] | None = None,
) -> StreamStats:
    """Send every packet of ``vehicles`` to ``out`` at ``speed`` times real time (0: as fast as possible).

    Packet at trajectory time t leaves at ``start + (t - t_first) / speed`` on
    ``time.monotonic``. ``record`` also writes everything sent to a ``.tlog``
    stamped with the wall-clock send time. Returns early, with
    ``stopped=True``, once ``stop`` is set.
    """
    if speed < 0:
        raise ValueError("speed must be >= 0")
    stop = stop or threading.Event()
    sink = open_output(out) if isinstance(out, str) else out
    recorder = TlogRecorder(record) if record is not None else None
    stats = StreamStats()
    start = time.monotonic()
    t_first: float | None = None
    sysids = [v.sysid for v in vehicles]
    try:
        for t, packet in encode_stream(vehicles):
            if t_first is None:
                t_first = t
            if speed > 0:
                delay = start + (t - t_first) / speed - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    stats.stopped = True
                    break
            if stop.is_set():
                stats.stopped = True
                break
            sink.write(packet)
            if recorder is not None:
                recorder.write(packet)
            if on_packet is not None:
                on_packet(t, packet)
            stats.packets += 1
            stats.bytes += len(packet)
            sysid = packet[5]  # MAVLink 2 header: magic, len, incompat, compat, seq, sysid
            stats.per_sysid[sysid] = stats.per_sysid.get(sysid, 0) + 1
            stats.sim_seconds = t - t_first
    finally:
        stats.wall_seconds = time.monotonic() - start
        if recorder is not None:
            recorder.close()
        if isinstance(out, str) and hasattr(sink, "close"):
            sink.close()
    for s in sysids:
        stats.per_sysid.setdefault(s, 0)
    return stats


def start_streaming(
    vehicles: Sequence[EmittedVehicle], out: PacketSink | str, speed: float = 1.0,
    record: str | Path | None = None,
) -> tuple[threading.Thread, threading.Event, list[StreamStats]]:
    """Run :func:`stream_vehicles` in a daemon thread; returns (thread, stop event, [stats once done])."""
    stop = threading.Event()
    result: list[StreamStats] = []

    def run() -> None:
        result.append(stream_vehicles(vehicles, out, speed, stop, record))

    thread = threading.Thread(target=run, name="mavclass-sim", daemon=True)
    thread.start()
    return thread, stop, result
