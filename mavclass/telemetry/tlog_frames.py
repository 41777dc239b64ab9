"""MAVLink records of a ``.tlog`` as numpy sees them: the walk over record headers, the X.25
checksum, the dialect's message table as dtypes, and blocks of same-type records converted at
once (the framing half of :mod:`mavclass.telemetry.tlog_index`)."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mavclass.telemetry.routing import ATTITUDE, DATA_KINDS, GLOBAL, KIND, POSITION

WINDOW = 1 << 20
"""Bytes of the file walked and converted at a time (bounds the per-block copies and arrays)."""
MARKER_V1, MARKER_V2 = 0xFE, 0xFD
SIGNED = 0x01  # MAVLINK_IFLAG_SIGNED
RESCAN_S = 3 * 24 * 60 * 60  # pymavlink re-scans a record time this far from the last good one after bad data
NUMPY_CODES = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "Q": "<u8", "q": "<i8",
       "f": "<f4", "d": "<f8"}
DATA_FIELDS = {
    POSITION: ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
    ATTITUDE: ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    GLOBAL: ("time_boot_ms", "lat", "lon", "alt", "vx", "vy", "vz"),
}


class IrregularFile(Exception):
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


def walk_records(buf: bytes, base: int, n: int, o: int, expect: int) -> tuple[list[int], int, int, bool]:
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


class Dialect:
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
            self.dtypes[k] = message_dtype(table[i], DATA_FIELDS.get(k, ()))
        if any(self.dtypes.get(k) is None for k in DATA_FIELDS) or set(DATA_KINDS) - set(DATA_FIELDS):
            raise IrregularFile("a data message this reader does not unpack (or its layout): decode them all")

    def lookup(self, msgid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(known, kind, crc_extra) of each message id (kind -1: not routed)."""
        j = np.minimum(np.searchsorted(self.known, msgid), self.known.shape[0] - 1)
        known = self.known[j] == msgid
        return known, np.where(known, self.kind[j], -1), self.extra[j]


_DIALECTS: dict[str, Dialect] = {}


def message_dtype(msgtype: Any, fields: tuple[str, ...]) -> np.dtype | None:
    """The packed numpy dtype of a message's payload (wire order) from pymavlink's struct format,
    or None for layouts with arrays or strings (those messages are decoded by pymavlink)."""
    fmt = msgtype.unpacker.format
    fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
    chars = fmt.lstrip("<")
    names = msgtype.ordered_fieldnames
    if len(chars) != len(names) or any(c not in NUMPY_CODES for c in chars) or any(f not in names for f in fields):
        return None
    dt = np.dtype([(name, NUMPY_CODES[c]) for name, c in zip(names, chars, strict=True)])
    return dt if dt.itemsize == msgtype.unpacker.size else None


def gather_bytes(u8: np.ndarray, start: np.ndarray, width: int) -> np.ndarray:
    """(k, width) bytes from each start (every row inside the map), copied."""
    return sliding_window_view(u8, width)[start]


class RecordBlock:
    """One block of records: header fields, times, validity and routing kind, all arrays."""

    def __init__(self, u8: np.ndarray, starts: list[int], dialect: Dialect) -> None:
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
        self.ts = gather_bytes(u8, off, 8).view(">u8").reshape(-1).astype(np.float64) * 1.0e-6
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
            got = x25_crc(gather_bytes(u8, start, width), extra[rows])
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
                out[sel, :width] = gather_bytes(u8, start[sel], width)
        return out.view(dt).reshape(-1)


def dialect_of(conn: Any) -> Dialect:
    """The dialect of the connection's parser (pymavlink picks it, and switches to MAVLink 2 at the first
    MAVLink 2 packet it meets), cached per dialect module."""
    mod = sys.modules[type(conn.mav).__module__]
    d = _DIALECTS.get(mod.__name__)
    if d is None:
        d = _DIALECTS[mod.__name__] = Dialect(mod)
    return d
