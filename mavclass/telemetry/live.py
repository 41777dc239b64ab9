"""Live MAVLink link: a reader thread turns packets from any pymavlink connection into Tracks.

Design (why):

- One reader thread owns the pymavlink connection (parsing and sending stay
  single-threaded, as pymavlink expects). Requests to send (e.g.
  SET_MESSAGE_INTERVAL) are queued and sent by that thread.
- The vehicle table is bounded: at most ``max_vehicles`` Tracks keyed
  (system id, component id), each a ring of the last ``capacity`` samples per
  stream. A new vehicle beyond the cap evicts another (see flood resistance
  below). Vehicles silent for ``stale_after`` seconds are dropped.
- Consumers call :meth:`LiveLink.snapshot`, which copies the recent part of
  every Track under a short lock; the copy is theirs, so a slow consumer never
  holds up packet intake (the lock is held only for the copy, the reader holds
  it for at most one batch of packets).
- Messages are routed into the bounded table as the tlog reader routes them;
  admission, eviction and flood resistance are in
  :mod:`mavclass.telemetry.vehicle_table`, the packet reader (whole
  datagrams, byte streams) in :mod:`mavclass.telemetry.live_reader`, the
  connection opening in :mod:`mavclass.telemetry.connection`.
- ``forward`` (``listen --forward``, :mod:`mavclass.telemetry.forwarding`): every chunk
  read is passed on unchanged before it is parsed; what the sinks send back
  is queued to the vehicles.
- Bad input is counted, never raised: pymavlink's BAD_DATA by reason (CRC,
  prefix, signature, other), parser exceptions, and the Tracks' own sample
  drops (non-finite, absurd, duplicate, reordered).
- With ``signing_key`` the link accepts only MAVLink 2 packets signed with
  that key (:mod:`mavclass.telemetry.signing`); the others are counted as
  ``unsigned``, ``bad_signature``, ``replay`` or ``stale_timestamp``.
"""

from __future__ import annotations

import collections
import threading
import time
from collections import OrderedDict, deque
from typing import Any

from mavclass.outputs.atomic import with_parent
from mavclass.telemetry.connection import open_connection
from mavclass.telemetry.live_reader import LinkReader, _bad_reason  # noqa: F401 - _bad_reason re-exported
from mavclass.telemetry.routing import MESSAGE_IDS, SystemParameters
from mavclass.telemetry.signing import SignatureVerifier
from mavclass.telemetry.track import LIVE_CAPACITY, Track
from mavclass.telemetry.vehicle_table import (  # noqa: F401 - re-exported
    _LEVEL_UP,
    _LEVELS,
    _SAMPLE_TYPES,
    ESTABLISHED_SAMPLES,
    ESTABLISHED_SECONDS,
    LIVE_STAGE,
    PROBATION_PER_VEHICLE,
    VehicleTable,
    _samples,
)

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"
MAX_VEHICLES = 256
STALE_AFTER_S = 30.0
SNAPSHOT_SECONDS = 60.0
SNAPSHOT_MAX_S = 600.0  # the most a ``since_ms`` copy reaches back
_BATCH = 512  # packets handled per lock hold
_MAX_UDP_CLIENTS = 1024
MAV_CMD_SET_MESSAGE_INTERVAL = 511


