"""Send simulated vehicles' MAVLink to any pymavlink connection, paced by the wall clock.

The loop lives here, not in the CLI, so ``mavclass sim``, a later
``mavclass demo`` and tests can all run it, in a thread if they like, and
stop it with an event.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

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
    behind: float = 0.0  # s the stream fell behind its pace (simulation slower than --speed asked)


class SimClock:
    """Simulated time as UNIX time: a recording stamped with it carries the flight's own time line
    (``--speed 0`` or a slow simulation do not squeeze or stretch it)."""

    def __init__(self, unix_start: float | None = None) -> None:
        self.unix_start = time.time() if unix_start is None else float(unix_start)
        self.t = 0.0  # stream seconds of the packet being sent

    def __call__(self) -> float:
        return self.unix_start + self.t


MAX_LATE_S = 0.25  # a packet later than this re-bases the pace (the stream runs behind, it does not burst)


def send_paced(
    packets: Iterable[tuple[float, bytes]],
    sink: PacketSink,
    speed: float,
    stop: threading.Event,
    recorder: TlogRecorder | None = None,
    on_packet: Callable[[float, bytes], None] | None = None,
    stats: StreamStats | None = None,
    clock: SimClock | None = None,
    rebase: bool = False,
) -> StreamStats:
    """Send (t, packet) pairs at ``speed`` times real time (0: at once), updating ``stats`` as it goes.

    Packet t leaves at ``start + (t - t_first) / speed`` on ``time.monotonic``. With ``rebase``, a
    packet that comes more than ``MAX_LATE_S`` too late (a simulation slower than asked) re-bases
    the pace and ``stats.behind`` grows, rather than a burst going out to catch up; without it a
    late sender catches up (precomputed packets: the lateness is the sender's own). ``recorder`` gets each packet stamped with ``clock`` (the
    simulated time; default: a clock started now).
    """
    stats = stats if stats is not None else StreamStats()
    clock = clock if clock is not None else SimClock()
    start = time.monotonic()
    t_first: float | None = None
    try:
        for t, packet in packets:
            if t_first is None:
                t_first = t
            if speed > 0:
                due = start + (t - t_first) / speed
                delay = due - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    stats.stopped = True
                    break
                if rebase and delay < -MAX_LATE_S:
                    start -= delay
                    stats.behind -= delay
            if stop.is_set():
                stats.stopped = True
                break
            clock.t = t - t_first
            sink.write(packet)
            if recorder is not None:
                recorder.write(packet, clock())
            if on_packet is not None:
                on_packet(t, packet)
            stats.packets += 1
            stats.bytes += len(packet)
            sysid = packet[5]  # MAVLink 2 header: magic, len, incompat, compat, seq, sysid
            stats.per_sysid[sysid] = stats.per_sysid.get(sysid, 0) + 1
            stats.sim_seconds = t - t_first
    finally:
        stats.wall_seconds = time.monotonic() - start
    return stats


def ahead(chunks: Iterable[Any], stop: threading.Event, lookahead: int = 3) -> Iterator[Any]:
    """Items of ``chunks`` made in a background thread, up to ``lookahead`` ahead of the consumer.

    The simulation flies the next chunks while the current one is sent; an error in it is raised
    here, in the consumer, and ``stop`` (or closing this generator) ends the producer.
    """
    q: queue.Queue = queue.Queue(maxsize=max(lookahead, 1))
    end = object()
    quit_ = threading.Event()

    def put(entry: tuple) -> bool:
        """Queue ``entry`` unless asked to stop first; False when stopped."""
        while not (stop.is_set() or quit_.is_set()):
            try:
                q.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        item: Any = end
        try:
            for item in chunks:
                if not put(("item", item)):
                    return
            item = end
        except BaseException as exc:  # handed to the consumer
            item = exc
        finally:
            put(("end", item))

    worker = threading.Thread(target=produce, name="mavclass-sim-fly", daemon=True)
    worker.start()
    try:
        while True:
            try:
                kind, item = q.get(timeout=0.1)
            except queue.Empty:
                if stop.is_set():
                    return
                continue
            if kind == "end":
                if isinstance(item, BaseException):
                    raise item
                return
            yield item
    finally:
        quit_.set()


def stream_fleet(
    fleet: Any,
    out: PacketSink | str,
    speed: float = 1.0,
    stop: threading.Event | None = None,
    record: str | Path | None = None,
    on_packet: Callable[[float, bytes], None] | None = None,
    stats: StreamStats | None = None,
    clock: SimClock | None = None,
    lookahead: int = 3,
    recorder: TlogRecorder | None = None,
) -> StreamStats:
    """Fly a :class:`sim.mavlink.live_fleet.StreamingFleet` chunk by chunk and send it as it is flown.

    The first packet goes out as soon as the first chunk is flown; ``stats`` (if given) is
    updated while it runs, for a progress display. ``record`` as :func:`stream_vehicles`, or an open
    ``recorder`` (closed here too).
    """
    if speed < 0:
        raise ValueError("speed must be >= 0")
    stop = stop or threading.Event()
    sink = open_output(out) if isinstance(out, str) else out
    clock = clock if clock is not None else SimClock()
    if record is not None:
        recorder = TlogRecorder(record)
    stats = stats if stats is not None else StreamStats()
    chunks = ahead(fleet.chunks(), stop, lookahead)
    try:
        send_paced((p for c in chunks for p in c.packets), sink, speed, stop, recorder, on_packet, stats, clock,
                   rebase=True)
    finally:
        chunks.close()
        if recorder is not None:
            recorder.close()
        if isinstance(out, str) and hasattr(sink, "close"):
            sink.close()
    for v in fleet.vehicles:
        stats.per_sysid.setdefault(v.sysid, 0)
    return stats


class UdpOut:
    """``udpout:HOST:PORT`` as pymavlink sends it (datagrams to one address, send errors ignored),
    without importing ``pymavlink.mavutil`` (a tenth of a second before the first packet)."""

    def __init__(self, host: str, port: int) -> None:
        import socket

        family, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        self.address = addr
        self.sock = socket.socket(family, socket.SOCK_DGRAM)

    def write(self, buf: bytes) -> None:
        try:
            self.sock.sendto(buf, self.address)
        except OSError:  # nobody listening, network down: a radio link loses packets too
            pass

    def close(self) -> None:
        self.sock.close()


def open_output(to: str) -> PacketSink:
    """A pymavlink connection for writing (``udpout:127.0.0.1:14550``, ``tcp:...``, a serial device, a raw file)."""
    import os
    import stat

    if to.endswith(".tlog"):
        raise ValueError("a .tlog needs timestamps: send to a link and use record=FILE.tlog (--record)")
    scheme, _, rest = to.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme == "udpout" and host and port.isdigit() and 0 < int(port) < 65536:
        return UdpOut(host.strip("[]"), int(port))
    from pymavlink import mavutil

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
    stamped with the simulated time (from now: at ``speed`` 1 that is the send
    time). Returns early, with ``stopped=True``, once ``stop`` is set.
    """
    if speed < 0:
        raise ValueError("speed must be >= 0")
    stop = stop or threading.Event()
    sink = open_output(out) if isinstance(out, str) else out
    recorder = TlogRecorder(record) if record is not None else None
    stats = StreamStats()
    try:
        send_paced(encode_stream(vehicles), sink, speed, stop, recorder, on_packet, stats)
    finally:
        if recorder is not None:
            recorder.close()
        if isinstance(out, str) and hasattr(sink, "close"):
            sink.close()
    for v in vehicles:
        stats.per_sysid.setdefault(v.sysid, 0)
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
