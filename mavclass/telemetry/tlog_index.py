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
from numpy.lib.stride_tricks import sliding_window_view

from mavclass.telemetry.errors import TelemetryFileError
from mavclass.telemetry.geo import valid_fix
from mavclass.telemetry.routing import (
    ATTITUDE,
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
from mavclass.telemetry.track import FILE_CAPACITY, Track

WINDOW = 1 << 20
"""Bytes of the file walked and converted at a time (bounds the per-block copies and arrays)."""
MARKER_V1, MARKER_V2 = 0xFE, 0xFD
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
RESCAN_S = 3 * 24 * 60 * 60  # pymavlink re-scans a record time this far from the last good one after bad data
_NP = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
       "f": "<f4", "d": "<f8"}
_DATA_FIELDS = {
    POSITION: ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
    ATTITUDE: ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    GLOBAL: ("time_boot_ms", "lat", "lon", "alt", "vx", "vy", "vz"),
}


class _Irregular(Exception):
    """The file is not framed as a clean walk reads it: pymavlink must decode it message by message."""


def x25_crc(rows: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """CRC-16/MCRF4XX (MAVLink's X.25) of each row of bytes followed by its ``crc_extra`` byte, vectorised
    over the rows: the loop runs over the (few dozen) columns, not over the records."""
    crc = np.full(rows.shape[0], 0xFFFF, dtype=np.uint16)
    tmp = np.empty_like(crc)
    for col in (*np.ascontiguousarray(rows.T), extra):
        np.bitwise_xor(col, crc, out=tmp, casting="unsafe")
        tmp &= 0xFF
        tmp ^= (tmp << 4) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


def _walk(buf: bytes, base: int, n: int, o: int, expect: int) -> tuple[list[int], int, int, bool]:
    """Record starts from ``o`` as pymavlink's reader meets them, within ``buf`` (the file's bytes from
    ``base``; ``n``: the file's size).

    Returns (starts, end, expect, regular): ``end`` is where the walk stopped (the end of ``buf``, a
    record cut by the file's end, the file's end), ``expect`` how many bytes pymavlink's parser reads
    first for the next packet (8, or 12 after a MAVLink 2 packet), ``regular`` False when the record at
    ``end`` is one pymavlink reads otherwise than a clean walk: no packet marker where one must be, or
    a packet shorter than that first read (the parser reads ahead into the next record).
    """
    starts: list[int] = []
    add = starts.append
    last = base + len(buf)
    while o + 11 <= last:
        p = o - base
        mk = buf[p + 8]
        if mk == MARKER_V2:
            size, nxt = buf[p + 9] + 12 + (13 if buf[p + 10] & SIGNED else 0), 12
        elif mk == MARKER_V1:
            size, nxt = buf[p + 9] + 8, 8
        else:
            return starts, o, expect, False
        stop = o + 8 + size
        if stop > last:
            break  # the next window (or a packet the file's end cuts)
        if size < expect and stop < n:
            return starts, o, expect, False
        add(o)
        o = stop
        expect = nxt
    if last == n and 8 < n - o < 11 and buf[o - base + 8] not in (MARKER_V1, MARKER_V2):
        return starts, o, expect, False
    return starts, o, expect, True


class _Dialect:
    """What the reader needs of the pymavlink dialect the connection decodes with: known ids, their
    ``crc_extra``, routing kinds, numpy dtypes of the bulk kinds, and the message classes."""

    def __init__(self, mod: Any) -> None:
        table = mod.mavlink_map
        self.ignore_crc = bool(getattr(mod, "MAVLINK_IGNORE_CRC", 0))
        self.header = mod.MAVLink_header
        ids = np.array(sorted(i for i in table if 0 <= i < 1 << 24), dtype=np.int64)
        self.known = ids
        self.extra = np.array([table[i].crc_extra for i in ids], dtype=np.uint8)
        self.kind = np.full(ids.shape[0], -1, dtype=np.int8)
        self.names: dict[int, str] = {}
        self.classes: dict[int, Any] = {}
        self.dtypes: dict[int, np.dtype | None] = {}
        for j, i in enumerate(ids.tolist()):
            name = table[i].msgname
            k = KIND.get(name)
            if k is None or name == "BAD_DATA":
                continue
            self.kind[j] = k
            self.names[k] = name
            self.classes[k] = table[i]
            self.dtypes[k] = _dtype(table[i], _DATA_FIELDS.get(k, ()))
        if any(self.dtypes.get(k) is None for k in _DATA_FIELDS) or set(DATA_KINDS) - set(_DATA_FIELDS):
            raise _Irregular("a data message this reader does not unpack (or its layout): decode them all")

    def lookup(self, msgid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(known, kind, crc_extra) of each message id (kind -1: not routed)."""
        j = np.minimum(np.searchsorted(self.known, msgid), self.known.shape[0] - 1)
        known = self.known[j] == msgid
        return known, np.where(known, self.kind[j], -1), self.extra[j]


_DIALECTS: dict[str, _Dialect] = {}


def _dtype(msgtype: Any, fields: tuple[str, ...]) -> np.dtype | None:
    """The packed numpy dtype of a message's payload (wire order) from pymavlink's struct format,
    or None for layouts with arrays or strings (those messages are decoded by pymavlink)."""
    fmt = msgtype.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
    chars = fmt.lstrip("<")
    names = msgtype.ordered_fieldnames
    if len(chars) != len(names) or any(c not in _NP for c in chars) or any(f not in names for f in fields):
        return None
    dt = np.dtype([(name, _NP[c]) for name, c in zip(names, chars, strict=True)])
    return dt if dt.itemsize == msgtype.unpacker.size else None


def _gather(u8: np.ndarray, start: np.ndarray, width: int) -> np.ndarray:
    """(k, width) bytes from each start (every row inside the map), copied."""
    return sliding_window_view(u8, width)[start]


class _Block:
    """One block of records: header fields, times, validity and routing kind, all arrays."""

    def __init__(self, u8: np.ndarray, starts: list[int], dialect: _Dialect) -> None:
        off = np.asarray(starts, dtype=np.int64)
        self.off = off
        v2 = u8[off + 8] == MARKER_V2
        self.v2 = v2
        self.plen = u8[off + 9].astype(np.int64)
        self.hdr = np.where(v2, 10, 6)
        flags = np.where(v2, u8[off + 10], 0).astype(np.int64)
        self.flags = flags
        self.size = self.hdr + self.plen + 2 + np.where(v2 & ((flags & SIGNED) != 0), 13, 0)
        pick = np.where(v2, off + 12, off + 10)  # seq, then system, component
        self.seq = u8[pick].astype(np.int64)
        self.sys = u8[pick + 1].astype(np.int64)
        self.comp = u8[pick + 2].astype(np.int64)
        msgid = u8[pick + 3].astype(np.int64)
        if v2.any():
            w = off[v2]
            msgid[v2] |= (u8[w + 16].astype(np.int64) << 8) | (u8[w + 17].astype(np.int64) << 16)
        self.msgid = msgid
        self.ts = _gather(u8, off, 8).view(">u8").reshape(-1).astype(np.float64) * 1.0e-6
        known, kind, extra = dialect.lookup(msgid)
        bad = v2 & ((flags & ~SIGNED) != 0)  # pymavlink: invalid incompat_flags -> BAD_DATA
        check = known & ~bad
        if not dialect.ignore_crc and check.any():
            bad |= self._crc_bad(u8, check, extra)
        self.bad = bad
        self.kind = np.where(bad, -1, kind).astype(np.int8)

    def _crc_bad(self, u8: np.ndarray, check: np.ndarray, extra: np.ndarray) -> np.ndarray:
        """Records whose checksum disagrees (pymavlink's decode: BAD_DATA), for the ``check`` ones."""
        out = np.zeros(self.off.shape[0], dtype=bool)
        body = self.hdr - 1 + self.plen  # bytes after the marker that the checksum covers
        for width in np.unique(body[check]).tolist():
            rows = np.flatnonzero(check & (body == width))
            start = self.off[rows] + 9
            got = x25_crc(_gather(u8, start, width), extra[rows])
            end = start + width
            want = u8[end].astype(np.uint16) | (u8[end + 1].astype(np.uint16) << 8)
            out[rows] = got != want
        return out

    def payload(self, u8: np.ndarray, rows: np.ndarray, dt: np.dtype) -> np.ndarray:
        """The rows' payloads as a structured array: zero-padded (MAVLink 2 truncates trailing zeros)
        or cut to the dtype's size, as pymavlink's decode does."""
        size = dt.itemsize
        out = np.zeros((rows.shape[0], size), dtype=np.uint8)
        start = self.off[rows] + 8 + self.hdr[rows]
        plen = np.minimum(self.plen[rows], size)
        for width in np.unique(plen).tolist():
            sel = np.flatnonzero(plen == width)
            if width:
                out[sel, :width] = _gather(u8, start[sel], width)
        return out.view(dt).reshape(-1)


class _Reader:
    """One file's reading state: vehicles, routers, parameters, counts, as the decoding reader keeps them."""

    def __init__(self, mm: Any, conn: Any, dialect: _Dialect, source: str, capacity: int,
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

    def _messages(self, b: _Block, recs: np.ndarray, kinds: np.ndarray) -> list[Any]:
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
        b = _Block(u8, starts, self.dialect)
        stop = self._rescan_at(b)
        if stop is not None:
            if stop == 0:
                return 0
            starts = starts[:stop]
            b = _Block(u8, starts, self.dialect)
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
        for k in _DATA_FIELDS:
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

    def _rescan_at(self, b: _Block) -> int | None:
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

    def _after(self, b: _Block) -> None:
        """Note what pymavlink keeps of the block's last records: the latest good time, bad data last."""
        good = np.flatnonzero(~b.bad)
        if good.shape[0]:
            self.last_good_ts = float(b.ts[good[-1]])
        self.prev_bad = bool(b.bad[-1])
        last = int(b.off[-1])
        self.last_packet = bytes(self.mm[last + 8:last + 8 + int(b.size[-1])])

    def _data(self, b: _Block, routed: np.ndarray, keys: np.ndarray, data: np.ndarray, times: np.ndarray,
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
                cols = np.stack([q[f].astype(np.float64) for f in _DATA_FIELDS[k]], axis=1)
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


def _dialect(conn: Any) -> _Dialect:
    """The dialect of the connection's parser (pymavlink picks it, and switches to MAVLink 2 at the first
    MAVLink 2 packet it meets), cached per dialect module."""
    mod = sys.modules[type(conn.mav).__module__]
    d = _DIALECTS.get(mod.__name__)
    if d is None:
        d = _DIALECTS[mod.__name__] = _Dialect(mod)
    return d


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
        reader = _Reader(mm, conn, _dialect(conn), source, capacity, max_vehicles)
        o, expect = 0, 8
        while True:
            base = o
            starts, end, after, regular = _walk(mm[base:base + WINDOW], base, size, o, expect)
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
            reader.dialect = _dialect(conn)  # pymavlink may have switched to MAVLink 2 meanwhile
    except _Irregular:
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
