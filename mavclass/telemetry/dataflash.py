"""ArduPilot DataFlash ``.bin`` logs -> a Track, decoded by pymavlink's DFReader.

One log is one vehicle. What each firmware generation logs (DESIGN.md) and
how it becomes the canonical streams:

- position stream: ``XKF1`` (EKF3), ``NKF1`` (EKF2) or ``EKF1`` (older) PN, PE,
  PD (m) and VN, VE, VD (m/s). Several EKF cores log the same message with a
  core field ``C``: only the lowest core present is used (mixing cores would
  make a saw-tooth of their small disagreements). If several EKF messages are
  present, the newest generation wins (XKF1 > NKF1 > EKF1).
- attitude stream: ``ATT`` Roll, Pitch, Yaw in degrees (yaw 0..360), converted
  to radians with yaw wrapped to [-pi, pi) as MAVLink ATTITUDE sends it.
- body rates (p, q, r): ``IMU`` GyrX..Z (rad/s; instance ``I`` 0, else the
  lowest; ``IMU2`` if there is no ``IMU``), else ``RATE`` R, P, Y (deg/s).
  The gyro is logged at its own rate, not at ATT's: its samples are
  interpolated linearly onto ATT's timestamps (the gyro rate is usually
  higher, so linear interpolation loses nothing the window grid keeps); ATT
  samples outside the gyro's time range are left out rather than extrapolated.
  A log with neither gets body rates from the Euler-angle derivatives
  (p = phi' - psi' sin theta, ...), noted in ``stats["warnings"]``.
- position fallbacks, for logs without EKF messages (old ArduCopter 3.1 logs
  carry only ATT and GPS): ``POS`` Lat, Lng, Alt (degrees, m AMSL) about its
  first fix, with velocity from ``GPS`` (Spd m/s, GCrs deg, VZ m/s down)
  interpolated onto POS times (north/east components, not the course angle);
  else ``GPS`` alone (instance 0; lat = lon = 0 rows, no fix, skipped).
  ``Track.position_source`` names the message used.
- status (``Track.status``): ``ARM`` ArmState and ``EV`` events (10 armed,
  11 disarmed, 18 land complete, 28 not landed: ArduPilot's LogEvent ids)
  -> armed / landed; ``GPS`` Status (instance 0; AP_GPS status numbers match
  MAVLink's fix_type) -> gps_fix; the EKF health of the newest generation
  logged (``XKF4`` / ``NKF4`` / ``EKF4``, lowest core) -> position_ok: the
  solution status SS (nav_filter_status: horizontal position rel or abs
  valid, not constant-position mode) and the innovation test ratios SV, SP,
  SH all <= 1 (above 1 the filter rejects its measurements); ArduPlane's
  ``STAT`` Armed and isFlying -> armed / landed. Messages without a time of
  their own (old EV) take the latest time seen.
- time: ``TimeUS`` (µs) or ``TimeMS`` (ms) since boot, stored as ms; old
  ``GPS`` records carry GPS week time in TimeMS and the boot time in ``T``.
- declared kind: ``MSG`` texts ("ArduCopter V3.3", "APM:Copter V3.4",
  "ArduPlane V3.1.2", "Frame: QUAD", "Frame: HELI", TradHeli ...), and the
  copter parameter ``FRAME_CLASS`` if logged.
- key: (``SYSID_THISMAV`` parameter if logged, else 1; component 1).
"""

from __future__ import annotations

import os
from array import array

import numpy as np

from mavclass.telemetry.dataflash_fields import (
    add_status_record,
    num,
    time_ms,
    tracked_parameter,
)
from mavclass.telemetry.dataflash_index import read_records
from mavclass.telemetry.dataflash_open import _close_reader, _construct, open_dataflash  # noqa: F401 - re-exported
from mavclass.telemetry.declared import CLASS_MAV_TYPE, NAME_MAV_TYPE, combine_kinds, firmware_kind
from mavclass.telemetry.errors import TelemetryFileError, dataflash_ends_mid_record, mark_truncated
from mavclass.telemetry.geo import course_to_ne, geodetic_to_ned, valid_fix
from mavclass.telemetry.quiet import _quiet
from mavclass.telemetry.track import FILE_CAPACITY, Track

