"""``.tlog`` -> Tracks without decoding every message: records framed as pymavlink frames them, the
kept ones converted in numpy with pymavlink's own message table (issue 23).

:func:`mavclass.telemetry.tlog_reader.read_tlog` tries this first. The file
is memory-mapped and walked record by record (8-byte big-endian UNIX µs, then
one MAVLink 1 or 2 packet, its length from its header), reading three header
bytes per record and decoding none. Then, per block of records, in numpy:

- the header fields (system, component, message id) and the record times;
- pymavlink's checks: a MAVLink 2 packet with unknown incompatibility flags,
  or a known message whose X.25 checksum (with the dialect's ``crc_extra``)
  is wrong, is ``BAD_DATA``, as pymavlink's robust parser makes it; unknown
  ids are counted and skipped, as pymavlink returns them;
- LOCAL_POSITION_NED, ATTITUDE and GLOBAL_POSITION_INT (nearly every record
  of a flight log) are unpacked with a numpy dtype built from the dialect's
  struct format and field names, and go to the Track's streams in the blocks
  a message-by-message push makes (so the checks of
  :mod:`mavclass.telemetry.stream` see the same blocks);
- every other routed message (HEARTBEAT, status, estimator reports,
  PARAM_VALUE: a few per second) is decoded by pymavlink's own
  ``MAVLink.decode`` and handed to :class:`~mavclass.telemetry.routing.Router`
  in file order, with the router's ``boot_ms`` set to the latest
  ``time_boot_ms`` its vehicle sent before it, exactly as when the router saw
  every message. So routing.py stays the one routing; this module only
  replaces the per-message decode of the bulk kinds (and mirrors
  ``Router._global`` for GLOBAL_POSITION_INT, vectorised).

Anything pymavlink would read differently from a clean walk (a byte that is
no packet marker where a record should start, which pymavlink resynchronises
on; a time it would re-scan after bad data; a short MAVLink 1 packet after a
MAVLink 2 one, where its parser reads ahead) makes :func:`read_tlog_indexed`
return None, and the caller decodes the file message by message as before.
Memory: the map, and the records of one :data:`WINDOW` of the file at a time.
"""

from __future__ import annotations

import mmap
import os
import sys
from typing import Any

import numpy as np

from mavclass.telemetry.errors import TelemetryFileError
from mavclass.telemetry.geo import valid_fix
from mavclass.telemetry.routing import (
    BAD,
    DATA_KINDS,
    GLOBAL,
    HEARTBEAT,
    KIND,
    PARAM,
    POSITION,
    Router,
    SystemParameters,
    declares_vehicle,
)
from mavclass.telemetry.tlog_frames import (
    DATA_FIELDS,
    MARKER_V1,
    MARKER_V2,
    RESCAN_S,
    WINDOW,
    Dialect,
    IrregularFile,
    RecordBlock,
    dialect_of,
    walk_records,
)
from mavclass.telemetry.track import FILE_CAPACITY, Track


