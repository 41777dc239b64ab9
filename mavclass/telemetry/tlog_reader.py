"""``.tlog`` telemetry logs -> one Track per vehicle, decoded by pymavlink.

A .tlog is a sequence of (8-byte big-endian UNIX time in µs, MAVLink packet)
records. pymavlink parses them (CRC, MAVLink 1 and 2, unknown ids become
BAD_DATA); :mod:`mavclass.telemetry.routing` (shared with the live link)
routes each message to the Track of its (system id, component id): position
(LOCAL_POSITION_NED, else GLOBAL_POSITION_INT), attitude, the declaration
and the status series.

Speed: :func:`read_tlog` first tries :mod:`mavclass.telemetry.tlog_index`,
which decodes only the non-bulk routed messages one by one and the rest in
numpy (several times pymavlink's own iteration, ``mavclass bench tlog``);
:func:`read_tlog_decoded`, the message-by-message reader, adds to
pymavlink's ``recv_msg`` one dictionary lookup on the message type and, for
routed messages, one on the vehicle and one method call that stages the
sample in the Track (checked and copied into numpy in blocks).

This module imports no other reader and nothing that dispatches to readers
(:mod:`mavclass.telemetry.logfile` imports it): no import circle.
:mod:`mavclass.telemetry.tlog` re-exports it with ``read_log`` for existing callers.
"""

from __future__ import annotations

import os

from mavclass.telemetry.errors import TelemetryFileError, mark_truncated, tlog_ends_mid_record
from mavclass.telemetry.routing import (
    BAD,
    DATA_KINDS,
    HEARTBEAT,
    KIND,
    PARAM,
    ROUTED_TYPES,
    Router,
    SystemParameters,
    declares_vehicle,
)
from mavclass.telemetry.tlog_index import read_tlog_indexed
from mavclass.telemetry.track import FILE_CAPACITY, Track

TLOG_TYPES = ROUTED_TYPES
MAX_FILE_VEHICLES = 1024
"""Vehicles (system, component ids) read from one file; more is hostile, not a flight log."""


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
    A Track is made by the first data message of an id or by the heartbeat of
    a vehicle's autopilot; heartbeat-only components that are not vehicles
    (GCS, camera, gimbal, a companion with autopilot INVALID...) get none.
    Raises :class:`TelemetryFileError` if pymavlink cannot iterate the file at all.

    A cleanly framed file is read by :mod:`mavclass.telemetry.tlog_index` (the bulk messages converted
    in numpy, the rest decoded by pymavlink; ``stats["reader"]`` "indexed"); any other by
    :func:`read_tlog_decoded` (every message decoded by pymavlink; "decoded"). The Tracks are the same.
    """
    conn = open_tlog(path)
    try:
        done = read_tlog_indexed(conn, path, capacity, stats, max_vehicles)
    except Exception:  # whatever the indexed walk trips on, pymavlink decodes the file
        done = None
    if done is None:
        return read_tlog_decoded(path, capacity, stats, max_vehicles, conn=conn)
    conn.close()
    tracks, cut = done
    mark_truncated(tracks, cut, stats)
    if stats is not None:
        stats["reader"] = "indexed"
    return tracks


def read_tlog_decoded(
    path: str | os.PathLike,
    capacity: int = FILE_CAPACITY,
    stats: dict | None = None,
    max_vehicles: int = MAX_FILE_VEHICLES,
    conn=None,
) -> dict[tuple[int, int], Track]:
    """:func:`read_tlog` with every message decoded by pymavlink's ``recv_msg`` (``conn``: a reader
    :func:`open_tlog` opened and nothing has read yet): the reader of files the indexed walk
    cannot frame, and the reference the indexed reader is tested against."""
    conn = open_tlog(path) if conn is None else conn
    source = str(path)
    tracks: dict[tuple[int, int], Track] = {}
    routers: dict[tuple[int, int], tuple[Router, Track]] = {}
    counts: dict[tuple[int, int, str], int] = {}
    last_wall: dict[tuple[int, int], float] = {}  # wall time (tlog record stamp) of the latest message
    first_wall: dict[tuple[int, int], float] = {}
    params = SystemParameters()
    kind_of = KIND.get
    recv = conn.recv_msg
    n_msgs = n_bad = 0
    ignored: set[tuple[int, int]] = set()  # (sys, comp) beyond the vehicle cap

    def new_router(key: tuple[int, int], m) -> tuple[Router, Track] | None:
        if len(tracks) >= max_vehicles:
            ignored.add(key)
            return None
        tr = Track(key=key, capacity=capacity, source=source)
        tracks[key] = tr
        first_wall[key] = m._timestamp
        params.apply(tr)
        r = routers[key] = (Router(tr), tr)
        return r

    last = None
    cut = False
    try:
        while True:
            m = recv()
            if m is None:
                cut = tlog_ends_mid_record(conn, last, source)
                break
            last = m
            n_msgs += 1
            mtype = m._type
            kind = kind_of(mtype)
            if kind is None:
                continue
            if kind == BAD:
                n_bad += 1
                continue
            h = m._header
            key = (h.srcSystem, h.srcComponent)
            r = routers.get(key)
            if kind == PARAM:
                noted = params.note(m)
                if noted is not None:
                    for k, tr in tracks.items():
                        if k[0] == noted[0]:
                            tr.set_parameter(noted[1], noted[2])
                if r is None:
                    continue
            elif r is None:
                if key in ignored or not (kind in DATA_KINDS or (kind == HEARTBEAT and declares_vehicle(m))):
                    continue
                r = new_router(key, m)
                if r is None:
                    continue
            r[0].handle(r[1], m, kind)
            ck = (key[0], key[1], mtype)
            counts[ck] = counts.get(ck, 0) + 1
            last_wall[key] = m._timestamp
    except Exception as exc:  # a parser failure mid-file: keep what was read
        if not tracks:
            raise TelemetryFileError(f"{source}: not a readable MAVLink log ({type(exc).__name__}: {exc})") from exc
        if stats is not None:
            stats["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        conn.close()
    mark_truncated(tracks, cut, stats)

    for (sysid, compid, name), n in counts.items():
        tracks[(sysid, compid)].message_counts[name] = n
    for key, tr in tracks.items():
        routers[key][0].finish(tr)
        tr.route = None
        tr.first_seen, tr.last_seen = first_wall.get(key), last_wall.get(key)
    if stats is not None:
        stats["messages"] = n_msgs
        stats["ignored_vehicles"] = len(ignored)
        stats["bad_data"] = n_bad
        stats["reader"] = "decoded"
    return tracks
