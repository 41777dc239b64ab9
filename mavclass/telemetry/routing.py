"""MAVLink message -> which Track stream or status field it feeds: one routing for the tlog reader and the live link.

Messages routed (:data:`KIND`):

- ``LOCAL_POSITION_NED`` -> the position stream (x, y, z, vx, vy, vz);
- ``GLOBAL_POSITION_INT`` -> the position stream when the vehicle sends no
  LOCAL_POSITION_NED (ground-station tlogs often stream only this one):
  north, east, down metres about the vehicle's first valid fix (WGS-84,
  :mod:`mavclass.telemetry.geo`), down from ``alt`` (mm AMSL), velocity from
  ``vx, vy, vz`` (cm/s, NED); samples at lat = lon = 0 (no fix) are skipped.
  *Files* decide per vehicle at the end (:meth:`Router.finish`): LOCAL if the
  vehicle sent any, else GLOBAL. *Live* uses GLOBAL until the first
  LOCAL_POSITION_NED arrives, then switches for good: the position stream is
  reset (the GLOBAL samples are forgotten, their drop counts kept), so one
  stream never mixes two sources and windows never straddle the switch;
  ``Track.position_source`` names the source in use;
- ``ATTITUDE`` -> the attitude stream;
- ``HEARTBEAT`` of an autopilot (``autopilot != MAV_AUTOPILOT_INVALID``, a
  vehicle MAV_TYPE) -> the declared type, status ``armed`` (base_mode bit
  128) and ``system_status``. An ArduPilot FIXED_WING heartbeat in one of
  ArduPlane's QuadPlane modes (custom_mode 17-23 QSTABILIZE..QACRO, 25
  LOITER_ALT_QLAND) sets ``Q_ENABLE`` = 1 in ``Track.parameters``: ArduPlane
  refuses those modes unless Q_ENABLE = 1, and its heartbeat says FIXED_WING
  for a quadplane by default (Q_MAV_TYPE 0), so a hovering quadplane whose
  parameters were not logged is still declared a VTOL. Another component's heartbeat (autopilot
  INVALID: a companion computer, a second "QUADROTOR" heartbeat from
  component 0 seen in real tlogs) declares nothing and makes no Track;
- ``EXTENDED_SYS_STATE.landed_state`` -> ``landed`` (1 on ground -> 1;
  2 in air, 3 taking off, 4 landing -> 0; 0 undefined: skipped);
- ``GPS_RAW_INT.fix_type`` -> ``gps_fix``;
- ``EKF_STATUS_REPORT`` (ArduPilot) / ``ESTIMATOR_STATUS`` (PX4) ->
  ``position_ok``: 1 when the flags say the horizontal position (relative
  or absolute) is valid, the filter is neither in constant-position mode nor
  uninitialised (EKF_UNINITIALIZED, ArduPilot's bit 1024) nor reporting a
  GPS glitch (ArduPilot's EKF_GPS_GLITCHING 32768, PX4's
  ESTIMATOR_GPS_GLITCH 1024: the filter is rejecting its GPS and will jump
  when it takes it back), and the velocity and position innovation test
  ratios (EKF_STATUS_REPORT's ``*_variance`` fields, ESTIMATOR_STATUS's
  ``vel_ratio`` / ``pos_horiz_ratio`` / ``pos_vert_ratio``) are all <= 1
  (above 1 the filter rejects those measurements: the DataFlash reader's
  rule for XKF4 SV/SP/SH);
- ``PARAM_VALUE`` ``Q_ENABLE`` -> ``Track.parameters`` (a quadplane), per
  system id: ground stations log the autopilot's parameters under other
  component ids.

Status messages carry no boot time of their own (GPS_RAW_INT's time_usec may
be UNIX time): they are stamped with the latest ``time_boot_ms`` the vehicle
sent (0 before any). Status from an id without a Track is ignored (it makes
no Track: only data or an autopilot heartbeat do).
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np

from mavclass.telemetry.declared import NON_VEHICLE_TYPES
from mavclass.telemetry.geo import geodetic_to_ned, valid_fix
from mavclass.telemetry.track import TRACKED_PARAMETERS, Track, position_stream

POSITION, ATTITUDE, GLOBAL, HEARTBEAT, EXT_STATE, GPS_RAW, EKF_STATUS, ESTIMATOR, PARAM, BAD = range(10)
KIND: dict[str, int] = {
    "LOCAL_POSITION_NED": POSITION, "ATTITUDE": ATTITUDE, "GLOBAL_POSITION_INT": GLOBAL,
    "HEARTBEAT": HEARTBEAT, "EXTENDED_SYS_STATE": EXT_STATE, "GPS_RAW_INT": GPS_RAW,
    "EKF_STATUS_REPORT": EKF_STATUS, "ESTIMATOR_STATUS": ESTIMATOR, "PARAM_VALUE": PARAM, "BAD_DATA": BAD,
}
"""Message type -> routing kind; any other type is not routed."""
DATA_KINDS = frozenset({POSITION, ATTITUDE, GLOBAL})
"""Kinds whose first message from an unknown id makes (or proposes) a Track."""
ROUTED_TYPES = tuple(k for k in KIND if k != "BAD_DATA")
MESSAGE_IDS = {"LOCAL_POSITION_NED": 32, "ATTITUDE": 30, "HEARTBEAT": 0, "GLOBAL_POSITION_INT": 33}

LOCAL_SOURCE = "LOCAL_POSITION_NED"
GLOBAL_SOURCE = "GLOBAL_POSITION_INT"
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_FIXED_WING = 1
ARDUPLANE_QUADPLANE_MODES = frozenset({17, 18, 19, 20, 21, 22, 23, 25})  # ArduPlane's Mode::Number, Q modes
MAV_MODE_FLAG_SAFETY_ARMED = 128
_LANDED = {1: 1.0, 2: 0.0, 3: 0.0, 4: 0.0}  # MAV_LANDED_STATE -> landed
EKF_POS_HORIZ_REL, EKF_POS_HORIZ_ABS, EKF_CONST_POS_MODE = 8, 16, 128
EKF_UNINITIALIZED, EKF_GPS_GLITCHING = 1024, 32768  # ArduPilot's EKF_STATUS_FLAGS
ESTIMATOR_GPS_GLITCH = 1024  # PX4's ESTIMATOR_STATUS_FLAGS (the same bit, another meaning)
_ARDUPILOT_BAD = EKF_CONST_POS_MODE | EKF_UNINITIALIZED | EKF_GPS_GLITCHING
_PX4_BAD = EKF_CONST_POS_MODE | ESTIMATOR_GPS_GLITCH
_RATIO_FIELDS = {False: ("velocity_variance", "pos_horiz_variance", "pos_vert_variance"),  # EKF_STATUS_REPORT
                 True: ("vel_ratio", "pos_horiz_ratio", "pos_vert_ratio")}  # ESTIMATOR_STATUS (PX4)
MAX_SYSTEMS = 256  # system ids are one byte: bounded parameter tables


def declares_vehicle(m: Any) -> bool:
    """True for the HEARTBEAT of a vehicle's autopilot: it declares the vehicle and may make its Track."""
    return m.autopilot != MAV_AUTOPILOT_INVALID and m.type not in NON_VEHICLE_TYPES


