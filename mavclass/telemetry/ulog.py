"""PX4 ULog ``.ulg`` logs -> a Track, decoded by pyulog.

One log is one vehicle and one boot. What each PX4 generation logs and how
it becomes the canonical streams (checked on PX4 1.6-era logs, 1.12-era and
1.14+ SITL, and the PX4 uORB message docs):

- position stream: ``vehicle_local_position`` x, y, z (m) and vx, vy, vz (m/s),
  NED about the estimator's origin (``position_source`` "vehicle_local_position").
  Without it, ``vehicle_global_position`` lat, lon (deg), alt (m AMSL) as NED
  about the first fix (pymap3d), with vel_n, vel_e, vel_d where logged (PX4 up
  to about 1.11) and otherwise the derivative of that position (a warning says so).
- attitude stream: ``vehicle_attitude`` q (w, x, y, z; Hamilton, body FRD to
  NED) -> roll, pitch, yaw (ZYX Euler, yaw in [-pi, pi)). Body rates, measured
  only (never a setpoint), first found of: ``vehicle_angular_velocity`` xyz
  (PX4 1.10+); rollspeed, pitchspeed, yawspeed of ``vehicle_attitude`` itself
  (older PX4); ``sensor_combined`` gyro_rad (raw gyro). Rates logged at their own
  times are interpolated linearly onto the attitude times; attitude samples
  outside their span are left out. With none, rates come from the angles'
  derivatives, as for DataFlash (a warning says so).
- time: ``timestamp_sample`` (when the measurement was taken, PX4 1.11+) where
  logged and non-zero, else ``timestamp``; both in µs since boot, stored as ms.
  Status values take the same time as the sample they came with.
  SITL logs may stamp wall-clock µs, beyond the uint32 ``time_boot_ms`` range
  a Track accepts: then every time is taken from the log's first timestamp
  (a warning says so).
- status: ``vehicle_status`` arming_state (2 = ARMED in every PX4 version; the
  1.6-era ARMED_ERROR state 3 counts as not armed) -> "armed";
  ``vehicle_land_detected`` landed -> "landed"; ``vehicle_gps_position``
  fix_type (else ``sensor_gps``, PX4 1.14+) -> "gps_fix";
  ``vehicle_local_position`` xy_valid -> "position_ok".
- declared type: ``vehicle_status`` system_type (the MAV_TYPE, in all three
  generations), else the ``MAV_TYPE`` parameter, else vehicle_type (1 rotary
  wing, 2 fixed wing; 1.8+) or is_rotary_wing (older), named by
  :func:`~mavclass.telemetry.declared.declared_name`. ``is_vtol`` (or a VTOL
  MAV_TYPE 19-25) declares a VTOL: declared.py's name for its MAV_TYPE if that
  is a VTOL name ("vtol-fixedrotor"), else "vtol". ``autopilot`` is 12 (MAV_AUTOPILOT_PX4).
- key: (``MAV_SYS_ID`` parameter if logged, else 1; component 1).

Only instance 0 of each topic is read. pyulog is given bounded containers and
per-topic caps (from ``capacity``), so a long or hostile log cannot take
unbounded memory; its prints on damaged files are silenced, its exceptions
become :class:`TelemetryFileError`, and what was read before damage is kept.
"""

from __future__ import annotations

import os

import numpy as np
from pyulog import ULog

from mavclass.telemetry.dataflash import _euler_rates, _interp_rates
from mavclass.telemetry.declared import declared_name
from mavclass.telemetry.errors import TelemetryFileError, mark_truncated
from mavclass.telemetry.track import FILE_CAPACITY, MAX_TIME_MS, Track
from mavclass.telemetry.ulog_bounded import MAX_FIELDS, MAX_INFO, MAX_ITEMS, TOPICS, _open

MAV_AUTOPILOT_PX4 = 12
VTOL_MAV_TYPES = frozenset(range(19, 26))  # VTOL_TAILSITTER_DUOROTOR .. VTOL_RESERVED5
ARMED = 2  # vehicle_status.ARMING_STATE_ARMED
RATE_TOPICS = ("vehicle_angular_velocity", "sensor_combined")
__all__ = ["read_ulog", "quaternion_to_euler", "TOPICS", "MAX_FIELDS", "MAX_ITEMS", "MAX_INFO", "RATE_TOPICS"]
# ---- topics -> arrays -----------------------------------------------------------------------
def _topic(log: ULog, name: str) -> dict[str, np.ndarray] | None:
    """The fields of a topic's instance 0 (the longest if it was subscribed several times)."""
    found = [d for d in log.data_list if d.name == name and d.multi_id == 0]
    if not found:
        return None
    data = max(found, key=lambda d: len(d.data["timestamp"])).data
    return data if len(data["timestamp"]) else None


def _times_us(d: dict[str, np.ndarray]) -> np.ndarray:
    """When each sample was measured (µs): timestamp_sample where logged and set, else timestamp."""
    t = d["timestamp"].astype(np.float64)
    ts = d.get("timestamp_sample")
    if ts is not None:
        ts = ts.astype(np.float64)
        t = np.where(ts > 0, ts, t)
    return t


