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
- Messages are routed as the tlog reader routes them
  (:mod:`mavclass.telemetry.routing`): position (LOCAL_POSITION_NED, or
  GLOBAL_POSITION_INT until a LOCAL_POSITION_NED arrives: then the position
  stream restarts on LOCAL, never mixing the two), attitude, the autopilot's
  declaration and the status series (armed, landed, GPS fix, estimator
  health). A heartbeat whose autopilot is MAV_AUTOPILOT_INVALID declares
  nothing and admits no vehicle.
- Bad input is counted, never raised: pymavlink's BAD_DATA by reason (CRC,
  prefix, signature, other), parser exceptions, and the Tracks' own sample
  drops (non-finite, absurd, duplicate, reordered).
- With ``signing_key`` the link accepts only MAVLink 2 packets signed with
  that key (:mod:`mavclass.telemetry.signing`); the others are counted as
  ``unsigned``, ``bad_signature``, ``replay`` or ``stale_timestamp``.
- Flood resistance. The first data sample of an unknown id does not enter
  the table: it waits on *probation* (at most ``PROBATION_PER_VEHICLE *
  max_vehicles`` ids, oldest forgotten first, cheap: one sample each) and the
  id joins the table with its second message, so a flood of one-packet ids
  never touches the table. A HEARTBEAT from a vehicle type joins at once.
  When the table is full, the victim is the one that entered the lowest
  sample-count level first (levels: < 2, < 4, < 8, < ``ESTABLISHED_SAMPLES``
  samples), so ids with k packets only push out ids with fewer; then the
  stalest vehicle seen for less than ``ESTABLISHED_SECONDS`` (a quick burst
  of valid samples cannot push out vehicles that have flown for a while);
  then the stalest of all. The link cannot tell a patient forger from a
  vehicle: that is what signing is for.