def ekf_position_ok(flags: int, px4: bool = False, ratios: tuple[float, ...] = ()) -> float:
    """1.0 when estimator flags say the horizontal position is valid and trusted and no innovation
    test ratio exceeds 1 (see the module docstring), else 0.0. ``px4``: ESTIMATOR_STATUS's bits."""
    f = int(flags)
    bad = _PX4_BAD if px4 else _ARDUPILOT_BAD
    if not (f & (EKF_POS_HORIZ_REL | EKF_POS_HORIZ_ABS)) or f & bad:
        return 0.0
    return 0.0 if any(r > 1.0 for r in ratios) else 1.0  # NaN ratios compare False: no evidence


def estimator_position_ok(m: Any, px4: bool) -> float | None:
    """:func:`ekf_position_ok` of an EKF_STATUS_REPORT (ArduPilot) or ESTIMATOR_STATUS (``px4``):
    its flags and its velocity and position innovation test ratios. None for an empty report
    (flags and every ratio 0): an autopilot that sends the message without running or filling
    that estimator has not reported, which is not a report of failure (a running estimator
    always sets some flag: attitude, or ArduPilot's "uninitialised")."""
    ratios = tuple(float(v) for v in (getattr(m, name, None) for name in _RATIO_FIELDS[px4]) if v is not None)
    if int(m.flags) == 0 and not any(r != 0.0 for r in ratios):  # NaN ratios count as filled
        return None
    return ekf_position_ok(m.flags, px4=px4, ratios=ratios)


def parameter_name(m: Any) -> str:
    """PARAM_VALUE.param_id as text (pymavlink gives str or bytes, null-padded)."""
    pid = m.param_id
    if isinstance(pid, (bytes, bytearray)):
        pid = bytes(pid).decode("ascii", "replace")
    return str(pid).split("\x00", 1)[0]


class SystemParameters:
    """The tracked parameters (``Track.set_parameter``) seen per system id, whatever component sent them."""

    def __init__(self) -> None:
        self._by_system: dict[int, dict[str, float]] = {}

    def note(self, m: Any) -> tuple[int, str, float] | None:
        """Keep a PARAM_VALUE of a tracked name; returns (system id, name, value) or None."""
        name = parameter_name(m)
        if name not in TRACKED_PARAMETERS:
            return None
        value = float(m.param_value)
        if not np.isfinite(value):
            return None
        sysid = int(m._header.srcSystem)
        table = self._by_system.get(sysid)
        if table is None:
            if len(self._by_system) >= MAX_SYSTEMS:
                return None
            table = self._by_system[sysid] = {}
        table[name] = value
        return sysid, name, value

    def apply(self, track: Track) -> None:
        """Give a (new) Track the parameters already seen for its system."""
        for name, value in self._by_system.get(track.key[0], {}).items():
            track.set_parameter(name, value)