def _cols(d: dict[str, np.ndarray], names: list[str]) -> np.ndarray | None:
    if not all(n in d for n in names):
        return None
    with np.errstate(invalid="ignore"):  # signalling NaNs in a damaged log: NaN, dropped by the Track
        return np.stack([d[n].astype(np.float64) for n in names], axis=1)


def quaternion_to_euler(q: np.ndarray) -> np.ndarray:
    """(k, 4) quaternions w, x, y, z (body FRD to NED) -> (k, 3) roll, pitch, yaw (ZYX, yaw in [-pi, pi))."""
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(all="ignore"):  # a zero quaternion in a damaged log: NaN, dropped by the Track
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    yaw = (yaw + np.pi) % (2.0 * np.pi) - np.pi
    return np.stack([roll, pitch, yaw], axis=1)


def _position(log: ULog, warnings: list[str]) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(times µs, (k, 6) NED position and velocity, source topic) or None."""
    d = _topic(log, "vehicle_local_position")
    if d is not None:
        v = _cols(d, ["x", "y", "z", "vx", "vy", "vz"])
        if v is not None:
            return _times_us(d), v, "vehicle_local_position"
    d = _topic(log, "vehicle_global_position")
    if d is None or _cols(d, ["lat", "lon", "alt"]) is None:
        return None
    import pymap3d

    t = _times_us(d)
    geo = _cols(d, ["lat", "lon", "alt"])
    ok = np.isfinite(geo).all(axis=1)
    if not ok.any():
        return None
    t, geo = t[ok], geo[ok]
    n, e, dn = pymap3d.geodetic2ned(geo[:, 0], geo[:, 1], geo[:, 2], *geo[0])
    ned = np.stack([n, e, dn], axis=1)
    vel = _cols(d, ["vel_n", "vel_e", "vel_d"])
    if vel is not None:
        vel = vel[ok]
    elif t.shape[0] >= 2 and (np.diff(t) > 0).all():
        vel = np.stack([np.gradient(ned[:, k], t / 1e6) for k in range(3)], axis=1)
        warnings.append("vehicle_global_position without velocities: vx, vy, vz from the position's derivative")
    else:
        vel = np.full_like(ned, np.nan)
    return t, np.concatenate([ned, vel], axis=1), "vehicle_global_position"


def _rates(log: ULog, att: dict[str, np.ndarray]) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(source, times µs, (k, 3) body rates rad/s) of the first measured-rate source present."""
    d = _topic(log, "vehicle_angular_velocity")
    if d is not None and (r := _cols(d, ["xyz[0]", "xyz[1]", "xyz[2]"])) is not None:
        return "vehicle_angular_velocity", _times_us(d), r
    if (r := _cols(att, ["rollspeed", "pitchspeed", "yawspeed"])) is not None:
        return "vehicle_attitude", _times_us(att), r
    d = _topic(log, "sensor_combined")
    if d is not None and (r := _cols(d, ["gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"])) is not None:
        return "sensor_combined", _times_us(d), r
    return None


def _attitude(log: ULog, warnings: list[str]) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(times µs, (k, 6) roll, pitch, yaw, p, q, r, rate source) or None."""
    att = _topic(log, "vehicle_attitude")
    if att is None or (q := _cols(att, ["q[0]", "q[1]", "q[2]", "q[3]"])) is None:
        return None
    t = _times_us(att)
    ang = quaternion_to_euler(q)
    src = _rates(log, att)
    if src is not None and src[0] == "vehicle_attitude":
        rates = src[2]
    elif src is not None and np.isfinite(src[1]).sum() >= 2:
        inside, rates = _interp_rates(t, src[1], src[2])
        t, ang = t[inside], ang[inside]
    else:
        warnings.append("no vehicle_angular_velocity or sensor_combined body rates: p, q, r derived from the attitude")
        src = ("attitude angles",)
        rates = _euler_rates(t / 1000.0, ang)
    return t, np.concatenate([ang, rates], axis=1), src[0]


def _status(log: ULog) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(status field, times µs, values) for each status topic present."""
    out = []
    for topic, field, name, conv in (
        ("vehicle_status", "arming_state", "armed", lambda v: (v == ARMED).astype(float)),
        ("vehicle_land_detected", "landed", "landed", lambda v: (v != 0).astype(float)),
        ("vehicle_local_position", "xy_valid", "position_ok", lambda v: (v != 0).astype(float)),
    ):
        d = _topic(log, topic)
        if d is not None and field in d:
            out.append((name, _times_us(d), conv(d[field])))
    for topic in ("vehicle_gps_position", "sensor_gps"):
        d = _topic(log, topic)
        if d is not None and "fix_type" in d:
            out.append(("gps_fix", _times_us(d), d["fix_type"].astype(float)))
            break
    return out


