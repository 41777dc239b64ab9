"""``.tlog`` telemetry logs -> one Track per vehicle, decoded by pymavlink.

A .tlog is a sequence of (8-byte big-endian UNIX time in µs, MAVLink packet)
records. pymavlink parses them (CRC, MAVLink 1 and 2, unknown ids become
BAD_DATA); this module only routes HEARTBEAT, LOCAL_POSITION_NED and ATTITUDE
to the Track of their (system id, component id).

Speed: the per-message work beyond pymavlink's own ``recv_msg`` is one
dictionary lookup on the message type and, for the two data messages, one
tuple staged in the Track (checked and copied into numpy in blocks). Reading
stays close to the rate of pymavlink iterating alone (``mavclass bench tlog``).
"""

from __future__ import annotations

import os
from pathlib import Path

from .track import FILE_CAPACITY, Track

TLOG_TYPES = ("HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE")
_POS, _ATT, _HB, _BAD = 0, 1, 2, 3
_KIND = {"LOCAL_POSITION_NED": _POS, "ATTITUDE": _ATT, "HEARTBEAT": _HB, "BAD_DATA": _BAD}


# MAV_TYPEs of components that are not vehicles: GCS, antenna tracker, onboard controller, gimbal,
# ADS-B, camera, charging station, FLARM, servo, OpenDroneID, battery, parachute, log, OSD, IMU, GPS,
# winch, illuminator, gripper.
NON_VEHICLE_TYPES = frozenset({5, 6, 18, 26, 27, 30, 31, 32, 33, 34, 36, 37, 38, 39, 40, 41, 42, 44, 48})
MAX_FILE_VEHICLES = 1024
"""Vehicles (system, component ids) read from one file; more is hostile, not a flight log."""


class TelemetryFileError(ValueError):
    """A log that cannot be read as telemetry; the message names the file and the reason."""


def open_tlog(path: str | os.PathLike):
    """A pymavlink reader over a .tlog (or raw MAVLink) file, read-only."""
    from pymavlink import mavutil

    p = str(path)
    if not os.path.isfile(p):
        raise TelemetryFileError(f"{p}: no such file")
    try:
        return mavutil.mavlogfile(p, robust_parsing=True)
    except Exception as exc:  # pymavlink raises many kinds on odd input
        raise TelemetryFileError(f"{p}: cannot open as a MAVLink log ({exc})") from exc


def _ignore(*_: object) -> None:
    """Stream stand-in for vehicles beyond the cap."""