class LiveLink(LinkReader, VehicleTable):
    """A MAVLink connection read by a background thread into a bounded table of Tracks.

    ``connection`` is any pymavlink connection string (``udpin:HOST:PORT``,
    ``udpout:``, ``tcp:``, a serial device...). ``record`` also writes every
    good packet received to a .tlog. ``heartbeat`` sends a GCS HEARTBEAT at
    1 Hz (default: on for every link but ``udpin:``, where vehicles speak first). ``signing_key`` (a
    passphrase or 64 hex characters, see :func:`mavclass.telemetry.signing.signing_key`) accepts only
    packets signed with that key. ``forwarder`` (a :class:`mavclass.telemetry.forwarding.Forwarder`) gets every
    chunk read, unchanged. The reader starts at once unless
    ``start=False``; :meth:`stop` ends it and closes everything.
    """

    def __init__(
        self,
        connection: str = DEFAULT_CONNECTION,
        *,
        max_vehicles: int = MAX_VEHICLES,
        capacity: int = LIVE_CAPACITY,
        stale_after: float = STALE_AFTER_S,
        record: str | None = None,
        start: bool = True,
        source_system: int = 255,
        source_component: int = 190,
        heartbeat: bool | None = None,
        signing_key: str | bytes | None = None,
        forwarder: Any = None,
    ) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        if max_vehicles < 1:
            raise ValueError("max_vehicles must be at least 1")
        self.connection = connection
        self.max_vehicles = int(max_vehicles)
        self.capacity = int(capacity)
        self.stale_after = float(stale_after)
        # before the connection opens: a bad key must not leave a bound port behind
        self.verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        self._conn = open_connection(connection, source_system, source_component)
        self.forwarder = forwarder
        self._encoder = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        if self.verifier is not None:
            from mavclass.telemetry.signing import enable_signing

            enable_signing(self._encoder, self.verifier.key)  # what we send is signed too
            self.verifier.install(self._conn.mav)
        self._record = open(with_parent(record), "ab") if record else None  # noqa: SIM115 - closed in stop()
        # a ground station announces itself at 1 Hz; on links where we speak first (udpout, tcp,
        # serial) the autopilot would otherwise never learn where to send
        self.heartbeat = (not connection.startswith("udpin:")) if heartbeat is None else bool(heartbeat)
        self._tracks: OrderedDict[tuple[int, int], Track] = OrderedDict()
        # first data samples of unknown ids, outside the table (see the module docstring)
        self._probation: OrderedDict[tuple[int, int], Track] = OrderedDict()
        self.probation = PROBATION_PER_VEHICLE * self.max_vehicles
        self._levels: list[OrderedDict[tuple[int, int], None]] = [OrderedDict() for _ in _LEVELS]
        self._level_of: dict[tuple[int, int], int] = {}
        self._params = SystemParameters()  # tracked parameters (Q_ENABLE) per system id
        self.probation_evicted = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sendq: deque[tuple[bytes, Any]] = deque(maxlen=1024)  # (packet, address or None: every peer)
        self._bad: collections.Counter[str] = collections.Counter()
        self._removed_drops: collections.Counter[str] = collections.Counter()
        self.packets = 0  # messages handled (good and BAD_DATA)
        self.datagrams = 0  # UDP datagrams read and handled (mavudp links): a barrier for whoever waits on it
        self._datagrams_read = 0  # read, their messages not yet handled
        self.evicted = 0
        self.expired = 0
        self.error: str | None = None
        self.last_handler_error: str | None = None  # the latest message that failed in _handle (counted)
        self._thread: threading.Thread | None = None
        if start:
            self.start()

    # ---- lifecycle ---------------------------------------------------------
    def start(self) -> LiveLink:
        """Start the reader thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"mavclass-live {self.connection}", daemon=True)
            self._thread.start()
        return self

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the reader, close the connection and the recording (safe to call twice)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        try:
            self._conn.close()
        except Exception:  # noqa: BLE001 - closing twice or a dead socket
            pass
        if self.forwarder:
            self.forwarder.close()
        if self._record is not None:
            try:
                self._record.close()
            except OSError:
                pass
            self._record = None

    def __enter__(self) -> LiveLink:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- consumer API (any thread) -------------------------------------------
    def snapshot(self, last_seconds: float | None = SNAPSHOT_SECONDS) -> dict[tuple[int, int], Track]:
        """Independent copies of every vehicle's Track (the last ``last_seconds`` of each; None: all)."""
        with self._lock:
            return {k: t.copy(last_seconds) for k, t in self._tracks.items()}

    def track(self, key: tuple[int, int], last_seconds: float | None = None,
              since_ms: float | None = None) -> Track | None:
        """A copy of one vehicle's Track, or None: the last ``last_seconds`` (None: all), and with
        ``since_ms`` at least everything from that vehicle-clock time on (decided under the lock, so
        packets arriving meanwhile cannot push it out of the copy)."""
        with self._lock:
            t = self._tracks.get(key)
            if t is None:
                return None
            if since_ms is not None and last_seconds is not None:
                for stream in (t.position, t.attitude):
                    stream.flush()  # staged samples first: the copy is cut from the newest sample
                ends = [float(s.time_ms[-1]) for s in (t.position, t.attitude) if len(s)]
                if ends:
                    last_seconds = max(last_seconds, min((max(ends) - since_ms) / 1000.0, SNAPSHOT_MAX_S))
            return t.copy(last_seconds)

    def keys(self) -> list[tuple[int, int]]:
        """(system id, component id) of the vehicles in the table."""
        with self._lock:
            return list(self._tracks)

    def bad_packets(self) -> dict[str, int]:
        """Everything dropped so far, by reason: bad packets and rejected samples."""
        with self._lock:
            out = collections.Counter(self._bad)
            out.update(self._removed_drops)
            for t in self._tracks.values():
                out.update(t.dropped)
        return dict(out)

    def stats(self) -> dict[str, Any]:
        """Counters: packets, vehicles, evicted / expired vehicles, drops by reason, reader error."""
        drops = self.bad_packets()
        with self._lock:
            n = len(self._tracks)
        out = {"packets": self.packets, "datagrams": self.datagrams, "vehicles": n, "evicted": self.evicted,
               "probation_evicted": self.probation_evicted, "expired": self.expired,
               "dropped": drops, "error": self.error, "running": self.running}
        if self.verifier is not None:
            out["signed_accepted"] = self.verifier.accepted
        if self.forwarder:
            out["forward"] = self.forwarder.stats()
        return out

    def wait_for(self, count: int = 1, samples: int = 1, timeout: float = 5.0) -> bool:
        """Wait until ``count`` vehicles each have ``samples`` samples in both streams (tests, tools)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._lock:
                ok = sum(1 for t in self._tracks.values()
                         if len(t.position) >= samples and len(t.attitude) >= samples)
            if ok >= count:
                return True
            time.sleep(0.02)
        return False

    def send(self, packet: bytes) -> None:
        """Queue raw MAVLink bytes for the reader thread to send on the link (to every peer)."""
        self._sendq.append((bytes(packet), None))

    def request_message_interval(
        self,
        target_system: int,
        target_component: int,
        rate_hz: float,
        messages: tuple[str, ...] = ("LOCAL_POSITION_NED", "ATTITUDE"),
    ) -> None:
        """Ask an autopilot to stream ``messages`` at ``rate_hz`` (MAV_CMD_SET_MESSAGE_INTERVAL).

        ``rate_hz`` 0 restores the autopilot's default, negative disables the stream.
        """
        interval = 0 if rate_hz == 0 else (-1 if rate_hz < 0 else int(round(1e6 / rate_hz)))
        with self._lock:  # on a udpin link the command goes to that vehicle's address only
            tr = self._tracks.get((int(target_system), int(target_component)))
            address = tr.address if tr is not None else None
        for name in messages:
            msg_id = MESSAGE_IDS[name] if isinstance(name, str) else int(name)
            cmd = self._encoder.command_long_encode(
                int(target_system), int(target_component), MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                float(msg_id), float(interval), 0, 0, 0, 0, 0)
            self._sendq.append((cmd.pack(self._encoder), address))

    # ---- reader thread -------------------------------------------------------
    def _run(self) -> None:
        conn = self._conn
        read_batch = self._datagrams() or self._stream_reader()
        pollable = getattr(conn, "fd", None) is not None
        next_housekeeping = time.monotonic()  # at once: the first heartbeat goes out immediately
        while not self._stop.is_set():
            try:
                self._drain_sends()
                # mavfile.select() just sleeps on links without a pollable fd (files): do not wait there
                if (pollable and conn.select(0.05)) or not pollable:
                    now = time.time()
                    msgs = read_batch(_BATCH)
                    with self._lock:
                        for m in msgs:
                            self._handle_safely(m, now)
                        self._count_handled_datagrams()
                    if not msgs:
                        time.sleep(0.005)  # ready but nothing parsed (end of a file, a partial packet)
                if time.monotonic() >= next_housekeeping:
                    self._housekeeping()
                    next_housekeeping = time.monotonic() + 1.0
            except Exception as exc:  # noqa: BLE001 - a dead link ends the reader, recorded
                if not self._stop.is_set():
                    self.error = f"{type(exc).__name__}: {exc}"
                return

    def _drain_sends(self) -> None:
        conn = self._conn
        if self.forwarder:  # what the ground stations sent back goes to the vehicles
            for reply in self.forwarder.replies():
                self._sendq.append((reply, None))
        while self._sendq:
            buf, address = self._sendq.popleft()
            try:
                if address is not None and getattr(conn, "udp_server", False):
                    conn.port.sendto(buf, address)
                else:  # pymavlink's write: on udpin, to every peer that has spoken
                    conn.write(buf)
            except Exception as exc:  # noqa: BLE001 - a failed send is counted, never fatal
                self._bad["send_error"] += 1
                self.error = f"send: {type(exc).__name__}: {exc}"

    def _housekeeping(self) -> None:
        """Drop silent vehicles, check staged samples, bound pymavlink's UDP client set, flush the
        recording, send our GCS heartbeat."""
        now = time.time()
        if self.heartbeat:
            hb = self._encoder.heartbeat_encode(6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, ACTIVE
            self._sendq.append((hb.pack(self._encoder), None))
        if self._record is not None:
            try:
                self._record.flush()
            except (OSError, ValueError):
                self._bad["record_error"] += 1
        with self._lock:
            for key in [k for k, t in self._tracks.items() if t.last_seen is not None and now - t.last_seen > self.stale_after]:
                self._forget(key)
                self.expired += 1
            for key in [k for k, t in self._probation.items() if now - (t.last_seen or now) > self.stale_after]:
                self._removed_drops.update(self._probation.pop(key).dropped)
            for t in self._tracks.values():
                t.position.flush()
                t.attitude.flush()
        clients = getattr(self._conn, "clients", None)
        alive = getattr(self._conn, "clients_last_alive", None)
        if isinstance(clients, set) and isinstance(alive, dict) and len(clients) > 1:
            old = [a for a in clients if now - alive.get(a, 0.0) > self.stale_after]
            if len(clients) - len(old) > _MAX_UDP_CLIENTS:
                old += sorted(set(clients) - set(old), key=lambda a: alive.get(a, 0.0))[: len(clients) - len(old) - _MAX_UDP_CLIENTS]
            for a in old:
                if len(clients) <= 1:
                    break
                clients.discard(a)
                alive.pop(a, None)
