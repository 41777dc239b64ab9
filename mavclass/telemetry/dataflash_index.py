"""DataFlash ``.bin`` -> the records :mod:`mavclass.telemetry.dataflash` keeps, read through DFReader's
own type index and converted in numpy (issue 23).

DFReader indexes a binary log when it opens it (pymavlink's C indexer: the
offsets of every record, per message type); ``recv_match(type=...)`` then
visits the wanted types' records in file order and makes a ``DFMessage`` of
each. The reading here uses the same index, and nothing of what
``recv_match`` does is lost:

- the reader is pymavlink's ``DFReader_binary`` without its clock set-up
  (``init_clock`` parses messages until it finds a GPS time, the whole log
  when there is none; the Tracks use the records' own TimeUS / TimeMS, never
  DFReader's clock);
- the bulk types (ATT, the EKF position and health messages, IMU, RATE, GPS,
  POS) are unpacked with a numpy dtype built from the log's own FMT
  (pymavlink's ``FORMAT_TO_STRUCT``), with ``DFMessage``'s conversions
  (``int`` / ``float``, the format's multiplier applied as DFMessage applies
  it: a division for multipliers below 1);
- the few others the reader needs (EV, ARM, STAT, MSG, PARM) are parsed by
  DFReader's own ``_parse_next`` at their offsets, in file order, with the
  "latest time seen" they may need merged from the bulk types' times;
- what ``recv_match`` visits decides the end: the first visited record the
  file's end cuts stops the reading there, as it stops ``recv_match``.

A log this cannot read exactly as ``recv_match`` does (a visited type whose
FMT does not match its length or columns, or is defined twice; a field the
reader needs stored as text; a text log) gives None, and the caller reads
it message by message as before.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavclass.telemetry.dataflash_fields import add_status_record, tracked_parameter
from mavclass.telemetry.dataflash_open import _close_reader, _construct
from mavclass.telemetry.declared import firmware_kind
from mavclass.telemetry.errors import dataflash_ends_mid_record, require_log_file
from mavclass.telemetry.quiet import _quiet

NOT_STRICT = ("MODE", "MSG", "PARM", "STAT", "ORGN", "VER")
"""Types DFReader's ``skip_to_type`` always visits (without ``strict``) besides those asked for."""
SPARSE = ("EV", "ARM", "STAT", "MSG", "PARM")
"""Types parsed by DFReader one by one (a few records a flight), in file order."""
_NP = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4", "q": "<i8", "Q": "<u8",
       "f": "<f4", "d": "<f8", "e": "<f2"}


@dataclass
class FlashRecords:
    """What the DataFlash reader's loop collects, as arrays (rows as ``_Rows`` holds them)."""

    att: np.ndarray
    ekf: dict[str, np.ndarray]
    gyro: dict[str, np.ndarray]
    rate: np.ndarray
    gps: np.ndarray
    pos: np.ndarray
    health: dict[str, np.ndarray]
    events: list[tuple[float, str, float]] = field(default_factory=list)
    q_enable: float | None = None
    kinds: list[str] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    frame_class: int | None = None
    sysid: int = 1
    bad_records: int = 0
    messages: int = 0
    cut: bool = False


_INDEXED: list[type] = []


def _indexed_class() -> type:
    """``DFReader_binary`` without the clock set-up (the records' own times are used, not DFReader's clock)."""
    if not _INDEXED:
        from pymavlink import DFReader

        class _Indexed(DFReader.DFReader_binary):
            def init_clock(self) -> None:
                self.clock = None
                self._rewind(keep_messages=True)

        _INDEXED.append(_Indexed)
    return _INDEXED[0]


def _open_index(path: str) -> Any:
    """pymavlink's ``DFReader_binary`` with its index and formats, without the clock set-up; None for a
    text log (read message by message). Raises what DFReader raises on a damaged file."""
    require_log_file(path)
    with open(path, "rb") as f:
        if f.read(2) != b"\xa3\x95":
            return None
    with _quiet():
        return _construct(_indexed_class(), path)