EKF_MESSAGES = ("XKF1", "NKF1", "EKF1")
HEALTH_MESSAGES = ("XKF4", "NKF4", "EKF4")
# ArduPilot LogEvent ids -> (status field, value)
NAV_POS_HORIZ = 8 | 16  # nav_filter_status: horizontal position relative / absolute valid
NAV_CONST_POS_MODE = 128
GYRO_MESSAGES = ("IMU", "IMU2")
# ArduCopter FRAME_CLASS -> declared name
FRAME_CLASS = {1: "quadcopter", 2: "hexarotor", 3: "octorotor", 4: "octorotor", 5: "hexarotor", 6: "helicopter",
               7: "tricopter", 8: "singlecopter", 9: "coaxial", 10: "bicopter", 11: "helicopter", 12: "dodecarotor",
               13: "helicopter", 14: "decarotor"}
_TYPES = ["ATT", *EKF_MESSAGES, *GYRO_MESSAGES, "RATE", "MSG", "PARM", "GPS", "POS", "EV", "ARM", "STAT",
          *HEALTH_MESSAGES]


class _Rows:
    """Rows of numbers appended one at a time, stored flat as doubles (8 bytes a value, not a tuple of floats).

    A value that is not a number raises at once, inside the reading loop,
    where a damaged record is expected.
    """

    def __init__(self, cols: int) -> None:
        self.cols = cols
        self._data = array("d")

    def append(self, row: tuple) -> None:
        self._data.extend(array("d", row))  # all or nothing: a bad value never leaves half a row

    def __len__(self) -> int:
        return len(self._data) // self.cols

    def array(self) -> np.ndarray:
        return np.frombuffer(self._data, dtype=np.float64).reshape(-1, self.cols)

    @classmethod
    def of(cls, rows: np.ndarray) -> _Rows:
        """Rows already collected as a (k, cols) array (the indexed reader's)."""
        out = cls(rows.shape[1])
        out._data.frombytes(np.ascontiguousarray(rows, dtype=np.float64).tobytes())
        return out




def _gps_time_ms(m) -> float | None:
    """Boot time of a GPS record: ``T`` in old logs (where TimeMS is the GPS week time), else as any record."""
    t = getattr(m, "T", None)
    if t is not None:
        return float(t)
    return time_ms(m)