class Router:
    """One vehicle's routing state: feeds its Track from MAVLink messages (kinds from :data:`KIND`).

    The router is kept as ``track.route`` and is handed the Track with each
    message rather than holding it: no reference cycle, so an evicted live
    Track (and its buffers) is freed at once, not at the next cyclic collection.
    ``live=False`` (files) buffers GLOBAL_POSITION_INT and decides the position
    source in :meth:`finish`; ``live=True`` converts each GLOBAL sample at once
    and switches to LOCAL_POSITION_NED when it arrives.
    """

    __slots__ = ("live", "boot_ms", "_pos", "_att", "_local", "_origin", "_geo", "_geo_cap", "stage")

    def __init__(self, track: Track, live: bool = False, stage: int | None = None) -> None:
        self.live = bool(live)
        self.stage = stage  # staging of a fresh position stream (live links stage fewer samples)
        self.boot_ms = 0.0  # latest time_boot_ms of the vehicle: the stamp of status messages
        self._pos = track.position.push
        self._att = track.attitude.push
        self._local = False  # a LOCAL_POSITION_NED has arrived
        self._origin: tuple[float, float, float] | None = None
        self._geo = array("d")  # files: GLOBAL rows (t, lat, lon, alt, vn, ve, vd), bounded
        self._geo_cap = 7 * int(track.capacity)
        track.route = self

    # ---- per message -------------------------------------------------------
    def handle(self, tr: Track, m: Any, kind: int) -> None:
        """Route one message of a routed kind to ``tr`` (the Track this router was made for)."""
        if kind == POSITION:
            t = m.time_boot_ms
            self.boot_ms = t
            if not self._local:
                self._use_local(tr)
            self._pos(t, m.x, m.y, m.z, m.vx, m.vy, m.vz)
        elif kind == ATTITUDE:
            t = m.time_boot_ms
            self.boot_ms = t
            self._att(t, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
        elif kind == GLOBAL:
            t = m.time_boot_ms
            self.boot_ms = t
            if not self._local:
                self._global(tr, t, m)
        elif kind == HEARTBEAT:
            if declares_vehicle(m):
                tr.set_heartbeat(m.type, m.autopilot)
                if (m.type == MAV_TYPE_FIXED_WING and m.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
                        and m.custom_mode in ARDUPLANE_QUADPLANE_MODES):
                    tr.set_parameter("Q_ENABLE", 1.0)  # only a quadplane enters a Q mode
                add = tr.status.add
                add("armed", self.boot_ms, 1.0 if m.base_mode & MAV_MODE_FLAG_SAFETY_ARMED else 0.0)
                add("system_status", self.boot_ms, m.system_status)
        elif kind == GPS_RAW:
            tr.status.add("gps_fix", self.boot_ms, m.fix_type)
        elif kind == EXT_STATE:
            landed = _LANDED.get(m.landed_state)
            if landed is not None:
                tr.status.add("landed", self.boot_ms, landed)
        elif kind in (EKF_STATUS, ESTIMATOR):
            ok = estimator_position_ok(m, px4=kind == ESTIMATOR)
            if ok is not None:  # an empty report is not a report
                tr.status.add("position_ok", self.boot_ms, ok)

    def _use_local(self, tr: Track) -> None:
        """The first LOCAL_POSITION_NED: the position source from now on (live: forget GLOBAL samples)."""
        self._local = True
        if self.live and tr.position_source == GLOBAL_SOURCE:
            old = tr.position
            old.flush()
            fresh = position_stream(tr.capacity, tr.ring)
            if self.stage is not None:
                fresh.stage = self.stage
            fresh.dropped = dict(old.dropped)
            tr.position = fresh
            self._pos = fresh.push
        self._geo = array("d")
        tr.position_source = LOCAL_SOURCE

    def _global(self, tr: Track, t: float, m: Any) -> None:
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        if not valid_fix(lat, lon):
            return
        alt = m.alt * 1e-3
        if self._origin is None:
            self._origin = (lat, lon, alt)
            tr.origin = self._origin  # lets a map put the local metres back on the globe
        if self.live:
            n, e, d = geodetic_to_ned(lat, lon, alt, self._origin)[0].tolist()
            self._pos(t, n, e, d, m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)
            tr.position_source = GLOBAL_SOURCE
        elif len(self._geo) < self._geo_cap:
            self._geo.extend((t, lat, lon, alt, m.vx * 0.01, m.vy * 0.01, m.vz * 0.01))

    # ---- end of a file -------------------------------------------------------
    def finish(self, tr: Track) -> None:
        """Files: with no LOCAL_POSITION_NED, the buffered GLOBAL_POSITION_INT samples become the position stream."""
        tr.position.flush()
        tr.attitude.flush()
        if self._local or not self._geo or self._origin is None:
            return
        rows = np.frombuffer(self._geo, dtype=np.float64).reshape(-1, 7)
        ned = geodetic_to_ned(rows[:, 1], rows[:, 2], rows[:, 3], self._origin)
        tr.position.extend(rows[:, 0], np.concatenate([ned, rows[:, 4:7]], axis=1))
        tr.position_source = GLOBAL_SOURCE
        tr.origin = self._origin  # the frame of these metres: a map (label --geojson) puts them back
        self._geo = array("d")