class _Reader:
    """One file's reading state: vehicles, routers, parameters, counts, as the decoding reader keeps them."""

    def __init__(self, mm: Any, conn: Any, dialect: Dialect, source: str, capacity: int,
                 max_vehicles: int) -> None:
        self.mm = mm
        self.u8 = np.frombuffer(mm, dtype=np.uint8)
        self.conn = conn
        self.dialect = dialect
        self.source = source
        self.capacity = capacity
        self.max_vehicles = max_vehicles
        self.tracks: dict[tuple[int, int], Track] = {}
        self.routers: dict[tuple[int, int], tuple[Router, Track]] = {}
        self.counts: dict[tuple[int, int, str], list[int]] = {}  # -> [count, first record number]
        self.first_wall: dict[tuple[int, int], float] = {}
        self.last_wall: dict[tuple[int, int], tuple[int, float]] = {}  # (record number, wall time)
        self.ignored: set[tuple[int, int]] = set()
        self.params = SystemParameters()
        self.n_msgs = self.n_bad = 0
        self.last_good_ts: float | None = None  # time of the latest record that was not BAD_DATA
        self.prev_bad = False
        self.last_packet: bytes | None = None  # the last packet read (the end-of-file check compares it)
        self.number = 0  # messages so far (their order decides the order of message_counts)
        self.cut = False
        self.error: str | None = None

    def close(self) -> None:
        self.u8 = None  # type: ignore[assignment]  # the last view of the map, so it can be closed

    def new_router(self, key: tuple[int, int], wall: float) -> tuple[Router, Track] | None:
        if len(self.tracks) >= self.max_vehicles:
            self.ignored.add(key)
            return None
        tr = Track(key=key, capacity=self.capacity, source=self.source)
        self.tracks[key] = tr
        self.first_wall[key] = wall
        self.params.apply(tr)
        r = self.routers[key] = (Router(tr), tr)
        return r

    def count(self, key: tuple[int, int], name: str, n: int, first: int, last: int, wall: float) -> None:
        """Count ``n`` handled messages of one type (record numbers ``first`` .. ``last``)."""
        ck = (key[0], key[1], name)
        c = self.counts.get(ck)
        if c is None:
            self.counts[ck] = [n, first]
        else:
            c[0] += n
        if last >= self.last_wall.get(key, (-1, 0.0))[0]:
            self.last_wall[key] = (last, wall)

    def message_counts(self) -> None:
        """Counts into the Tracks, each Track's types in the order they first came (as the decoding reader)."""
        for (sysid, compid, name), (n, _) in sorted(self.counts.items(), key=lambda kv: kv[1][1]):
            self.tracks[(sysid, compid)].message_counts[name] = n

    def _messages(self, b: RecordBlock, recs: np.ndarray, kinds: np.ndarray) -> list[Any]:
        """Routed non-data messages as pymavlink's decode makes them: the dialect's message class built
        from the payloads unpacked in numpy, or (strings, arrays) pymavlink's own ``decode`` of the packet."""
        d = self.dialect
        out: list[Any] = [None] * recs.shape[0]
        for k in np.unique(kinds).tolist():
            sel = np.flatnonzero(kinds == k)
            dt = d.dtypes.get(k)
            if dt is None:
                for i in sel.tolist():
                    off = int(b.off[recs[i]])
                    out[i] = self.conn.mav.decode(bytearray(self.mm[off + 8:off + 8 + int(b.size[recs[i]])]))
                continue
            cls, header = d.classes[k], d.header
            order = cls.orders
            r = recs[sel]
            rows = b.payload(self.u8, r, dt).tolist()
            heads = zip(b.msgid[r].tolist(), b.flags[r].tolist(), b.plen[r].tolist(), b.seq[r].tolist(),
                        b.sys[r].tolist(), b.comp[r].tolist(), strict=True)
            for i, row, (mid, flags, plen, seq, sysid, comp) in zip(sel.tolist(), rows, heads, strict=True):
                m = cls(*[row[j] for j in order])
                m._header = header(mid, flags, 0, plen, seq, sysid, comp)
                out[i] = m
        return out

    def block(self, starts: list[int]) -> int:
        """Route a block of records; returns how many were routed: fewer when pymavlink would re-scan a
        record's time (it reads from there on)."""
        u8 = self.u8
        first = self.number
        b = RecordBlock(u8, starts, self.dialect)
        stop = self._rescan_at(b)
        if stop is not None:
            if stop == 0:
                return 0
            starts = starts[:stop]
            b = RecordBlock(u8, starts, self.dialect)
        self._after(b)
        self.number += len(starts)
        self.n_msgs += b.off.shape[0]
        self.n_bad += int(b.bad.sum())
        routed = np.flatnonzero(b.kind >= 0)
        if routed.shape[0] == 0:
            return len(starts)
        kind = b.kind[routed]
        keys = b.sys[routed] * 256 + b.comp[routed]
        data = np.isin(kind, list(DATA_KINDS))
        times = np.zeros(routed.shape[0], dtype=np.int64)  # time_boot_ms of the data records
        values: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for k in DATA_FIELDS:
            sel = np.flatnonzero(kind == k)
            if sel.shape[0]:
                p = b.payload(u8, routed[sel], self.dialect.dtypes[k])
                values[k] = (sel, p)
                times[sel] = p["time_boot_ms"]
        # handled one by one, in file order: every non-data record, and a vehicle's first data record in
        # the block (it makes the vehicle's Track if there is none yet)
        first_data = np.zeros(routed.shape[0], dtype=bool)
        data_idx = np.flatnonzero(data)
        if data_idx.shape[0]:
            _, first_pos = np.unique(keys[data_idx], return_index=True)
            first_data[data_idx[first_pos]] = True
        by_key: dict[int, np.ndarray] = {}
        events = np.flatnonzero(~data | first_data)
        other = events[~data[events]]
        decoded = dict(zip(other.tolist(), self._messages(b, routed[other], kind[other]), strict=True))
        for i in events.tolist():
            rec = int(routed[i])
            key = (int(b.sys[rec]), int(b.comp[rec]))
            wall = float(b.ts[rec])
            r = self.routers.get(key)
            if data[i]:
                if r is None and key not in self.ignored:
                    self.new_router(key, wall)
                continue  # its samples go with the block's, below
            k = int(kind[i])
            m = decoded[i]
            if k == PARAM:
                self._note_parameter(m)
                if r is None:
                    continue
            elif r is None:
                if key in self.ignored or not (k == HEARTBEAT and declares_vehicle(m)):
                    continue
                r = self.new_router(key, wall)
                if r is None:
                    continue
            code = key[0] * 256 + key[1]
            mine = by_key.get(code)
            if mine is None:
                mine = by_key[code] = np.flatnonzero(data & (keys == code))
            j = int(np.searchsorted(mine, i)) - 1  # the vehicle's latest data record before this one
            if j >= 0:
                r[0].boot_ms = int(times[mine[j]])
            r[0].handle(r[1], m, k)
            self.count(key, m._type, 1, first + rec, first + rec, wall)
        self._data(b, routed, keys, data, times, values, first)
        return len(starts)

    def handover(self, o: int, expect: int) -> tuple[int, int] | None:
        """Let pymavlink read from record start ``o`` (its parser in the state a message-by-message read
        has there) until its buffer is empty again; returns where the walk can go on, or None at the end."""
        conn = self.conn
        mod = sys.modules[type(conn.mav).__module__]
        conn.f.seek(o)
        mav = conn.mav
        mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, expect
        conn._last_timestamp = self.last_good_ts
        conn._last_message = mod.MAVLink_bad_data(bytearray(), "") if self.prev_bad else mod.MAVLink_unknown(0, b"")
        while True:
            try:
                m = conn.recv_msg()
                if m is None:
                    self.cut = conn.mav.buf_len() > 0 or _tail_differs(self.mm, self.last_packet)
                    return None
                self.message(m)
            except Exception as exc:  # a parser failure mid-file: keep what was read (as the decoding reader)
                if not self.tracks:
                    raise TelemetryFileError(f"{self.source}: not a readable MAVLink log "
                                             f"({type(exc).__name__}: {exc})") from exc
                self.error = f"{type(exc).__name__}: {exc}"
                return None
            if conn.mav.buf_len() == 0:
                return conn.f.tell(), conn.mav.expected_length

    def message(self, m: Any) -> None:
        """One message pymavlink decoded, routed as the decoding reader routes it."""
        self.n_msgs += 1
        number = self.number
        self.number += 1
        self.last_packet = bytes(m.get_msgbuf())
        bad = m._type == "BAD_DATA"
        self.prev_bad = bad
        if not bad:
            self.last_good_ts = m._timestamp
        kind = KIND.get(m._type)
        if kind is None:
            return
        if kind == BAD:
            self.n_bad += 1
            return
        h = m._header
        key = (h.srcSystem, h.srcComponent)
        r = self.routers.get(key)
        if kind == PARAM:
            self._note_parameter(m)
            if r is None:
                return
        elif r is None:
            if key in self.ignored or not (kind in DATA_KINDS or (kind == HEARTBEAT and declares_vehicle(m))):
                return
            r = self.new_router(key, m._timestamp)
            if r is None:
                return
        r[0].handle(r[1], m, kind)
        self.count(key, m._type, 1, number, number, m._timestamp)

    def _note_parameter(self, m: Any) -> None:
        noted = self.params.note(m)
        if noted is not None:
            for tk, tr in self.tracks.items():
                if tk[0] == noted[0]:
                    tr.set_parameter(noted[1], noted[2])

    def _rescan_at(self, b: RecordBlock) -> int | None:
        """The first record whose time pymavlink would re-scan (it follows bad data and is days off the
        last good time), or None."""
        good = ~b.bad
        last = np.maximum.accumulate(np.where(good, np.arange(b.off.shape[0]), -1))
        prev_bad = np.concatenate(([self.prev_bad], b.bad[:-1]))
        prev_last = np.concatenate(([-1], last[:-1]))
        for i in np.flatnonzero(prev_bad).tolist():
            ref = float(b.ts[prev_last[i]]) if prev_last[i] >= 0 else self.last_good_ts
            if ref is not None and abs(float(b.ts[i]) - ref) > RESCAN_S:
                return i
        return None

    def _after(self, b: RecordBlock) -> None:
        """Note what pymavlink keeps of the block's last records: the latest good time, bad data last."""
        good = np.flatnonzero(~b.bad)
        if good.shape[0]:
            self.last_good_ts = float(b.ts[good[-1]])
        self.prev_bad = bool(b.bad[-1])
        last = int(b.off[-1])
        self.last_packet = bytes(self.mm[last + 8:last + 8 + int(b.size[-1])])

    def _data(self, b: RecordBlock, routed: np.ndarray, keys: np.ndarray, data: np.ndarray, times: np.ndarray,
              values: dict[int, tuple[np.ndarray, np.ndarray]], first: int) -> None:
        """The block's data records into their vehicles' streams (LOCAL, ATTITUDE; GLOBAL buffered)."""
        for code in np.unique(keys[data]).tolist():
            key = (code // 256, code % 256)
            r = self.routers.get(key)
            if r is None:
                continue
            router, tr = r
            mine = np.flatnonzero(data & (keys == code))
            router.boot_ms = int(times[mine[-1]])
            for k, (sel, p) in values.items():  # POSITION before GLOBAL: a LOCAL in the block wins
                rows = np.flatnonzero(keys[sel] == code)
                if rows.shape[0] == 0:
                    continue
                recs = routed[sel[rows]]
                self.count(key, self.dialect.names[k], rows.shape[0], first + int(recs[0]), first + int(recs[-1]),
                           float(b.ts[recs[-1]]))
                q = p[rows]
                if k == GLOBAL:
                    if not router._local:
                        _global(router, q)
                    continue
                cols = np.stack([q[f].astype(np.float64) for f in DATA_FIELDS[k]], axis=1)
                if k == POSITION:
                    if not router._local:
                        router._use_local(tr)
                    tr.position.push_rows(cols)
                else:
                    tr.attitude.push_rows(cols)


def _global(router: Router, p: np.ndarray) -> None:
    """``Router._global`` for a block of GLOBAL_POSITION_INT of a file (buffered until the file's end)."""
    lat = p["lat"].astype(np.float64) * 1e-7
    lon = p["lon"].astype(np.float64) * 1e-7
    ok = valid_fix(lat, lon)
    if not ok.any():
        return
    alt = p["alt"].astype(np.float64) * 1e-3
    if router._origin is None:
        j = int(np.flatnonzero(ok)[0])
        router._origin = (lat[j].item(), lon[j].item(), alt[j].item())
    room = (router._geo_cap - len(router._geo) + 6) // 7
    if room <= 0:
        return
    rows = np.stack([p["time_boot_ms"].astype(np.float64), lat, lon, alt, p["vx"].astype(np.float64) * 0.01,
                     p["vy"].astype(np.float64) * 0.01, p["vz"].astype(np.float64) * 0.01], axis=1)[ok][:room]
    router._geo.frombytes(np.ascontiguousarray(rows).tobytes())


def read_tlog_indexed(
    conn: Any,
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
    max_vehicles: int = 1024,
) -> tuple[dict[tuple[int, int], Track], bool] | None:
    """(Tracks, whether the file ends mid-record) of a cleanly framed .tlog, or None: decode it message by
    message instead.

    ``conn`` is the pymavlink reader :func:`~mavclass.telemetry.tlog_reader.open_tlog` opened; its file is
    not read here (only its parser's dialect is used), so the caller can still read it from the start.
    ``stats`` receives what the decoding reader gives: messages, bad_data, ignored_vehicles.
    """
    source = str(path)
    try:
        size = os.path.getsize(source)
        if size < 11:
            return None
        with open(source, "rb") as f:
            mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):
        return None
    reader = None
    try:
        if mm[8] in (MARKER_V1, MARKER_V2):
            conn.auto_mavlink_version(mm[8:9])  # what pymavlink does with the first packet byte it reads
        reader = _Reader(mm, conn, dialect_of(conn), source, capacity, max_vehicles)
        o, expect = 0, 8
        while True:
            base = o
            starts, end, after, regular = walk_records(mm[base:base + WINDOW], base, size, o, expect)
            done = reader.block(starts) if starts else 0
            if done < len(starts):  # pymavlink reads from starts[done] on
                o, regular = starts[done], False
                expect = expect if done == 0 else (12 if mm[starts[done - 1] + 8] == MARKER_V2 else 8)
            else:
                o, expect = end, after
            if regular:
                if base + WINDOW < size:
                    continue  # the window's end, not the file's
                reader.cut = _ends_mid_record(mm, o, size, reader.last_packet)
                break
            resume = reader.handover(o, expect)
            if resume is None:
                break
            o, expect = resume
            reader.dialect = dialect_of(conn)  # pymavlink may have switched to MAVLink 2 meanwhile
    except IrregularFile:
        return None
    finally:
        if reader is not None:
            reader.close()
        try:
            mm.close()
        except BufferError:  # a view still held by an exception's frame: the map goes with it
            pass
    tracks = reader.tracks
    reader.message_counts()
    for key, tr in tracks.items():
        reader.routers[key][0].finish(tr)
        tr.route = None
        tr.first_seen = reader.first_wall.get(key)
        tr.last_seen = reader.last_wall[key][1] if key in reader.last_wall else None
    if stats is not None:
        if reader.error is not None:
            stats["error"] = reader.error
        stats["messages"] = reader.n_msgs
        stats["ignored_vehicles"] = len(reader.ignored)
        stats["bad_data"] = reader.n_bad
    return tracks, reader.cut


def _ends_mid_record(mm: Any, o: int, size: int, last_packet: bytes | None) -> bool:
    """What :func:`~mavclass.telemetry.errors.tlog_ends_mid_record` says where a clean walk stopped at ``o``:
    pymavlink holds a partial packet, or bytes other than the last packet end the file."""
    if size - o > 8:
        return True  # a packet marker (the walk checked it) and less than the packet
    return _tail_differs(mm, last_packet)


def _tail_differs(mm: Any, last_packet: bytes | None) -> bool:
    if last_packet is None:
        return False
    size = len(mm)
    return mm[max(0, size - len(last_packet)):size] != last_packet