def _interp_rates(t_att: np.ndarray, t_src: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rates interpolated at ATT times inside the source's span; returns (mask of ATT kept, rates)."""
    order = np.argsort(t_src, kind="stable")
    t_src, rates = t_src[order], rates[order]
    keep_src = np.concatenate(([True], np.diff(t_src) > 0))
    t_src, rates = t_src[keep_src], rates[keep_src]
    inside = (t_att >= t_src[0]) & (t_att <= t_src[-1])
    out = np.stack([np.interp(t_att[inside], t_src, rates[:, k]) for k in range(3)], axis=1)
    return inside, out


def _euler_rates(t_ms: np.ndarray, att: np.ndarray) -> np.ndarray:
    """Body rates from Euler angles (ZYX): p = phi' - psi' sin(theta), q = theta' cos(phi) + psi' sin(phi) cos(theta),
    r = -theta' sin(phi) + psi' cos(phi) cos(theta)."""
    if t_ms.shape[0] < 3:
        return np.zeros((t_ms.shape[0], 3))
    t = t_ms / 1000.0
    phi, th, psi = np.unwrap(att[:, 0]), att[:, 1], np.unwrap(att[:, 2])
    with np.errstate(all="ignore"):  # repeated times in a damaged log: non-finite rates, dropped by the Track
        dphi, dth, dpsi = [np.gradient(a, t) for a in (phi, th, psi)]
    p = dphi - dpsi * np.sin(th)
    q = dth * np.cos(phi) + dpsi * np.sin(phi) * np.cos(th)
    r = -dth * np.sin(phi) + dpsi * np.cos(phi) * np.cos(th)
    return np.stack([p, q, r], axis=1)


def _geodetic_position(tr: Track, pos: _Rows, gps: _Rows, warnings: list[str]) -> None:
    """No EKF messages: the position stream from POS (velocity from GPS) or from GPS alone, about the first fix."""
    g = gps.array() if gps else np.zeros((0, 8))
    g = g[valid_fix(g[:, 2], g[:, 3])]
    if g.shape[0]:  # GPS velocity NED: north/east from speed and course, down from VZ
        order = np.argsort(g[:, 0], kind="stable")
        g = g[order]
        g = g[np.concatenate(([True], np.diff(g[:, 0]) > 0))]
        vn, ve = course_to_ne(g[:, 5], g[:, 6])
        g_vel = np.stack([vn, ve, g[:, 7]], axis=1)
    p = pos.array() if pos else np.zeros((0, 4))
    p = p[valid_fix(p[:, 1], p[:, 2])]
    if p.shape[0]:
        t, lla, source = p[:, 0], p[:, 1:4], "POS"
        origin = (lla[0, 0], lla[0, 1], lla[0, 2])  # the first valid fix, kept or not
        if g.shape[0] >= 2:
            inside = (t >= g[0, 0]) & (t <= g[-1, 0])
            t, lla = t[inside], lla[inside]
            vel = np.stack([np.interp(t, g[:, 0], g_vel[:, k]) for k in range(3)], axis=1)
        else:
            warnings.append("POS without GPS velocity: velocity differenced from the positions")
            vel = None
    elif g.shape[0]:
        t, lla, vel, source = g[:, 0], g[:, 2:5], g_vel, "GPS"
        origin = (lla[0, 0], lla[0, 1], lla[0, 2])
    else:
        return
    if t.shape[0] == 0:
        return
    ned = geodetic_to_ned(lla[:, 0], lla[:, 1], lla[:, 2], origin)
    if vel is None:
        if t.shape[0] < 2:
            return
        with np.errstate(all="ignore"):  # repeated times: non-finite, dropped by the Track
            vel = np.stack([np.gradient(ned[:, k], t / 1000.0) for k in range(3)], axis=1)
    tr.position.extend(t, np.concatenate([ned, vel], axis=1))
    tr.position_source = source
    tr.origin = tuple(float(v) for v in origin)  # a map can put the local metres back on the globe
    tr.message_counts[source] = len(pos) if source == "POS" else len(gps)


def _changes(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows where a step function changes value (the first row included): what a StatusSeries stores."""
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    if t.shape[0] == 0:
        return t, v
    change = np.concatenate(([True], np.diff(v) != 0))
    return t[change], v[change]


def _status(tr: Track, events: list, gps: _Rows, health: dict[str, _Rows]) -> None:
    """Fill ``tr.status`` from ARM / EV events, GPS fix and the EKF health (see the module docstring)."""
    add = tr.status.add
    for t, name, value in events:
        add(name, t, value)
    if gps:
        g = gps.array()
        for t, v in zip(*(a.tolist() for a in _changes(g[:, 0], g[:, 1])), strict=True):
            add("gps_fix", t, v)
    for name in HEALTH_MESSAGES:
        if not health[name]:
            continue
        h = health[name].array()
        h = h[h[:, 1] == np.nanmin(h[:, 1])]
        ss, ratio = h[:, 2], h[:, 3]
        if not (np.nan_to_num(ss) != 0).any() and not (np.nan_to_num(ratio) != 0).any():
            continue  # every status and ratio empty or zero for the whole log: not reported, not failed
        ss_int = np.where(np.isfinite(ss), ss, 0).astype(np.int64)
        ss_ok = ~np.isfinite(ss) | (((ss_int & NAV_POS_HORIZ) != 0) & ((ss_int & NAV_CONST_POS_MODE) == 0))
        with np.errstate(invalid="ignore"):
            ratio_ok = ~np.isfinite(ratio) | (ratio <= 1.0)
        ok = (ss_ok & ratio_ok).astype(np.float64)
        for t, v in zip(*(a.tolist() for a in _changes(h[:, 0], ok)), strict=True):
            add("position_ok", t, v)
        break


def read_dataflash(
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
) -> dict[tuple[int, int], Track]:
    """Read a DataFlash log into ``{(sysid, 1): Track}`` (see the module docstring for the mapping).

    Raises :class:`TelemetryFileError` if DFReader cannot read the file; a log
    without ATT / EKF messages gives a Track with empty streams. A binary log is read through
    DFReader's type index (:mod:`mavclass.telemetry.dataflash_index`, ``stats["reader"]``
    "indexed"); one the index cannot read exactly, and a text log, by :func:`read_dataflash_decoded`.
    """
    try:
        rec = read_records(path, capacity, tuple(_TYPES), EKF_MESSAGES, GYRO_MESSAGES, HEALTH_MESSAGES)
    except Exception:  # a damaged log: the decoding reader gives the reason (or reads what it can)
        rec = None
    if rec is None:
        return read_dataflash_decoded(path, capacity, stats)
    warnings: list[str] = []
    if stats is not None:
        stats["reader"] = "indexed"
    return _assemble(str(path), capacity, stats, rec.cut, rec.messages, rec.bad_records, warnings,
                     _Rows.of(rec.att), {k: _Rows.of(v) for k, v in rec.ekf.items()},
                     {k: _Rows.of(v) for k, v in rec.gyro.items()}, _Rows.of(rec.rate), _Rows.of(rec.gps),
                     _Rows.of(rec.pos), {k: _Rows.of(v) for k, v in rec.health.items()}, rec.events, rec.q_enable,
                     rec.kinds, rec.texts, rec.frame_class, rec.sysid)


def read_dataflash_decoded(
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
) -> dict[tuple[int, int], Track]:
    """:func:`read_dataflash` with every kept record decoded by DFReader's ``recv_match``: the reader of
    logs the index cannot read exactly, and the reference the indexed reader is tested against."""
    if stats is not None:
        stats["reader"] = "decoded"
    log = open_dataflash(path)
    source = str(path)
    att = _Rows(4)
    ekf = {name: _Rows(8) for name in EKF_MESSAGES}
    gyro = {name: _Rows(5) for name in GYRO_MESSAGES}
    rate = _Rows(4)
    gps = _Rows(8)  # t, Status, Lat, Lng, Alt, Spd, GCrs, VZ (instance 0)
    pos = _Rows(4)  # t, Lat, Lng, Alt
    health = {name: _Rows(4) for name in HEALTH_MESSAGES}  # t, core, SS, max(SV, SP, SH)
    events: list[tuple[float, str, float]] = []  # (t, status field, value) from ARM / EV
    q_enable: float | None = None
    last_t = 0.0  # latest time seen: the stamp of records without one
    bad_records = 0
    kinds: list[str] = []
    texts: list[str] = []
    frame_class: int | None = None
    sysid = 1
    warnings: list[str] = []
    n = 0
    raw_cap = 8 * capacity  # several EKF cores / IMU instances, gyros faster than ATT: bounded all the same
    try:
        with _quiet():
            while True:
                m = log.recv_match(type=_TYPES)
                if m is None:
                    break
                n += 1
                try:  # a record with a field of the wrong type is skipped, not the rest of the log
                    name = m.get_type()
                    if name == "ATT":
                        t = time_ms(m)
                        if t is not None:
                            last_t = t
                            if len(att) < capacity:
                                att.append((t, m.Roll, m.Pitch, m.Yaw))
                    elif name in ekf:
                        t = time_ms(m)
                        if t is not None and len(ekf[name]) < raw_cap:
                            ekf[name].append((t, getattr(m, "C", 0), m.PN, m.PE, m.PD, m.VN, m.VE, m.VD))
                    elif name in gyro:
                        t = time_ms(m)
                        if t is not None and len(gyro[name]) < raw_cap:
                            gyro[name].append((t, getattr(m, "I", 0), m.GyrX, m.GyrY, m.GyrZ))
                    elif name == "RATE":
                        t = time_ms(m)
                        if t is not None and len(rate) < raw_cap:
                            rate.append((t, m.R, m.P, m.Y))
                    elif name == "GPS":
                        t = _gps_time_ms(m)
                        if t is not None and getattr(m, "I", 0) == 0 and len(gps) < raw_cap:
                            last_t = t
                            gps.append((t, num(m, "Status"), num(m, "Lat"), num(m, "Lng"), num(m, "Alt"),
                                        num(m, "Spd"), num(m, "GCrs"), num(m, "VZ")))
                    elif name == "POS":
                        t = time_ms(m)
                        if t is not None and len(pos) < raw_cap:
                            last_t = t
                            pos.append((t, m.Lat, m.Lng, m.Alt))
                    elif name in health:
                        t = time_ms(m)
                        if t is not None and len(health[name]) < raw_cap:
                            last_t = t
                            ratio = max(num(m, "SV"), num(m, "SP"), num(m, "SH"))  # NaN if all missing
                            health[name].append((t, getattr(m, "C", 0), num(m, "SS"), ratio))
                    elif name in ("EV", "ARM", "STAT"):
                        t = add_status_record(name, m, last_t, events, raw_cap)
                        last_t = last_t if t is None else t
                    elif name == "MSG":
                        text = str(getattr(m, "Message", ""))
                        texts.append(text)
                        kind = firmware_kind(text)
                        if kind:
                            kinds.append(kind)
                    elif name == "PARM":
                        kept = tracked_parameter(m)
                        if kept is not None and kept[0] == "FRAME_CLASS":
                            frame_class = int(kept[1])
                        elif kept is not None and kept[0] == "Q_ENABLE":
                            q_enable = kept[1]
                        elif kept is not None:
                            sysid = int(kept[1])
                except (TypeError, ValueError, OverflowError, AttributeError):
                    bad_records += 1
    except Exception as exc:  # damaged log: keep what was read before the damage
        if n == 0:
            raise TelemetryFileError(f"{source}: not a readable DataFlash log ({type(exc).__name__}: {exc})") from exc
        warnings.append(f"stopped at a damaged record ({type(exc).__name__}: {exc})")
    finally:
        cut = dataflash_ends_mid_record(log)
        _close_reader(log)
    return _assemble(source, capacity, stats, cut, n, bad_records, warnings, att, ekf, gyro, rate, gps, pos, health,
                     events, q_enable, kinds, texts, frame_class, sysid)


def _assemble(source: str, capacity: int, stats: dict | None, cut: bool, n: int, bad_records: int,
              warnings: list[str], att: _Rows, ekf: dict[str, _Rows], gyro: dict[str, _Rows], rate: _Rows,
              gps: _Rows, pos: _Rows, health: dict[str, _Rows], events: list, q_enable: float | None,
              kinds: list[str], texts: list[str], frame_class: int | None, sysid: int,
              ) -> dict[tuple[int, int], Track]:
    """The Track from what a reading collected (both readers: the same rules from here on)."""
    raw_cap = 8 * capacity
    if bad_records:
        warnings.append(f"{bad_records} records with values of the wrong type skipped")
    if len(att) >= capacity or max(len(r) for r in (*ekf.values(), *gyro.values(), rate)) >= raw_cap:
        warnings.append(f"log longer than the cap of {capacity} samples per stream: later records ignored")
    tr = Track(key=(sysid, 1), capacity=capacity, source=source)
    tr.autopilot = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA: DataFlash logs come from ArduPilot
    # position stream: newest EKF generation present, lowest core; else POS (+ GPS velocity); else GPS
    for name in EKF_MESSAGES:
        rows = ekf[name]
        if rows:
            a = rows.array()
            core = np.nanmin(a[:, 1])
            a = a[a[:, 1] == core]
            tr.position.extend(a[:, 0], a[:, 2:8])
            tr.message_counts[name] = len(rows)
            tr.position_source = name
            break
    else:
        _geodetic_position(tr, pos, gps, warnings)
    _status(tr, events, gps, health)
    # attitude stream: ATT angles + body rates merged onto ATT times
    if att:
        a = att.array()
        t_att = a[:, 0]
        ang = np.radians(a[:, 1:4])
        ang[:, 2] = (ang[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
        src = None
        for name in GYRO_MESSAGES:
            if gyro[name]:
                g = gyro[name].array()
                inst = 0 if (g[:, 1] == 0).any() else np.nanmin(g[:, 1])
                g = g[g[:, 1] == inst]
                src = (name, g[:, 0], g[:, 2:5])
                break
        if src is None and rate:
            r = rate.array()
            src = ("RATE", r[:, 0], np.radians(r[:, 1:4]))
        if src is not None and src[1].shape[0] >= 2:
            inside, rates = _interp_rates(t_att, src[1], src[2])
            t_att, ang = t_att[inside], ang[inside]
        else:
            warnings.append("no IMU or RATE body rates: p, q, r derived from the ATT angles")
            rates = _euler_rates(t_att, ang)
        tr.attitude.extend(t_att, np.concatenate([ang, rates], axis=1))
        tr.message_counts["ATT"] = len(att)
    if not [k for k in kinds if k != "copter"] and frame_class in FRAME_CLASS:
        declared = FRAME_CLASS[frame_class]  # a bare "ArduCopter" text: the frame parameter says which
    else:
        declared = combine_kinds(kinds)
    if q_enable is not None:
        tr.set_parameter("Q_ENABLE", q_enable)
        if declared == "fixed-wing" and q_enable == 1:
            declared = "quadplane"  # an ArduPlane flying as a quadplane: a VTOL
    tr.declared = declared
    tr.mav_type = (1 if declared == "quadplane" else CLASS_MAV_TYPE.get(declared, NAME_MAV_TYPE.get(declared))) \
        if declared else None
    if stats is not None:
        stats["messages"] = n
        stats["firmware"] = texts
        stats["warnings"] = warnings
    mark_truncated({tr.key: tr}, cut, stats)
    return {tr.key: tr}