"""

from __future__ import annotations

import collections
import socket
import struct
import sys
import threading
import time
from collections import OrderedDict, deque
from typing import Any

from ..atomic import with_parent
from .routing import (
    BAD,
    DATA_KINDS,
    HEARTBEAT,
    KIND,
    MESSAGE_IDS,
    PARAM,
    Router,
    SystemParameters,
    declares_vehicle,
)
from .signing import SignatureVerifier, reject_reason
from .track import LIVE_CAPACITY, Track

DEFAULT_CONNECTION = "udpin:0.0.0.0:14550"
MAX_VEHICLES = 256
STALE_AFTER_S = 30.0
ESTABLISHED_SAMPLES = 20
ESTABLISHED_SECONDS = 2.0
_LEVELS = (2, 4, 8, ESTABLISHED_SAMPLES)  # sample-count levels of vehicles not yet established
_LEVEL_UP = frozenset(_LEVELS)
PROBATION_PER_VEHICLE = 4  # ids with a single data sample kept aside, per table slot
SNAPSHOT_SECONDS = 60.0
LIVE_STAGE = 256  # samples staged per stream before a vectorised check (flushed every second anyway)
_BATCH = 512  # packets handled per lock hold
_MAX_UDP_CLIENTS = 1024
MAV_CMD_SET_MESSAGE_INTERVAL = 511

_SAMPLE_TYPES = ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT")


def _samples(counts: dict[str, int]) -> int:
    """Data messages a vehicle has sent (its sample-count level, see the module docstring)."""
    return sum(counts.get(k, 0) for k in _SAMPLE_TYPES)


def _bad_reason(msg: Any) -> str:
    text = str(getattr(msg, "reason", "")).lower()
    signing = reject_reason(text)
    if signing is not None:
        return signing
    if "crc" in text:
        return "bad_crc"
    if "prefix" in text or "magic" in text:
        return "bad_prefix"
    if "sign" in text:
        return "bad_signature"
    if "unknown" in text or "invalid msgid" in text:
        return "unknown_message"
    if "incompat_flags" in text:
        return "bad_flags"  # MAVLink 2 incompatibility flags we cannot honour (anything but "signed")
    if "length" in text:
        return "bad_length"
    return "bad_data"


class LiveLink:
    """A MAVLink connection read by a background thread into a bounded table of Tracks.

    ``connection`` is any pymavlink connection string (``udpin:HOST:PORT``,
    ``udpout:``, ``tcp:``, a serial device...). ``record`` also writes every
    good packet received to a .tlog. ``heartbeat`` sends a GCS HEARTBEAT at
    1 Hz (default: on for every link but ``udpin:``, where vehicles speak first). ``signing_key`` (a
    passphrase or 64 hex characters, see :func:`mavclass.telemetry.signing.signing_key`) accepts only
    packets signed with that key. The reader starts at once unless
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
    ) -> None:
        from pymavlink import mavutil
        from pymavlink.dialects.v20 import common as mavlink2

        if max_vehicles < 1:
            raise ValueError("max_vehicles must be at least 1")
        self.connection = connection
        self.max_vehicles = int(max_vehicles)
        self.capacity = int(capacity)
        self.stale_after = float(stale_after)
        # before the connection opens: a bad key must not leave a bound port behind
        self.verifier = SignatureVerifier(signing_key) if signing_key is not None else None
        try:
            self._conn = mavutil.mavlink_connection(
                connection, source_system=source_system, source_component=source_component)
        except OSError:
            raise
        except Exception as exc:  # pymavlink's file readers fail on damaged logs with any kind of error
            from .errors import TelemetryFileError

            raise TelemetryFileError(f"{connection}: cannot open ({type(exc).__name__}: {exc})") from None
        port = getattr(self._conn, "port", None)
        if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
            try:  # absorb bursts while a consumer copies a snapshot
                port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            except OSError:
                pass
        self._encoder = mavlink2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        if self.verifier is not None:
            from .signing import enable_signing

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
        self.datagrams = 0  # UDP datagrams read (mavudp links)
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

    def track(self, key: tuple[int, int], last_seconds: float | None = None) -> Track | None:
        """A copy of one vehicle's Track, or None."""
        with self._lock:
            t = self._tracks.get(key)
            return None if t is None else t.copy(last_seconds)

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
    def _datagrams(self) -> Any:
        """A reader of whole UDP datagrams for mavudp links, else None.

        pymavlink parses UDP as a byte stream, so a garbage datagram that looks
        like the start of a long packet would swallow the next valid ones. A
        MAVLink packet never spans datagrams: each datagram is parsed alone
        (pymavlink's ``parse_buffer``) and a leftover partial packet is counted
        as ``truncated`` and discarded.
        """
        from pymavlink import mavutil

        conn = self._conn
        if not isinstance(conn, mavutil.mavudp):
            return None
        parse = self._parse_datagram
        server = bool(getattr(conn, "udp_server", False))
        port = conn.port
        clients = getattr(conn, "clients", set())
        alive = getattr(conn, "clients_last_alive", {})

        def read_batch(limit: int) -> list:
            out: list = []
            while len(out) < limit:
                if server:  # what pymavlink's recv() does, keeping the sender's address for replies
                    try:
                        data, addr = port.recvfrom(65535)
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        break
                    clients.add(addr)
                    alive[addr] = time.time()
                    msgs = parse(data)
                    for m in msgs:
                        m._mavclass_addr = addr
                else:
                    data = conn.recv()
                    if not data:
                        break
                    msgs = parse(data)
                out.extend(msgs)
            return out

        return read_batch

    def _parse_datagram(self, data: bytes) -> list:
        """The messages of one whole datagram (pymavlink's parse_buffer), bad ones as BAD_DATA."""
        self.datagrams += 1
        conn = self._conn
        if getattr(conn, "first_byte", False):
            conn.auto_mavlink_version(data)
        mav = conn.mav
        if self.verifier is not None:
            self.verifier.install(mav)  # pymavlink may have replaced the parser
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = sys.modules[type(mav).__module__].HEADER_LEN_V1 + 2
        try:
            msgs = mav.parse_buffer(data)
        except Exception:  # noqa: BLE001 - pymavlink raises many kinds on hostile bytes
            self._bad["parse_error"] += 1
            msgs = None
        else:
            if mav.buf_len() > 0:
                self._bad["truncated"] += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        return msgs or []

    def feed(self, data: bytes, now: float | None = None) -> int:
        """Handle one datagram as if it had arrived on the link; returns the messages it held.

        The same parse and handling as the reader thread (tests, fuzzing,
        benchmarks); use it on a link made with ``start=False``.
        """
        msgs = self._parse_datagram(bytes(data))
        t = time.time() if now is None else now
        with self._lock:
            for m in msgs:
                self._handle_safely(m, t)
        return len(msgs)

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
                    if msgs:
                        with self._lock:
                            for m in msgs:
                                self._handle_safely(m, now)
                    else:
                        time.sleep(0.005)  # ready but nothing parsed (end of a file, a partial packet)
                if time.monotonic() >= next_housekeeping:
                    self._housekeeping()
                    next_housekeeping = time.monotonic() + 1.0
            except Exception as exc:  # noqa: BLE001 - a dead link ends the reader, recorded
                if not self._stop.is_set():
                    self.error = f"{type(exc).__name__}: {exc}"
                return

    def _stream_reader(self) -> Any:
        """Batches of messages from a byte-stream link (TCP, serial, file) via pymavlink's recv_msg."""
        conn = self._conn
        recv = conn.recv_msg
        verifier = self.verifier

        def read_batch(limit: int) -> list:
            out: list = []
            errors = 0
            while len(out) < limit and errors < limit:
                if verifier is not None:
                    verifier.install(conn.mav)
                try:
                    m = recv()
                except OSError:
                    raise
                except Exception:  # noqa: BLE001 - pymavlink raises many kinds on hostile bytes
                    self._bad["parse_error"] += 1
                    errors += 1
                    continue
                if m is None:
                    break
                out.append(m)
            return out

        return read_batch

    def _drain_sends(self) -> None:
        conn = self._conn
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

    def _handle_safely(self, m: Any, now: float) -> None:
        """One message; whatever it holds, an unexpected failure is counted and never ends the reader."""
        try:
            self._handle(m, now)
        except Exception as exc:  # noqa: BLE001 - hostile input must not stop the link
            self._bad["handler_error"] += 1
            self.last_handler_error = f"{type(exc).__name__}: {exc}"

    def _handle(self, m: Any, now: float) -> None:
        self.packets += 1
        mtype = m._type
        kind = KIND.get(mtype)
        if kind == BAD:
            self._bad[_bad_reason(m)] += 1
            return
        if self._record is not None:  # every good packet, whatever its type
            try:
                self._record.write(struct.pack(">Q", int(now * 1e6)) + m.get_msgbuf())
            except (OSError, ValueError):
                self._bad["record_error"] += 1
        if kind is None:
            if mtype.startswith("UNKNOWN"):
                self._bad["unknown_message"] += 1
            return
        h = m._header
        key = (h.srcSystem, h.srcComponent)
        if kind == PARAM:  # per system: ground stations relay parameters under other component ids
            noted = self._params.note(m)
            if noted is not None:
                for k, t in self._tracks.items():
                    if k[0] == noted[0]:
                        t.set_parameter(noted[1], noted[2])
            return
        tracks = self._tracks
        tr = tracks.get(key)
        if tr is not None:
            tracks.move_to_end(key)
        elif kind == HEARTBEAT:
            if not declares_vehicle(m):
                return  # a ground station, camera, gimbal, companion computer...: not a vehicle
            tr = self._probation.pop(key, None) or self._make_track(key, now)
            self._admit(key, tr, now)
        elif kind in DATA_KINDS:
            tr = self._probation.pop(key, None)
            if tr is None:  # first data sample of an unknown id: on probation, outside the table
                self._on_probation(key, kind, m, now)
                return
            self._admit(key, tr, now)
        else:
            return  # status of an id with no Track: it makes none
        address = getattr(m, "_mavclass_addr", None)
        if address is not None:
            tr.address = address
        tr.route.handle(tr, m, kind)
        counts = tr.message_counts
        counts[mtype] = counts.get(mtype, 0) + 1
        tr.last_seen = now
        if kind in DATA_KINDS:
            n = _samples(counts)
            if n in _LEVEL_UP:
                self._set_level(key, n)

    def _make_track(self, key: tuple[int, int], now: float) -> Track:
        tr = Track(key=key, capacity=self.capacity, ring=True, source=self.connection)
        tr.position.stage = tr.attitude.stage = LIVE_STAGE
        tr.first_seen = now
        Router(tr, live=True, stage=LIVE_STAGE)  # kept as tr.route
        self._params.apply(tr)
        return tr

    def _on_probation(self, key: tuple[int, int], kind: int, m: Any, now: float) -> None:
        """Keep the first sample of an unknown id aside (bounded, oldest forgotten), checked at once."""
        tr = self._make_track(key, now)
        tr.route.handle(tr, m, kind)
        tr.position.flush()
        tr.attitude.flush()
        dropped = tr.dropped
        if dropped:  # a rejected first sample (NaN, absurd...): counted, nothing kept
            self._removed_drops.update(dropped)
            return
        tr.message_counts[m._type] = 1
        tr.last_seen = now
        probation = self._probation
        probation[key] = tr
        if len(probation) > self.probation:
            _, old = probation.popitem(last=False)
            self._removed_drops.update(old.dropped)
            self.probation_evicted += 1  # part of ``evicted`` too
            self.evicted += 1

    def _admit(self, key: tuple[int, int], tr: Track, now: float) -> None:
        """Put a Track in the bounded table, evicting one if full (order: see the module docstring)."""
        tracks = self._tracks
        if len(tracks) >= self.max_vehicles:
            victim = None
            for level in self._levels:
                if level:
                    victim = next(iter(level))  # entered this level first
                    break
            if victim is None:
                for k, t in tracks.items():  # stalest first
                    if t.first_seen is None or now - t.first_seen < ESTABLISHED_SECONDS:
                        victim = k
                        break
            if victim is None:
                victim = next(iter(tracks))
            self._forget(victim)
            self.evicted += 1
        tracks[key] = tr
        self._set_level(key, _samples(tr.message_counts))

    def _set_level(self, key: tuple[int, int], samples: int) -> None:
        """File a vehicle under its sample-count level (none once established)."""
        old = self._level_of.pop(key, None)
        if old is not None:
            self._levels[old].pop(key, None)
        for i, limit in enumerate(_LEVELS):
            if samples < limit:
                self._levels[i][key] = None
                self._level_of[key] = i
                break

    def _forget(self, key: tuple[int, int]) -> None:
        t = self._tracks.pop(key)
        old = self._level_of.pop(key, None)
        if old is not None:
            self._levels[old].pop(key, None)
        self._removed_drops.update(t.dropped)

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