def read_tlog(
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
    max_vehicles: int = MAX_FILE_VEHICLES,
) -> dict[tuple[int, int], Track]:
    """Read a .tlog into Tracks keyed (system id, component id).

    Bad packets (CRC errors, unknown ids, garbage between records) are skipped
    and counted in ``stats["bad_data"]`` if a dict is passed; ``stats`` also
    receives ``messages`` (all messages pymavlink returned) and
    ``ignored_vehicles`` (ids beyond ``max_vehicles``, whose packets are skipped).
    Heartbeat-only components that are not vehicles (GCS, camera, gimbal...)
    get no Track. Raises
    :class:`TelemetryFileError` if pymavlink cannot iterate the file at all.
    """
    conn = open_tlog(path)
    source = str(path)
    tracks: dict[tuple[int, int], Track] = {}
    streams: dict[tuple[int, int, int], object] = {}  # (sys, comp, kind) -> Stream.push
    counts: dict[tuple[int, int, int], int] = {}
    last_wall: dict[tuple[int, int], float] = {}  # wall time (tlog record stamp) of the latest message
    first_wall: dict[tuple[int, int], float] = {}
    heartbeat: dict[tuple[int, int], tuple[int, int]] = {}
    kind_of = _KIND.get
    recv = conn.recv_msg
    n_msgs = n_bad = 0

    ignored: set[tuple[int, int]] = set()  # (sys, comp) beyond the vehicle cap

    def new_track(key: tuple[int, int], m) -> None:
        if len(tracks) >= max_vehicles:
            ignored.add(key)
            streams[(key[0], key[1], _POS)] = streams[(key[0], key[1], _ATT)] = _ignore
            return
        tr = Track(key=key, capacity=capacity, source=source)
        tracks[key] = tr
        first_wall[key] = m._timestamp
        streams[(key[0], key[1], _POS)] = tr.position.push
        streams[(key[0], key[1], _ATT)] = tr.attitude.push

    try:
        while True:
            m = recv()
            if m is None:
                break
            n_msgs += 1
            kind = kind_of(m._type)
            if kind is None:
                continue
            if kind == _BAD:
                n_bad += 1
                continue
            h = m._header
            sk = (h.srcSystem, h.srcComponent, kind)
            if kind == _POS:
                push = streams.get(sk)
                if push is None:
                    new_track((sk[0], sk[1]), m)
                    push = streams[sk]
                push(m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz)
            elif kind == _ATT:
                push = streams.get(sk)
                if push is None:
                    new_track((sk[0], sk[1]), m)
                    push = streams[sk]
                push(m.time_boot_ms, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
            else:
                key = (sk[0], sk[1])
                if key not in tracks:
                    if m.type in NON_VEHICLE_TYPES or key in ignored:
                        continue  # a ground station, camera, gimbal...: not a vehicle
                    new_track(key, m)
                    if key in ignored:
                        continue
                heartbeat[key] = (m.type, m.autopilot)
            counts[sk] = counts.get(sk, 0) + 1
            last_wall[(sk[0], sk[1])] = m._timestamp
    except Exception as exc:  # a parser failure mid-file: keep what was read
        if not tracks:
            raise TelemetryFileError(f"{source}: not a readable MAVLink log ({type(exc).__name__}: {exc})") from exc
        if stats is not None:
            stats["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        conn.close()

    names = {_POS: "LOCAL_POSITION_NED", _ATT: "ATTITUDE", _HB: "HEARTBEAT"}
    for (sysid, compid, kind), n in counts.items():
        if (sysid, compid) in tracks:
            tracks[(sysid, compid)].message_counts[names[kind]] = n
    for key, tr in tracks.items():
        tr.position.flush()
        tr.attitude.flush()
        if key in heartbeat:
            tr.set_heartbeat(*heartbeat[key])
        tr.first_seen, tr.last_seen = first_wall.get(key), last_wall.get(key)
    if stats is not None:
        stats["messages"] = n_msgs
        stats["ignored_vehicles"] = len(ignored)
        stats["bad_data"] = n_bad
    return tracks


_DATAFLASH_HEAD = b"\xa3\x95"
_SIGNATURES = {
    b"\x89PNG": "a PNG image", b"\xff\xd8\xff": "a JPEG image", b"PK\x03\x04": "a zip archive",
    b"%PDF": "a PDF document", b"\x1f\x8b": "a gzip archive", b"ULog": "a PX4 ULog (not supported)",
}


def sniff_log(path: str | os.PathLike, probe: int = 4096) -> str:
    """What a file holds, from its first bytes: "tlog", "dataflash", "dataflash-text" or "empty".

    Raises :class:`TelemetryFileError` with the reason for anything else.
    """
    p = str(path)
    if not os.path.isfile(p):
        raise TelemetryFileError(f"{p}: " + ("not a regular file" if os.path.exists(p) else "no such file"))
    try:
        with open(p, "rb") as f:
            head = f.read(probe)
    except OSError as exc:  # permissions, I/O errors
        raise TelemetryFileError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if not head:
        return "empty"
    for sig, what in _SIGNATURES.items():
        if head.startswith(sig):
            raise TelemetryFileError(f"{p}: this is {what}, not a MAVLink telemetry or DataFlash log")
    if head.startswith(_DATAFLASH_HEAD):
        return "dataflash"
    if head.startswith(b"FMT,") or head.lstrip().startswith(b"FMT,"):
        return "dataflash-text"
    if len(head) >= 9 and head[8] in (0xFE, 0xFD):
        return "tlog"
    suffix = Path(p).suffix.lower()
    if suffix == ".bin" and _DATAFLASH_HEAD in head:
        return "dataflash"
    if suffix in (".tlog", ".mavlink", ".raw") and (b"\xfe" in head or b"\xfd" in head):
        return "tlog"  # starts mid-record: pymavlink resynchronises
    raise TelemetryFileError(f"{p}: neither a .tlog (timestamped MAVLink packets) nor a DataFlash .bin log")


def read_log(path: str | os.PathLike, capacity: int = FILE_CAPACITY, stats: dict | None = None) -> dict[tuple[int, int], Track]:
    """Read any supported log (.tlog, DataFlash .bin / text .log) into Tracks, chosen by content.

    Raises :class:`TelemetryFileError` (a one-line reason naming the file) for
    empty, unreadable or wrong-format files and for logs with no telemetry.
    """
    kind = sniff_log(path)
    if kind == "empty":
        raise TelemetryFileError(f"{path}: empty file")
    if kind == "tlog":
        tracks = read_tlog(path, capacity=capacity, stats=stats)
    else:
        from .dataflash import read_dataflash

        tracks = read_dataflash(path, capacity=capacity, stats=stats)
    if not any(len(t.position) or len(t.attitude) for t in tracks.values()):
        what = "HEARTBEAT/LOCAL_POSITION_NED/ATTITUDE" if kind == "tlog" else "ATT/EKF1/NKF1/XKF1"
        raise TelemetryFileError(f"{path}: no usable telemetry ({what}) in this {kind} log")
    return tracks