def _declared(log: ULog) -> tuple[int | None, str | None]:
    """(MAV_TYPE or None, declared name) from vehicle_status, else the MAV_TYPE parameter."""
    d = _topic(log, "vehicle_status") or {}
    mav_type = None
    if "system_type" in d:
        st = d["system_type"][d["system_type"] > 0]
        mav_type = int(st[-1]) if st.size else None
    if mav_type is None:
        p = log.initial_parameters.get("MAV_TYPE")
        mav_type = int(p) if isinstance(p, (int, np.integer)) and 0 < int(p) < 256 else None
    vtol = bool("is_vtol" in d and d["is_vtol"].any()) or mav_type in VTOL_MAV_TYPES
    if vtol:  # declared.py's name for a VTOL MAV_TYPE where it has one ("vtol-fixedrotor"), else "vtol"
        name = declared_name(mav_type) if mav_type is not None else None
        return mav_type, name if name and name.startswith("vtol") else "vtol"
    if mav_type is not None:
        return mav_type, declared_name(mav_type)
    if "vehicle_type" in d and d["vehicle_type"].size:
        kind = int(d["vehicle_type"][-1])
        return (1, "fixed-wing") if kind == 2 else (None, "rotary-wing" if kind == 1 else None)
    if "is_rotary_wing" in d and d["is_rotary_wing"].size:
        return (None, "rotary-wing") if d["is_rotary_wing"][-1] else (1, "fixed-wing")
    return None, None


def _clock_offset_us(times: list[np.ndarray]) -> float:
    """0, or the earliest time (µs) if any time is beyond the uint32 ms range a Track accepts (wall-clock SITL)."""
    finite = [t[np.isfinite(t)] for t in times]
    finite = [t for t in finite if t.size]
    if not finite or max(float(t.max()) for t in finite) / 1000.0 < MAX_TIME_MS:
        return 0.0
    return min(float(t.min()) for t in finite)


def _add_changes(tr: Track, name: str, t_ms: np.ndarray, values: np.ndarray) -> None:
    """Only the changes of a status field go to the Track (the series keeps changes anyway)."""
    keep = np.ones(values.shape[0], dtype=bool)
    keep[1:] = values[1:] != values[:-1]
    for t, v in zip(t_ms[keep].tolist(), values[keep].tolist(), strict=True):
        tr.status.add(name, t, v)


def read_ulog(
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
) -> dict[tuple[int, int], Track]:
    """Read a PX4 ULog into ``{(sysid, 1): Track}`` (see the module docstring for the mapping).

    Raises :class:`TelemetryFileError` if pyulog cannot read the file or it
    holds no data at all; a log without the topics gives a Track with empty streams.
    ``stats`` receives "messages" (data messages read), "warnings" (list of str)
    and "rates_source" (the topic the body rates came from), as for DataFlash.
    """
    source = str(path)
    log = _open(source, capacity)
    if log.n_data == 0:
        raise TelemetryFileError(f"{source}: no data messages could be read (truncated or damaged before its data?)")
    warnings: list[str] = []
    if log.file_corruption:
        warnings.append("corrupt data in the log: pyulog skipped it")
    if log.capped:
        warnings.append(f"log longer than the cap of {capacity} samples per stream: later messages of "
                        f"{', '.join(sorted(log.capped))} ignored")
    pos = _position(log, warnings)
    att = _attitude(log, warnings)
    status = _status(log)
    offset_us = _clock_offset_us([s[0] for s in (pos, att) if s is not None] + [s[1] for s in status])
    if offset_us:
        warnings.append(f"timestamps beyond the uint32 ms range (wall-clock SITL log?): times taken from "
                        f"{offset_us:.0f} µs")

    p = log.initial_parameters.get("MAV_SYS_ID")
    sysid = int(p) if isinstance(p, (int, np.integer)) and 1 <= int(p) <= 255 else 1
    tr = Track(key=(sysid, 1), capacity=capacity, source=source)
    tr.autopilot = MAV_AUTOPILOT_PX4
    if pos is not None:
        tr.position.extend((pos[0] - offset_us) / 1000.0, pos[1])
        tr.position_source = pos[2]
        tr.message_counts[pos[2]] = int(pos[0].shape[0])
    if att is not None:
        tr.attitude.extend((att[0] - offset_us) / 1000.0, att[1])
        tr.message_counts["vehicle_attitude"] = log.per_topic.get("vehicle_attitude", 0)
        if att[2] not in ("vehicle_attitude", "attitude angles"):
            tr.message_counts[att[2]] = log.per_topic.get(att[2], 0)
    for name, t_us, values in status:
        _add_changes(tr, name, (t_us - offset_us) / 1000.0, values)
    tr.mav_type, tr.declared = _declared(log)
    if stats is not None:
        stats["messages"] = log.n_data
        stats["warnings"] = warnings
        stats["rates_source"] = att[2] if att is not None else None
    tracks = {tr.key: tr}
    mark_truncated(tracks, log.cut, stats)
    return tracks