class _Index:
    """One log's index: the offsets of the visited types' complete records, before the first cut one."""

    def __init__(self, reader: Any, types: tuple[str, ...]) -> None:
        from pymavlink.DFReader import FORMAT_TO_STRUCT

        self.reader = reader
        self.u8 = np.frombuffer(reader.data_map, dtype=np.uint8)
        self.size = reader.data_len
        self.struct = FORMAT_TO_STRUCT
        self.types = [t for t in types if t in reader.name_to_id]
        visited = list(dict.fromkeys([*self.types, *(t for t in NOT_STRICT if t in reader.name_to_id)]))
        ids = [reader.name_to_id[t] for t in visited]
        if len(set(ids)) != len(ids):
            raise _Unsupported("two visited types share a type id")
        fmt_type = next((k for k, f in reader.formats.items() if f.name == "FMT"), None)
        fmt_len = reader.formats[fmt_type].len if fmt_type is not None else 0
        defined: dict[int, set[bytes]] = {}  # type id -> the FMT bodies defining it
        for o in (reader.offsets[fmt_type] if fmt_type is not None else []):
            defined.setdefault(int(self.u8[o + 3]), set()).add(bytes(reader.data_map[o:o + fmt_len]))
        stop = self.size
        self.offsets: dict[str, np.ndarray] = {}
        for name, tid in zip(visited, ids, strict=True):
            fmt = reader.formats.get(tid)
            if fmt is None or fmt.name != name or len(defined.get(tid, ())) > 1:
                raise _Unsupported(f"{name}: format missing, renamed or defined twice otherwise")
            chars = [c for c in fmt.format]
            if struct.calcsize(fmt.msg_struct) != fmt.len - 3 or len(fmt.columns) != len(chars):
                raise _Unsupported(f"{name}: format does not match its length or columns")
            off = np.asarray(reader.offsets[tid], dtype=np.int64)
            cut = off[off + fmt.len > self.size]
            if cut.shape[0]:
                stop = min(stop, int(cut[0]))
            self.offsets[name] = off
        self.stop = stop  # recv_match stops at the first visited record the file's end cuts
        for name in visited:
            off = self.offsets[name]
            self.offsets[name] = off[off < stop]

    def end_offset(self) -> int:
        """Where DFReader's offset is once ``recv_match`` has returned None."""
        return self.stop + 3 if self.stop < self.size else self.size

    def has(self, name: str, col: str) -> bool:
        return col in self.reader.formats[self.reader.name_to_id[name]].colhash

    def column(self, name: str, col: str, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        """One numeric column of a type's records (float64), as ``DFMessage.__getattr__`` returns it."""
        fmt = self.reader.formats[self.reader.name_to_id[name]]
        i = fmt.colhash[col]
        c = fmt.format[i]
        code = self.struct[c][0]
        if code not in _NP:
            raise _Unsupported(f"{name}.{col} is not a number")
        start = 3 + struct.calcsize("<" + "".join(self.struct[x][0] for x in fmt.format[:i]))
        width = struct.calcsize("<" + code)
        off = self.offsets[name][rows]
        raw = self.u8[(off + start)[:, None] + np.arange(width, dtype=np.int64)].view(_NP[code]).reshape(-1)
        with np.errstate(invalid="ignore"):  # signalling NaNs in a damaged log: NaN, as struct gives them
            v = raw.astype(np.float64)
        mult = fmt.msg_mults[i]
        if mult is not None:
            v = v / (1 / mult) if 0.0 < mult < 1.0 else v * mult
        return v

    def time_ms(self, name: str, rows: slice | np.ndarray = slice(None)) -> np.ndarray | None:
        """``_time_ms`` of the records: TimeUS / 1000, else TimeMS, else None."""
        if self.has(name, "TimeUS"):
            return self.column(name, "TimeUS", rows) / 1000.0
        if self.has(name, "TimeMS"):
            return self.column(name, "TimeMS", rows)
        return None

    def optional(self, name: str, col: str, default: float, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        """``getattr(m, col, default)`` of the records."""
        if self.has(name, col):
            return self.column(name, col, rows)
        return np.full(self.offsets[name][rows].shape[0], default, dtype=np.float64)

    def required(self, name: str, cols: tuple[str, ...], rows: slice | np.ndarray = slice(None)) -> list[np.ndarray]:
        if not all(self.has(name, c) for c in cols):
            raise _Unsupported(f"{name}: fields missing")  # the reader counts each record bad: read them so
        return [self.column(name, c, rows) for c in cols]

    def parse(self, offset: int) -> Any:
        """The DFMessage at ``offset``, made by DFReader's own parser."""
        r = self.reader
        r.offset = offset
        r.remaining = r.data_len - offset
        return r._parse_next()


class _Unsupported(Exception):
    """A log the index cannot read exactly as ``recv_match`` does: read it message by message."""


def _python_max(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``max(a, b, c)`` elementwise with Python's NaN behaviour (a later value wins only if it is greater)."""
    out = np.where(b > a, b, a)
    return np.where(c > out, c, out)


def read_records(
    path: str | os.PathLike,
    capacity: int,
    types: tuple[str, ...],
    ekf: tuple[str, ...],
    gyro: tuple[str, ...],
    health: tuple[str, ...],
) -> FlashRecords | None:
    """The records :func:`mavclass.telemetry.dataflash.read_dataflash` collects, through DFReader's index;
    None when the log must be read message by message (see the module docstring).

    ``types`` are the types the reader asks ``recv_match`` for; ``ekf``, ``gyro``, ``health`` its EKF
    position, gyro and EKF health messages (the LogEvent ids: dataflash_fields.EVENTS). Raises what DFReader raises
    on opening a damaged log (the caller turns it into TelemetryFileError).
    """
    source = str(path)
    reader = _open_index(source)
    if reader is None:
        return None
    index = None
    try:
        index = _Index(reader, types)
        out = _collect(index, capacity, ekf, gyro, health)
        reader.offset = index.end_offset()
        out.cut = dataflash_ends_mid_record(reader)
        return out
    except _Unsupported:
        return None
    finally:
        if index is not None:
            index.u8 = None  # type: ignore[assignment]  # the last view of DFReader's map
        _close_reader(reader)


def _collect(ix: _Index, capacity: int, ekf: tuple[str, ...], gyro: tuple[str, ...],
             health: tuple[str, ...]) -> FlashRecords:
    """The bulk types vectorised, then the sparse ones in file order (the reader loop's rules, type by type)."""
    raw_cap = 8 * capacity
    present = set(ix.types)
    n = sum(ix.offsets[t].shape[0] for t in ix.types)
    stamps: list[tuple[np.ndarray, np.ndarray]] = []  # (offsets, times) of records that set "the latest time"

    def rows(name: str, cap: int) -> tuple[slice, np.ndarray | None]:
        """The first ``cap`` records of a type and their times (None: the type is absent or has no time)."""
        t = ix.time_ms(name, slice(0, cap)) if name in present else None
        return slice(0, cap), t

    att = np.zeros((0, 4))
    if "ATT" in present:
        t_all = ix.time_ms("ATT")
        if t_all is not None:
            stamps.append((ix.offsets["ATT"], t_all))
            k = slice(0, capacity)
            att = np.stack([t_all[k], *ix.required("ATT", ("Roll", "Pitch", "Yaw"), k)], axis=1)
    def instance_rows(name: str, instance: str, fields: tuple[str, ...]) -> np.ndarray:
        """(time, instance, *fields) rows of one per-core / per-IMU record, empty when it is absent."""
        k, t = rows(name, raw_cap)
        if t is None:
            return np.zeros((0, 2 + len(fields)))
        return np.stack([t, ix.optional(name, instance, 0, k), *ix.required(name, fields, k)], axis=1)

    ekf_rows = {name: instance_rows(name, "C", ("PN", "PE", "PD", "VN", "VE", "VD")) for name in ekf}
    gyro_rows = {name: instance_rows(name, "I", ("GyrX", "GyrY", "GyrZ")) for name in gyro}
    rate = np.zeros((0, 4))
    k, t = rows("RATE", raw_cap)
    if t is not None:
        rate = np.stack([t, *ix.required("RATE", ("R", "P", "Y"), k)], axis=1)
    gps = np.zeros((0, 8))
    if "GPS" in present:
        t = ix.column("GPS", "T") if ix.has("GPS", "T") else ix.time_ms("GPS")
        if t is not None:
            keep = np.flatnonzero(ix.optional("GPS", "I", 0) == 0)[:raw_cap]
            cols = [ix.optional("GPS", c, np.nan, keep) for c in ("Status", "Lat", "Lng", "Alt", "Spd", "GCrs", "VZ")]
            gps = np.stack([t[keep], *cols], axis=1)
            stamps.append((ix.offsets["GPS"][keep], t[keep]))
    pos = np.zeros((0, 4))
    k, t = rows("POS", raw_cap)
    if t is not None:
        stamps.append((ix.offsets["POS"][k], t))
        pos = np.stack([t, *ix.required("POS", ("Lat", "Lng", "Alt"), k)], axis=1)
    health_rows = {}
    for name in health:
        health_rows[name] = np.zeros((0, 4))
        k, t = rows(name, raw_cap)
        if t is not None:
            stamps.append((ix.offsets[name][k], t))
            ratio = _python_max(*(ix.optional(name, c, np.nan, k) for c in ("SV", "SP", "SH")))
            health_rows[name] = np.stack([t, ix.optional(name, "C", 0, k), ix.optional(name, "SS", np.nan, k),
                                          ratio], axis=1)
    out = FlashRecords(att=att, ekf=ekf_rows, gyro=gyro_rows, rate=rate, gps=gps, pos=pos, health=health_rows,
                       messages=n)
    _sparse(ix, out, stamps, raw_cap)
    return out


def _sparse(ix: _Index, out: FlashRecords, stamps: list[tuple[np.ndarray, np.ndarray]], raw_cap: int) -> None:
    """EV, ARM, STAT, MSG, PARM parsed by DFReader in file order, with the reader loop's rules for each."""
    sparse = [(int(o), name) for name in SPARSE if name in ix.offsets and name in ix.types
              for o in ix.offsets[name].tolist()]
    if not sparse:
        return
    sparse.sort()
    if stamps:
        s_off = np.concatenate([s[0] for s in stamps])
        s_t = np.concatenate([s[1] for s in stamps])
        order = np.argsort(s_off, kind="stable")
        s_off, s_t = s_off[order], s_t[order]
    else:
        s_off, s_t = np.zeros(0, np.int64), np.zeros(0)
    seq_off, seq_t = -1, 0.0  # the latest time a sparse record set, and where
    events = out.events
    with _quiet():
        for o, name in sparse:
            j = int(np.searchsorted(s_off, o)) - 1
            last_t = seq_t if j < 0 or seq_off > s_off[j] else float(s_t[j])
            m = ix.parse(o)
            if m is None:  # pragma: no cover - the index vouches for a complete record
                continue
            try:
                if name in ("EV", "ARM", "STAT"):
                    t = add_status_record(name, m, last_t, events, raw_cap)
                    if t is not None:
                        seq_off, seq_t = o, t
                elif name == "MSG":
                    text = str(getattr(m, "Message", ""))
                    out.texts.append(text)
                    kind = firmware_kind(text)
                    if kind:
                        out.kinds.append(kind)
                else:  # PARM
                    kept = tracked_parameter(m)
                    if kept is not None and kept[0] == "FRAME_CLASS":
                        out.frame_class = int(kept[1])
                    elif kept is not None and kept[0] == "Q_ENABLE":
                        out.q_enable = kept[1]
                    elif kept is not None:
                        out.sysid = int(kept[1])
            except (TypeError, ValueError, OverflowError, AttributeError):
                out.bad_records += 1


