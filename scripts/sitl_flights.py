#!/usr/bin/env python
"""Fly the real ArduPilot firmware in SITL and collect its logs: .tlog + DataFlash .bin per flight
with a truth.csv, to check the classifier on real autopilot output.

    python scripts/sitl_flights.py --out /tmp/sitl --vehicles quad:4,heli:4,plane:2,quadplane:2 \\
        --seed 1 --wind 0-10 --jobs 2 --speedup 8
    mavclass label /tmp/sitl --truth /tmp/sitl/truth.csv

The binaries are ArduPilot's SITL builds in the shared folder beside the repository
(``../shared/sitl``, see its README; ``--sitl`` or ``MAVCLASS_SITL`` point elsewhere). Nothing
from them is copied into the repository. Vehicles: ``quad`` and ``hexa`` (ArduCopter), ``heli``
(ArduCopter TradHeli), ``plane`` and ``quadplane`` (ArduPlane), each with the autotest's
parameter files plus a generated ``extra.parm``.

Each flight is drawn from ``--seed`` (``numpy.random.default_rng([seed, flight number])``, so a
flight does not depend on ``--jobs`` or on the other flights; the draws are printed): wind speed
(``--wind``, uniform) and direction, turbulence ``SIM_WIND_TURB`` 0-2 on half the flights, a home
heading, the ATTITUDE and LOCAL_POSITION_NED rate (``--rates``, MAV_CMD_SET_MESSAGE_INTERVAL),
sensor noise (``SIM_ACC_RND`` 0-0.8 m/s/s and ``SIM_GYR_RND`` 0-0.8 deg/s, which SITL adds while
the motors run, and on a third of the flights a sinusoidal vibration ``SIM_VIB_FREQ_X/Y/Z``
30-150 Hz in place of the random noise; ``--no-noise`` turns all of it off) and a mission
(MISSION_ITEM_INT, item 0 home): a takeoff (copter NAV_TAKEOFF 10-30 m; plane NAV_TAKEOFF pitch
12 to 40-80 m; quadplane NAV_VTOL_TAKEOFF 20-50 m), DO_CHANGE_SPEED (copters 3-12 m/s, planes
12-22 m/s airspeed, raised to wind + 6 m/s so a plane can make way upwind), 4-8 waypoints on
legs of 100-400 m with random turns, for copters and helicopters 2-4 yaw stops (a NAV_LOITER_TIME
of 3-6 s to come to rest, then a CONDITION_YAW to an absolute heading or a relative turn of
60-300 deg either way, run during a second NAV_LOITER_TIME: the heading changes while hovering),
one LOITER_TIME or LOITER_TURNS, and the way home: RTL (copter), waypoints 650 m and 400 m
downwind then NAV_LAND at home into the wind (plane), a waypoint 120 m downwind then NAV_VTOL_LAND
at home (quadplane). The legs are scaled and the loiter sized so the mission lasts about
``--minutes`` of simulated time (an estimate, within ~15 % in the flights measured; where slow
copters cannot fit four legs of 100 m and two yaw stops in it, the mission runs longer; truth.csv
records the measured length). Planes, quadplanes and 40 % of the
copters stay armed on the ground, parked, for 20-90 s of simulated time before AUTO (the
helicopter's 20-s rotor run-up is armed ground time too).

The script flies as a ground station does: GCS heartbeats once a second of simulated time,
REQUEST_DATA_STREAM (all, 10 Hz) and SET_MESSAGE_INTERVAL, waits for the EKF to use GPS, uploads
the mission, RC override with sticks centred and throttle low, LOITER (copter) or MANUAL (plane),
arms (helicopter: RC8 motor interlock to 2000 and the run-up), AUTO (copters: throttle then to
mid-stick, as Copter 4.0 starts an AUTO takeoff from the ground only once the throttle is above
zero), then waits for the vehicle to disarm at the end of the mission. If it has landed and does
not disarm by itself (a helicopter with its interlock engaged, which is every helicopter here; a
plane whose landing never completes) the script disarms it as a pilot would (helicopter:
interlock off first); truth.csv says which (``ending``: auto-disarm, gcs-disarm, no-takeoff).
Every SITL runs in its own temporary folder (under ``$MAVCLASS_SITL_RUNS`` if set) with its own
``-I N`` (TCP 5760 + 10 N, chosen free and held by a lock file, so several runs of this script
can share a machine) and is stopped by its PID in a ``finally``; every wait has a simulated-time
and a wall-clock limit (a flight's whole budget: ``wall_budget``). A flight that fails (no GPS,
no arming, timeout, SITL died) is reported and skipped; its run folder (with SITL's console
output) is kept.

Outputs in ``--out``: ``sitl-<vehicle>-<NNN>.tlog`` (every MAVLink packet the vehicle sent plus
the ground station's own, each record stamped from the vehicle's clock: the latest
``time_boot_ms`` seen, put on the UNIX time line by SYSTEM_TIME's GPS ``time_unix_usec``, else
on 2024-01-01 + boot time, so the spacing is simulated real time, not compressed by the speedup),
``sitl-<vehicle>-<NNN>.bin`` (the flight's DataFlash log, logged while armed) and ``truth.csv``
(one row per file: file, class, flight, vehicle, wind_speed, wind_dir, turbulence, rate_hz,
ground_armed_s, minutes, heading_spread_deg, seed, then what was drawn and measured; see
TRUTH_COLUMNS). ``flight`` is ``yes`` if the vehicle rose more than 5 m above home;
``ground_armed_s`` is the drawn parked time, ``ground_armed_measured_s`` the measured armed time
on the ground (run-up, parking and after touchdown); ``minutes`` is measured, AUTO to disarm
(``armed_minutes``: arm to disarm); ``heading_spread_deg`` is the largest heading range within
one stretch of slow (< 1 m/s) airborne flight, i.e. how far the vehicle turned while hovering.

SITL also sends SIMSTATE over MAVLink and logs SIM in the DataFlash log: the simulator's true
state, which no real vehicle sends. They are left in the logs as they come; mavclass's readers
ignore them (they route only the message types they know).

Time cost (measured on this 2-core machine, shared with other work at a load of about 4): one
4-minute quad flight at ``--speedup 8`` takes 52-54 s of wall time (SITL reaches about 5.5x, not
8x, on busy cores; the ~5 min simulated are boot and the GPS wait ~40 s, the mission, and ~20 s
after the disarm while the DataFlash log is written out). Two at once (``--jobs 2``) took 75 s for
both; the six flights ``quad:2,heli:2,plane:1,quadplane:1`` took 205 s (48-82 s each). Planes
and quadplanes add their 20-90 s of parked time at the speedup. ``--tiny`` (takeoff, one 50-m
leg, home) flies a quad in about 10 s at ``--speedup 25`` (the test's smoke flight).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import math
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import click
import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

DEFAULT_SITL = Path(__file__).resolve().parents[2] / "shared" / "sitl"
HOME = (-35.363261, 149.165230, 584.0)  # ArduPilot's SITL field (CMAC), lat, lon, alt AMSL
EPOCH_US = 1_704_067_200_000_000  # 2024-01-01T00:00:00Z: the stamp base when no GPS time is seen
EARTH_R = 6378137.0
TRUTH_COLUMNS = [
    "file", "class", "flight", "vehicle", "wind_speed", "wind_dir", "turbulence", "rate_hz",
    "ground_armed_s", "minutes", "heading_spread_deg", "seed",
    # drawn
    "index", "home_heading", "minutes_target", "speed", "takeoff_alt", "waypoints", "yaw_stops",
    "loiter", "acc_rnd", "gyr_rnd", "vib_freq",
    # measured
    "armed_minutes", "ground_armed_measured_s", "rate_measured_hz", "alt_max_m", "speed_max_m_s",
    "land_dist_m", "ending", "sim_s", "wall_s", "speedup_achieved",
]
COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "LOITER": 5, "RTL": 6, "LAND": 9}
PLANE_MODES = {"MANUAL": 0, "AUTO": 10, "RTL": 11, "QLOITER": 19}
RC_IGNORE = 65535


@dataclass(frozen=True)
class Vehicle:
    """One SITL vehicle: binary, --model, parameter files, class in truth.csv, mission kind."""

    name: str
    binary: str
    model: str
    params: tuple[str, ...]
    cls: str
    kind: str  # copter | heli | plane | quadplane


VEHICLES = {
    "quad": Vehicle("quad", "arducopter", "quad", ("copter.parm",), "quadcopter", "copter"),
    "hexa": Vehicle("hexa", "arducopter", "hexa", ("copter.parm", "copter-hexa.parm"),
                    "quadcopter", "copter"),
    "heli": Vehicle("heli", "arducopter-heli", "heli", ("copter-heli.parm",), "helicopter", "heli"),
    "plane": Vehicle("plane", "arduplane", "plane", ("plane.parm",), "fixed-wing", "plane"),
    "quadplane": Vehicle("quadplane", "arduplane", "quadplane", ("quadplane.parm",), "vtol",
                         "quadplane"),
}


@dataclass
class MissionItem:
    """One MISSION_ITEM_INT: command, params 1-4, position (deg, m above home by default)."""

    command: int
    p1: float = 0.0
    p2: float = 0.0
    p3: float = 0.0
    p4: float = 0.0
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT  # ArduPilot 4.0 takes the non-_INT frames


@dataclass
class FlightPlan:
    """Everything drawn for one flight: conditions, parameters and mission."""

    name: str
    index: int
    seed: int
    vehicle: str
    wind_speed: float
    wind_dir: float
    turbulence: float
    home_heading: float
    rate_hz: float
    ground_armed_s: float
    minutes_target: float
    speed: float
    takeoff_alt: float
    acc_rnd: float
    gyr_rnd: float
    vib_freq: float
    items: list[MissionItem] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    expected_s: float = 0.0  # estimated AUTO-to-disarm time
    waypoints: int = 0
    yaw_stops: int = 0
    loiter: str = ""

    @property
    def kind(self) -> str:
        return VEHICLES[self.vehicle].kind

    def describe(self) -> str:
        """One line of what was drawn."""
        noise = f"acc {self.acc_rnd:.2f} gyr {self.gyr_rnd:.2f}" + (
            f" vib {self.vib_freq:.0f} Hz" if self.vib_freq else "")
        return (f"{self.name}: wind {self.wind_speed:.1f} m/s from {self.wind_dir:.0f} deg, turb "
                f"{self.turbulence:.1f}, heading {self.home_heading:.0f}, "
                f"rate {self.rate_hz:.1f} Hz, "
                f"parked {self.ground_armed_s:.0f} s, {self.minutes_target:.1f} min target "
                f"(est {self.expected_s / 60:.1f}), speed {self.speed:.1f} m/s, takeoff "
                f"{self.takeoff_alt:.0f} m, {self.waypoints} WPs, {self.yaw_stops} yaw stops, "
                f"{self.loiter}, {noise}")


class FlightError(Exception):
    """A flight that could not be flown (reported and skipped)."""


class WaitTimeout(FlightError):
    """What was waited for did not happen in time (callers may try again)."""


# --------------------------------------------------------------------------- drawing missions


def offset(north: float, east: float) -> tuple[float, float]:
    """Latitude, longitude of a point ``north``, ``east`` metres from HOME (flat earth)."""
    lat = HOME[0] + math.degrees(north / EARTH_R)
    lon = HOME[1] + math.degrees(east / (EARTH_R * math.cos(math.radians(HOME[0]))))
    return lat, lon


def _polar(bearing_deg: float, dist: float) -> np.ndarray:
    b = math.radians(bearing_deg)
    return np.array([dist * math.cos(b), dist * math.sin(b)])


def _route(lengths: np.ndarray, turns: np.ndarray, bearing0: float) -> list[np.ndarray]:
    """Waypoints (north, east) of legs ``lengths`` turning by ``turns`` deg; legs that would
    go on beyond 600 m from home are steered back towards it."""
    pos, bearing, points = np.zeros(2), bearing0, []
    for length, turn in zip(lengths, turns, strict=True):
        bearing += turn
        if np.hypot(*pos) > 600.0:
            bearing = math.degrees(math.atan2(-pos[1], -pos[0])) + turn / 4.0
        pos = pos + _polar(bearing, float(length))
        points.append(pos)
    return points


def _turn_time(kind: str, radius: float, speed: float, vg: float) -> float:
    """Seconds for one loiter turn (copter: AC_Circle's speed limits; plane: ground speed)."""
    if kind in ("copter", "heli"):
        v = min(speed, math.sqrt(0.5 * 1.0 * radius), radius * math.radians(20.0))
        return 2 * math.pi * radius / max(v, 0.5) + 5.0
    return 2 * math.pi * radius / vg


def _route_time(kind: str, points: list[np.ndarray], speed: float, vg: float, climb: float,
                rtl_alt: float) -> float:
    """Estimated seconds from AUTO to disarm for a route without its loiter item."""
    legs = [float(np.hypot(*points[0]))]
    legs += [float(np.hypot(*(b - a))) for a, b in zip(points, points[1:], strict=False)]
    home = float(np.hypot(*points[-1]))
    if kind in ("copter", "heli"):
        t = climb / 2.5 + 5.0
        t += sum(L / speed + 0.5 * speed + 1.0 for L in legs)
        t += home / speed + speed + max(rtl_alt - climb, 0) / 2.5 + 5.0
        t += max(rtl_alt - 10.0, 0.0) / 1.5 + 10.0 / 0.5 + 6.0
        return t
    if kind == "plane":
        t = 15.0 + climb / 3.0 + sum(L / vg + 4.0 for L in legs)
        return t + (home + 650.0) / vg + 45.0  # approach legs, flare and roll, LAND_DISARMDELAY
    t = climb / 2.5 + 20.0 + sum(L / vg + 4.0 for L in legs)  # VTOL climb and transition
    # home to the approach point, NAV_VTOL_LAND's slowing hover approach (~2.5 m/s), descent
    return t + (home + 120.0) / vg + 120.0 / 2.5 + 40.0 / 1.5 + 6.0 / 0.5 + 8.0


def draw_flight(vehicle: str, index: int, seed: int, wind: tuple[float, float] = (0.0, 10.0),
                rates: tuple[float, float] = (4.0, 25.0), minutes: tuple[float, float] = (3.0, 5.0),
                tiny: bool = False, noise: bool = True) -> FlightPlan:
    """Draw flight ``index`` (conditions, parameters, mission) from ``seed``; ``tiny``: a takeoff,
    one short leg and home, no parking (the smoke test)."""
    if vehicle not in VEHICLES:
        raise ValueError(f"unknown vehicle {vehicle!r} (one of {', '.join(VEHICLES)})")
    kind = VEHICLES[vehicle].kind
    rng = np.random.default_rng([seed, index])
    wind_speed = float(rng.uniform(*wind))
    wind_dir = float(rng.uniform(0.0, 360.0))
    turbulence = float(rng.uniform(0.0, 2.0)) if rng.random() < 0.5 else 0.0
    heading = float(rng.uniform(0.0, 360.0))
    rate = round(float(rng.uniform(*rates)), 1)
    target = float(rng.uniform(*minutes)) * 60.0
    acc_rnd, gyr_rnd = (float(x) for x in rng.uniform(0.0, 0.8, 2))
    vib = float(rng.uniform(30.0, 150.0)) if rng.random() < 1 / 3 else 0.0
    if not noise:
        acc_rnd = gyr_rnd = vib = 0.0
    parks = kind in ("plane", "quadplane") or rng.random() < 0.4
    ground = float(rng.uniform(20.0, 90.0)) if parks else 0.0
    copter = kind in ("copter", "heli")
    if copter:
        speed = float(rng.uniform(3.0, 12.0))
        climb = float(rng.uniform(10.0, 30.0))
    else:
        speed = max(float(rng.uniform(12.0, 22.0)), min(22.0, wind_speed + 6.0))
        climb = float(rng.uniform(40.0, 80.0) if kind == "plane" else rng.uniform(20.0, 50.0))
    speed, climb = round(speed, 2), round(climb, 1)
    vg = max(speed - 0.6 * wind_speed, 6.0)  # mean ground speed over legs in all directions
    rtl_alt = round(float(rng.uniform(15.0, 30.0)), 1)
    n = int(rng.integers(4, 9))
    lengths = rng.uniform(100.0, 400.0, n)
    turns = rng.uniform(-150.0, 150.0, n)
    bearing0 = float(rng.uniform(0.0, 360.0))
    wp_alt = np.round(rng.uniform(max(10.0, climb - 10.0), climb + 20.0, n) if copter else
                      rng.uniform(40.0, 120.0, n), 1)
    order = [int(i) for i in rng.permutation(8)]  # the waypoints that get a yaw stop, in turn
    yaw_draws: list[tuple[float, float, float, float, float, float]] = []
    for _ in range(int(rng.integers(2, 5)) if copter else 0):
        relative = rng.random() < 0.5
        angle = round(float(rng.uniform(60.0, 300.0) if relative else rng.uniform(0.0, 360.0)), 1)
        direction = float(rng.choice([-1.0, 1.0])) if relative else 0.0
        rate_dps = round(float(rng.uniform(20.0, 60.0)), 1)
        hold = round((angle if relative else 180.0) / rate_dps + float(rng.uniform(2.0, 4.0)), 1)
        stop = round(float(rng.uniform(3.0, 6.0)), 1)
        yaw_draws.append((angle, rate_dps, direction, float(relative), hold, stop))
    loiter_turns = rng.random() < 0.5
    loiter_at = int(rng.integers(1, n))
    radius = round(float(rng.uniform(15.0, 50.0) if copter else rng.uniform(70.0, 150.0)), 1)
    ccw = rng.random() < 0.5
    fill_share = float(rng.uniform(0.1, 0.25))

    if tiny:
        n, yaw_draws, ground = 1, [], 0.0
        climb = 10.0 if copter else climb
        speed = 5.0 if copter else speed
        rtl_alt = 15.0
        lengths, turns, wp_alt = np.array([50.0 if copter else 300.0]), np.zeros(1), \
            np.array([climb])

    def layout(m: int, scale: float) -> tuple[list[np.ndarray], list[int], float]:
        """The first ``m`` legs scaled by ``scale``: waypoints, yaw stops, estimated seconds."""
        legs = lengths[:m] if tiny else np.clip(lengths[:m] * scale, 100.0, 400.0)
        pts = _route(legs, turns[:m], bearing0)
        stops = sorted([i for i in order if i < m][:len(yaw_draws)])
        holds = sum(d[4] + d[5] + speed for d in yaw_draws[:len(stops)])
        return pts, stops, _route_time(kind, pts, speed, vg, climb, rtl_alt) + holds

    fill = 0.0
    if tiny:
        points, stops, est = layout(1, 1.0)
    else:
        want = target * (1.0 - fill_share)
        while n > 4 and layout(n, 0.1)[2] > want:  # too long even on 100-m legs: fewer legs,
            n -= 1
        while len(yaw_draws) > 2 and layout(n, 0.1)[2] > want:  # then fewer yaw stops
            yaw_draws = yaw_draws[:-1]
        lo, hi = 0.1, 10.0
        for _ in range(30):  # the route time grows with the scale
            mid = math.sqrt(lo * hi)
            if layout(n, mid)[2] > want:
                hi = mid
            else:
                lo = mid
        points, stops, est = layout(n, lo)
        fill = max(10.0, target - est)
        loiter_at = min(loiter_at, n - 1)

    items = [MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, lat=HOME[0], lon=HOME[1], alt=HOME[2],
                         frame=mavlink.MAV_FRAME_GLOBAL)]
    if kind == "quadplane":
        items.append(MissionItem(mavlink.MAV_CMD_NAV_VTOL_TAKEOFF, alt=climb))
    else:
        items.append(MissionItem(mavlink.MAV_CMD_NAV_TAKEOFF, p1=0.0 if copter else 12.0,
                                 alt=climb))
    items.append(MissionItem(mavlink.MAV_CMD_DO_CHANGE_SPEED, p1=1.0 if copter else 0.0, p2=speed,
                             p3=-1.0))
    loiter = "none"
    for i, (pt, alt) in enumerate(zip(points, wp_alt[:n], strict=True)):
        lat, lon = offset(*pt)
        items.append(MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=float(alt)))
        if i in stops:
            angle, rate_dps, direction, relative, hold, stop = yaw_draws[stops.index(i)]
            # stop first: a CONDITION_YAW runs once the nav command before it is done
            items.append(MissionItem(mavlink.MAV_CMD_NAV_LOITER_TIME, p1=stop, lat=lat, lon=lon,
                                     alt=float(alt)))
            items.append(MissionItem(mavlink.MAV_CMD_CONDITION_YAW, p1=angle, p2=rate_dps,
                                     p3=direction, p4=relative))
            items.append(MissionItem(mavlink.MAV_CMD_NAV_LOITER_TIME, p1=hold, lat=lat, lon=lon,
                                     alt=float(alt)))
        if i == loiter_at and fill > 0:
            signed = -radius if (ccw and not copter) else radius
            one = _turn_time(kind, radius, speed, vg)
            if loiter_turns and fill > 0.75 * one:
                turns_n = max(1, round(fill / one))
                fill = turns_n * one
                items.append(MissionItem(mavlink.MAV_CMD_NAV_LOITER_TURNS, p1=turns_n, p3=signed,
                                         lat=lat, lon=lon, alt=float(alt)))
                loiter = f"LOITER_TURNS {turns_n} r {radius:.0f} m"
            else:
                fill = float(round(fill))
                items.append(MissionItem(mavlink.MAV_CMD_NAV_LOITER_TIME, p1=fill, p3=signed,
                                         lat=lat, lon=lon, alt=float(alt)))
                loiter = f"LOITER_TIME {fill:.0f} s" + (f" r {radius:.0f} m" if not copter else "")
    downwind = wind_dir + 180.0  # SIM_WIND_DIR is where the wind comes from
    if copter:
        items.append(MissionItem(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    elif kind == "plane":
        for dist, alt in ((650.0, 45.0), (400.0, 30.0)):
            lat, lon = offset(*_polar(downwind, dist))
            items.append(MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=alt))
        items.append(MissionItem(mavlink.MAV_CMD_NAV_LAND, lat=HOME[0], lon=HOME[1], alt=0.0))
    else:
        lat, lon = offset(*_polar(downwind, 120.0))
        items.append(MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, lat=lat, lon=lon, alt=40.0))
        items.append(MissionItem(mavlink.MAV_CMD_NAV_VTOL_LAND, lat=HOME[0], lon=HOME[1], alt=0.0))

    params: dict[str, float] = {
        "LOG_DISARMED": 0, "LOG_BACKEND_TYPE": 1,
        "SIM_WIND_SPD": round(wind_speed, 2), "SIM_WIND_DIR": round(wind_dir, 1),
        "SIM_WIND_TURB": round(turbulence, 2),
        "SIM_ACC_RND": round(acc_rnd, 3), "SIM_GYR_RND": round(gyr_rnd, 3),
        "SIM_VIB_FREQ_X": round(vib, 1), "SIM_VIB_FREQ_Y": round(vib * 1.07, 1),
        "SIM_VIB_FREQ_Z": round(vib * 0.93, 1),
    }
    if copter:
        params.update({"WPNAV_SPEED": round(speed * 100), "RTL_ALT": round(rtl_alt * 100),
                       "DISARM_DELAY": 0 if ground else 10})
        if kind == "heli":
            params["RC8_OPTION"] = 32  # motor interlock on RC8
    name = f"sitl-{vehicle}-{index:03d}"
    return FlightPlan(name=name, index=index, seed=seed, vehicle=vehicle,
                      wind_speed=round(wind_speed, 2), wind_dir=round(wind_dir, 1),
                      turbulence=round(turbulence, 2), home_heading=round(heading, 1),
                      rate_hz=rate, ground_armed_s=round(ground, 1),
                      minutes_target=round(target / 60.0, 2), speed=round(speed, 2),
                      takeoff_alt=round(climb, 1), acc_rnd=round(acc_rnd, 3),
                      gyr_rnd=round(gyr_rnd, 3), vib_freq=round(vib, 1), items=items,
                      params=params, expected_s=round(float(est + fill), 1), waypoints=n,
                      yaw_stops=len(stops), loiter=loiter)


def draw_flights(vehicles: list[tuple[str, int]], seed: int, **kwargs) -> list[FlightPlan]:
    """Draw every flight of ``vehicles`` ([(name, count)], numbered in that order)."""
    plans, index = [], 0
    for vehicle, count in vehicles:
        for _ in range(count):
            plans.append(draw_flight(vehicle, index, seed, **kwargs))
            index += 1
    return plans


# --------------------------------------------------------------------------- the ground station


class Gcs:
    """A ground station on SITL's TCP port: records every packet with the vehicle's clock, keeps
    the heartbeat and RC override going, and tracks what the flight needs to know."""

    def __init__(self, port: int, proc: subprocess.Popen, deadline: float) -> None:
        self.proc, self.deadline = proc, deadline
        self.sock = self._connect(port)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.records: list[tuple[int, bytes]] = []  # (vehicle ms, packet)
        self.clock_ms = 0
        self.unix_offsets: list[int] = []
        self.heartbeat = None
        self.armed = False
        self.custom_mode = -1
        self.rel_alt = 0.0
        self.alt_max = 0.0
        self.texts: list[str] = []
        self.acks: dict[int, int] = {}
        self.mission_requests: list[int] = []
        self.mission_ack: int | None = None
        self.mission_current = -1
        self.rc = [RC_IGNORE] * 8
        self.hb_ms = -10_000
        self.hb_wall = 0.0
        self.last_data = time.monotonic()
        self.lpn: list[tuple[int, float, float, float, float, float]] = []  # t, x, y, z, vx, vy
        self.att: list[tuple[int, float]] = []
        self.gpi: list[tuple[int, float, float]] = []  # t, lat, lon (deg)
        self.armed_series: list[tuple[int, bool]] = []

    def _connect(self, port: int) -> socket.socket:
        end = min(self.deadline, time.monotonic() + 30.0)
        while True:
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
                sock.settimeout(0.05)
                return sock
            except OSError as exc:
                if self.proc.poll() is not None:
                    raise FlightError(f"SITL exited with code {self.proc.returncode}") from exc
                if time.monotonic() > end:
                    raise FlightError(f"cannot connect to SITL on TCP {port}") from exc
                time.sleep(0.1)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()

    # -- receiving

    def pump(self) -> None:
        """Read what has arrived (up to 50 ms), handle it, keep the heartbeat going."""
        try:
            data = self.sock.recv(1 << 16)
        except TimeoutError:
            data = None
        except OSError as exc:
            raise FlightError(f"link to SITL lost ({exc})") from exc
        now = time.monotonic()
        if data == b"":
            raise FlightError("SITL closed the link")
        if data:
            self.last_data = now
            for msg in self.mav.parse_buffer(data) or []:
                self._handle(msg)
        elif now - self.last_data > 20.0:
            raise FlightError("SITL silent for 20 s of wall time")
        if self.proc.poll() is not None:
            raise FlightError(f"SITL exited with code {self.proc.returncode}")
        if now > self.deadline:
            raise FlightError("wall-clock timeout")
        self._keepalive(now)

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":  # SITL's console text before the first packet
            return
        boot = getattr(msg, "time_boot_ms", None)
        if boot and (self.clock_ms == 0 or 0 < boot - self.clock_ms < 600_000):
            self.clock_ms = boot
        self.records.append((self.clock_ms, bytes(msg.get_msgbuf())))
        if msg.get_srcSystem() == 255:
            return
        t = self.clock_ms
        if mtype == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.type == mavlink.MAV_TYPE_GCS:
                return
            self.heartbeat = msg
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = msg.custom_mode
            self.armed_series.append((t, self.armed))
        elif mtype == "ATTITUDE":
            self.att.append((t, msg.yaw))
        elif mtype == "LOCAL_POSITION_NED":
            self.lpn.append((t, msg.x, msg.y, msg.z, msg.vx, msg.vy))
        elif mtype == "GLOBAL_POSITION_INT":
            self.rel_alt = msg.relative_alt / 1000.0
            self.gpi.append((t, msg.lat * 1e-7, msg.lon * 1e-7))
            self.alt_max = max(self.alt_max, self.rel_alt)
        elif mtype == "SYSTEM_TIME":
            if msg.time_unix_usec > 0 and msg.time_boot_ms > 0:
                self.unix_offsets.append(msg.time_unix_usec - msg.time_boot_ms * 1000)
        elif mtype == "STATUSTEXT":
            self.texts.append(msg.text)
        elif mtype == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif mtype in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            self.mission_requests.append(msg.seq)
        elif mtype == "MISSION_ACK":
            self.mission_ack = msg.type
        elif mtype == "MISSION_CURRENT":
            self.mission_current = msg.seq

    # -- sending

    def send(self, msg) -> None:
        packet = msg.pack(self.mav)
        try:
            self.sock.sendall(packet)
        except OSError as exc:
            raise FlightError(f"link to SITL lost ({exc})") from exc
        self.records.append((self.clock_ms, bytes(packet)))

    def _keepalive(self, now: float) -> None:
        if self.clock_ms - self.hb_ms < 1000 and now - self.hb_wall < 1.0:
            return
        self.hb_ms, self.hb_wall = self.clock_ms, now
        self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                            0, 0, mavlink.MAV_STATE_ACTIVE))
        if any(v != RC_IGNORE for v in self.rc):
            self.send(self.mav.rc_channels_override_encode(1, 1, *self.rc))

    def set_rc(self, **channels: int) -> None:
        """Override RC channels (``ch3=1000``) from now on, sent with every heartbeat."""
        for key, value in channels.items():
            self.rc[int(key[2:]) - 1] = value
        self.hb_ms = -10_000  # send now

    def command(self, cmd: int, *params: float, sim_s: float = 5.0) -> int | None:
        """COMMAND_LONG; the COMMAND_ACK result, or None if none came within ``sim_s``."""
        p = list(params) + [0.0] * (7 - len(params))
        self.acks.pop(cmd, None)
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        with contextlib.suppress(WaitTimeout):
            self.wait(lambda: cmd in self.acks, sim_s, "ack")
        return self.acks.get(cmd)

    def wait(self, cond: Callable[[], bool], sim_s: float, what: str) -> None:
        """Pump until ``cond()``; FlightError after ``sim_s`` of vehicle time (or the deadline)."""
        start = self.clock_ms
        wall_end = time.monotonic() + max(30.0, sim_s)  # if the vehicle clock stalls
        while not cond():
            if self.clock_ms - start > sim_s * 1000 or time.monotonic() > wall_end:
                raise WaitTimeout(f"{what}: not within {sim_s:.0f} s of simulated time")
            self.pump()

    def sleep(self, sim_s: float) -> None:
        """Keep the link going for ``sim_s`` of vehicle time."""
        end = self.clock_ms + sim_s * 1000
        with contextlib.suppress(WaitTimeout):
            self.wait(lambda: self.clock_ms >= end, sim_s + 1.0, "sleep")

    def set_mode(self, mode: int) -> None:
        for _ in range(4):
            self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         mode)
            with contextlib.suppress(WaitTimeout):
                self.wait(lambda: self.custom_mode == mode, 3.0, "mode")
                return
        raise FlightError(f"mode {mode} refused ({self.last_texts()})")

    def upload(self, items: list[MissionItem]) -> None:
        """MISSION_COUNT, answer each MISSION_REQUEST(_INT) with MISSION_ITEM_INT, await the ack."""
        for _ in range(3):
            self.mission_requests.clear()
            self.mission_ack = None
            self.send(self.mav.mission_count_encode(1, 1, len(items), 0))
            start = self.clock_ms
            while self.mission_ack is None and self.clock_ms - start < 15_000:
                self.pump()
                while self.mission_requests:
                    seq = self.mission_requests.pop(0)
                    if 0 <= seq < len(items):
                        it = items[seq]
                        self.send(self.mav.mission_item_int_encode(
                            1, 1, seq, it.frame, it.command, 0, 1, it.p1, it.p2, it.p3, it.p4,
                            int(round(it.lat * 1e7)), int(round(it.lon * 1e7)), it.alt, 0))
                        start = self.clock_ms
            if self.mission_ack == mavlink.MAV_MISSION_ACCEPTED:
                return
        raise FlightError(f"mission upload failed (ack {self.mission_ack})")

    def last_texts(self, n: int = 3) -> str:
        return "; ".join(self.texts[-n:])

    # -- results

    def write_tlog(self, path: Path) -> int:
        """Write the records, stamped on the vehicle's clock, as a .tlog; returns packets."""
        base = int(np.median(self.unix_offsets)) if self.unix_offsets else EPOCH_US
        stamp = struct.Struct(">Q")
        tmp = path.with_suffix(".tlog.part")
        with open(tmp, "wb") as f:
            for ms, packet in self.records:
                f.write(stamp.pack(base + ms * 1000))
                f.write(packet)
        os.replace(tmp, path)
        return len(self.records)


def _stats(gcs: Gcs, airborne_alt: float = 3.0) -> dict:
    """Measured: ground-armed time, speeds, heading spread while slow in the air, rate."""
    out = {"ground_armed_measured_s": 0.0, "speed_max_m_s": 0.0, "heading_spread_deg": 0.0,
           "rate_measured_hz": 0.0, "land_dist_m": float("nan")}
    if len(gcs.lpn) < 2:
        return out
    lpn = np.array(gcs.lpn, dtype=float)
    t = lpn[:, 0] / 1000.0
    speed = np.hypot(lpn[:, 4], lpn[:, 5])
    alt = -lpn[:, 3]
    out["speed_max_m_s"] = round(float(speed.max()), 2)
    disarms = [ms for (ms, a), (_, b) in zip(gcs.armed_series, gcs.armed_series[1:], strict=False)
               if a and not b]
    rest = [g for g in gcs.gpi if not disarms or g[0] <= disarms[-1]]
    if rest:  # where it came to rest, at the disarm (ArduPlane moves home to it afterwards)
        _, lat, lon = rest[-1]
        north = math.radians(lat - HOME[0]) * EARTH_R
        east = math.radians(lon - HOME[1]) * EARTH_R * math.cos(math.radians(HOME[0]))
        out["land_dist_m"] = round(math.hypot(north, east), 1)
    span = t[-1] - t[0]
    if span > 0:
        out["rate_measured_hz"] = round((len(t) - 1) / span, 2)
    if gcs.armed_series:
        arm = np.array(gcs.armed_series, dtype=float)
        idx = np.searchsorted(arm[:, 0] / 1000.0, t, side="right") - 1
        armed = np.where(idx >= 0, arm[np.clip(idx, 0, None), 1] > 0, False)
        dt = np.minimum(np.diff(t, append=t[-1]), 1.0)
        ground = armed & (alt < 1.0) & (speed < 1.0)
        out["ground_armed_measured_s"] = round(float(dt[ground].sum()), 1)
    if len(gcs.att) > 2:
        att = np.array(gcs.att, dtype=float)
        yaw = np.degrees(np.interp(t, att[:, 0] / 1000.0, np.unwrap(att[:, 1])))
        slow = (alt > airborne_alt) & (speed < 1.0)
        best, start = 0.0, None
        for i in range(len(t) + 1):
            if i < len(t) and slow[i] and (start is None or t[i] - t[i - 1] < 1.0):
                start = i if start is None else start
                continue
            if start is not None and i - start > 2:
                seg = yaw[start:i]
                best = max(best, float(seg.max() - seg.min()))
            start = i if i < len(t) and slow[i] else None
        out["heading_spread_deg"] = round(best, 1)
    return out


# --------------------------------------------------------------------------- one flight


@contextlib.contextmanager
def sitl_instance(first: int = 0, last: int = 99):
    """A free SITL instance number, held by a lock file while the block runs."""
    lock_dir = Path(tempfile.gettempdir()) / "mavclass-sitl-instances"
    lock_dir.mkdir(exist_ok=True)
    for n in range(first, last + 1):
        f = open(lock_dir / f"I{n}.lock", "w")  # noqa: SIM115 - held until the block ends
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        if not all(_port_free(5760 + 10 * n + k) for k in (0, 2, 3)):
            f.close()
            continue
        try:
            yield n
        finally:
            f.close()
        return
    raise FlightError("no free SITL instance number")


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _stop(proc: subprocess.Popen) -> None:
    """Stop SITL by its PID: SIGTERM, then SIGKILL."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)


def _newest_log(logs: Path) -> Path | None:
    bins = sorted(logs.glob("*.BIN"), key=lambda p: (p.stat().st_mtime, p.name))
    return bins[-1] if bins else None


def _wait_log_written(gcs: Gcs, logs: Path, quiet_s: float = 4.0, cap_s: float = 90.0) -> None:
    """Keep SITL running until its DataFlash log stops growing: at the disarm, ArduPilot's
    writer is some 10-20 s of simulated time behind, and a SIGTERM would cut the log mid-record."""
    start = since = gcs.clock_ms
    size = -1
    while gcs.clock_ms - start < cap_s * 1000:
        gcs.sleep(0.5)
        log = _newest_log(logs)
        now = log.stat().st_size if log else -1
        if now != size:
            size, since = now, gcs.clock_ms
        elif gcs.clock_ms - since >= quiet_s * 1000:
            return


def wall_budget(plan: FlightPlan, speedup: float) -> float:
    """Wall-clock seconds allowed for one flight: four times its expected simulated time at the
    speedup (SITLs sharing a busy machine fall well short of it), plus a minute."""
    sim = 90.0 + plan.ground_armed_s + (25.0 if plan.kind == "heli" else 0.0) + plan.expected_s
    return 60.0 + 4.0 * sim / speedup


def fly(plan: FlightPlan, sitl: Path, out: Path, speedup: float = 8.0,
        keep_run: bool = False) -> dict:
    """Fly one plan in SITL; writes ``<name>.tlog`` and ``<name>.bin`` into ``out`` and returns
    the result (``ok`` True with the measurements, or ``ok`` False with ``error``)."""
    veh = VEHICLES[plan.vehicle]
    started = time.monotonic()
    deadline = started + wall_budget(plan, speedup)
    run = Path(tempfile.mkdtemp(prefix=f"{plan.name}-", dir=os.environ.get("MAVCLASS_SITL_RUNS")))
    result: dict = {"name": plan.name, "ok": False, "run": str(run)}
    proc = gcs = None
    try:
        (run / "extra.parm").write_text("".join(f"{k} {v}\n" for k, v in plan.params.items()))
        defaults = ",".join([str(sitl / "params" / p) for p in veh.params] + ["extra.parm"])
        with sitl_instance() as inst, open(run / "sitl.out", "w") as console:
            cmd = [str(sitl / "bin" / veh.binary), "--model", veh.model,
                   "--speedup", f"{speedup:g}", f"-I{inst}",
                   "--home", f"{HOME[0]},{HOME[1]},{HOME[2]:g},{plan.home_heading:g}",
                   "--defaults", defaults]
            proc = subprocess.Popen(cmd, cwd=run, stdout=console, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True)
            try:
                gcs = Gcs(5760 + 10 * inst, proc, deadline)
                result.update(_fly_mission(gcs, plan))
                _wait_log_written(gcs, run / "logs")
            finally:
                if gcs is not None:
                    gcs.close()
                _stop(proc)
        log = _newest_log(run / "logs")
        if log is None:
            raise FlightError("no DataFlash log written")
        out.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(log, out / f"{plan.name}.bin")
        result["packets"] = gcs.write_tlog(out / f"{plan.name}.tlog")
        result.update(_stats(gcs))
        result["alt_max_m"] = round(gcs.alt_max, 1)
        result["ok"] = True
    except FlightError as exc:
        result["error"] = str(exc) + (f" [{gcs.last_texts()}]" if gcs and gcs.texts else "")
    except Exception as exc:  # noqa: BLE001 - a harness bug in one flight must not stop the rest
        result["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
    finally:
        if proc is not None:
            _stop(proc)
        result["wall_s"] = round(time.monotonic() - started, 1)
        if gcs is not None:
            result["sim_s"] = round(gcs.clock_ms / 1000.0, 1)
            result["speedup_achieved"] = round(result["sim_s"] / max(result["wall_s"], 1e-3), 1)
        if not keep_run and result["ok"]:
            shutil.rmtree(run, ignore_errors=True)
    return result


def _fly_mission(gcs: Gcs, plan: FlightPlan) -> dict:
    """The ground station's part of a flight, from the first heartbeat to the disarm."""
    kind = plan.kind
    copter = kind in ("copter", "heli")
    modes = COPTER_MODES if copter else PLANE_MODES
    gcs.wait(lambda: gcs.heartbeat is not None, 60.0, "first HEARTBEAT")
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_ALL, 10, 1))
    gcs.sleep(1.0)
    interval = int(round(1e6 / plan.rate_hz))
    for msg_id in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval)
    gcs.wait(lambda: any("using GPS" in t for t in gcs.texts), 150.0, "EKF using GPS")
    gcs.upload(plan.items)
    gcs.set_rc(ch1=1500, ch2=1500, ch3=1000, ch4=1500)
    if kind == "heli":
        gcs.set_rc(ch8=1000)
    gcs.sleep(1.0)
    gcs.set_mode(modes["LOITER"] if copter else modes["MANUAL"])
    arm_start = gcs.clock_ms
    while not gcs.armed:
        if gcs.clock_ms - arm_start > 120_000:
            raise FlightError(f"not armed ({gcs.last_texts()})")
        gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        with contextlib.suppress(WaitTimeout):
            gcs.wait(lambda: gcs.armed, 3.0, "arm")
    armed_ms = gcs.clock_ms
    if kind == "heli":
        gcs.set_rc(ch8=2000)  # motor interlock: rotor run-up
        gcs.sleep(20.0)
    gcs.sleep(max(0.0, plan.ground_armed_s - (gcs.clock_ms - armed_ms) / 1000.0))
    if not gcs.armed:
        raise FlightError(f"disarmed on the ground before AUTO ({gcs.last_texts()})")
    gcs.set_mode(modes["AUTO"])
    if copter:
        gcs.set_rc(ch3=1500)  # Copter 4.0 starts an AUTO takeoff once the throttle is raised
    auto_ms = gcs.clock_ms
    flew, ending, landed_ms = False, "auto-disarm", None
    last_seq = len(plan.items) - 1
    cap_ms = (2.0 * plan.expected_s + 180.0) * 1000
    settle_ms = 10_000 if copter else 30_000  # a plane's LAND_DISARMDELAY is 20 s
    while gcs.armed:
        gcs.pump()
        flew = flew or gcs.rel_alt > 5.0
        now = gcs.clock_ms
        if not flew and now - auto_ms > 120_000:
            ending = "no-takeoff"
        elif now - auto_ms > cap_ms:
            raise FlightError(f"mission not over after {cap_ms / 1000:.0f} s of simulated time")
        else:
            spd = math.hypot(*gcs.lpn[-1][4:6]) if gcs.lpn else 0.0
            on_ground = flew and gcs.mission_current >= last_seq - (0 if copter else 1) \
                and gcs.rel_alt < 2.0 and spd < 0.5
            landed_ms = (landed_ms or now) if on_ground else None
            if landed_ms is None or now - landed_ms < settle_ms:
                continue
            ending = "gcs-disarm"
        if kind == "heli":
            gcs.set_rc(ch8=1000)
            gcs.sleep(3.0)
        for force in (0.0, 21196.0):
            if gcs.armed:
                gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, force)
                with contextlib.suppress(WaitTimeout):
                    gcs.wait(lambda: not gcs.armed, 3.0, "disarm")
        break
    return {"flight": "yes" if flew else "no", "ending": ending,
            "minutes": round((gcs.clock_ms - auto_ms) / 60000.0, 2),
            "armed_minutes": round((gcs.clock_ms - armed_ms) / 60000.0, 2)}


def _fly_job(job: tuple[FlightPlan, str, str, float, bool]) -> dict:
    plan, sitl, out, speedup, keep = job
    return fly(plan, Path(sitl), Path(out), speedup, keep)


# --------------------------------------------------------------------------- truth and CLI


def truth_rows(plan: FlightPlan, result: dict) -> list[dict]:
    """The truth.csv rows (the .tlog's and the .bin's) of one flown plan."""
    veh = VEHICLES[plan.vehicle]
    row = {
        "class": veh.cls, "flight": result["flight"], "vehicle": plan.vehicle,
        "wind_speed": plan.wind_speed, "wind_dir": plan.wind_dir, "turbulence": plan.turbulence,
        "rate_hz": plan.rate_hz, "ground_armed_s": plan.ground_armed_s,
        "minutes": result["minutes"], "heading_spread_deg": result["heading_spread_deg"],
        "seed": plan.seed, "index": plan.index, "home_heading": plan.home_heading,
        "minutes_target": plan.minutes_target, "speed": plan.speed, "takeoff_alt": plan.takeoff_alt,
        "waypoints": plan.waypoints, "yaw_stops": plan.yaw_stops, "loiter": plan.loiter,
        "acc_rnd": plan.acc_rnd, "gyr_rnd": plan.gyr_rnd, "vib_freq": plan.vib_freq,
    }
    for key in ("armed_minutes", "ground_armed_measured_s", "rate_measured_hz", "alt_max_m",
                "speed_max_m_s", "land_dist_m", "ending", "sim_s", "wall_s", "speedup_achieved"):
        row[key] = result.get(key, "")
    return [{"file": f"{plan.name}{ext}", **row} for ext in (".tlog", ".bin")]


def write_truth(out: Path, rows: list[dict]) -> Path:
    """Write truth.csv (atomically) with TRUTH_COLUMNS."""
    path = out / "truth.csv"
    tmp = out / "truth.csv.part"
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=TRUTH_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)
    return path


def _range(ctx, param, value: str) -> tuple[float, float]:
    try:
        lo, _, hi = value.partition("-")
        lo_f, hi_f = float(lo), float(hi or lo)
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected LOW-HIGH, e.g. 0-10") from None
    if hi_f < lo_f or lo_f < 0:
        raise click.BadParameter(f"{value!r}: expected 0 <= LOW <= HIGH")
    return lo_f, hi_f


def parse_vehicles(value: str) -> list[tuple[str, int]]:
    """``quad:4,heli:2`` -> [("quad", 4), ("heli", 2)] (a name alone means one flight)."""
    pairs = []
    for part in filter(None, (p.strip() for p in value.split(","))):
        name, _, count = part.partition(":")
        if name not in VEHICLES:
            raise click.BadParameter(f"unknown vehicle {name!r} (one of {', '.join(VEHICLES)})")
        try:
            n = int(count or 1)
        except ValueError:
            raise click.BadParameter(f"{part!r}: count must be an integer") from None
        if n < 0:
            raise click.BadParameter(f"{part!r}: count must be >= 0")
        pairs.append((name, n))
    return pairs


def default_sitl() -> Path:
    """``MAVCLASS_SITL``, else the ``shared/sitl`` folder beside the repository."""
    return Path(os.environ.get("MAVCLASS_SITL") or DEFAULT_SITL)


@click.command()
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for the .tlog and .bin files and truth.csv.")
@click.option("--vehicles", default="quad:4,heli:4,plane:2,quadplane:2", show_default=True,
              help=f"NAME:COUNT,... of {', '.join(VEHICLES)}.")
@click.option("--seed", default=1, show_default=True, type=int)
@click.option("--wind", default="0-10", show_default=True, callback=_range,
              help="Wind speed range (m/s), drawn uniformly.")
@click.option("--minutes", default="3-5", show_default=True, callback=_range,
              help="Mission length range (simulated minutes).")
@click.option("--rates", default="4-25", show_default=True, callback=_range,
              help="ATTITUDE and LOCAL_POSITION_NED rate range (Hz).")
@click.option("-j", "--jobs", default=2, show_default=True, type=click.IntRange(1, 16),
              help="Flights at once (one SITL each).")
@click.option("--speedup", default=8.0, show_default=True, type=click.FloatRange(1.0, 100.0),
              help="SITL --speedup.")
@click.option("--sitl", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="SITL folder with bin/ and params/ "
              f"[default: $MAVCLASS_SITL or {DEFAULT_SITL}].")
@click.option("--tiny", is_flag=True, help="Tiny missions: takeoff, one short leg, home.")
@click.option("--noise/--no-noise", default=True, show_default=True,
              help="Draw sensor noise and vibration per flight.")
@click.option("--keep-runs", is_flag=True,
              help="Keep every SITL run folder (failed ones are always kept).")
def main(out: Path, vehicles: str, seed: int, wind: tuple[float, float],
         minutes: tuple[float, float], rates: tuple[float, float], jobs: int, speedup: float,
         sitl: Path | None, tiny: bool, noise: bool, keep_runs: bool) -> None:
    """Fly ArduPilot SITL vehicles on drawn missions; write .tlog, .bin and truth.csv."""
    sitl = (sitl or default_sitl()).resolve()
    pairs = parse_vehicles(vehicles)
    binaries = {VEHICLES[v].binary for v, n in pairs if n}
    missing = sorted(b for b in binaries if not (sitl / "bin" / b).is_file())
    if missing:
        raise click.ClickException(f"no SITL binaries {', '.join(missing)} in {sitl / 'bin'}")
    plans = draw_flights(pairs, seed, wind=wind, rates=rates, minutes=minutes, tiny=tiny,
                         noise=noise)
    if not plans:
        raise click.ClickException("no flights to fly")
    click.echo(f"{len(plans)} flights, seed {seed}, speedup {speedup:g}, {jobs} at once, "
               f"SITL {sitl}")
    for plan in plans:
        click.echo("  " + plan.describe())
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    jobs_list = [(p, str(sitl), str(out), speedup, keep_runs) for p in plans]
    results: dict[str, dict] = {}

    def report(res: dict) -> None:
        results[res["name"]] = res
        head = f"[{len(results)}/{len(plans)}] {res['name']}"
        if res["ok"]:
            click.echo(f"{head} ok: flight {res['flight']}, "
                       f"{res['minutes']:.1f} min AUTO to disarm, "
                       f"{res['sim_s']:.0f} s simulated in {res['wall_s']:.0f} s wall "
                       f"({res['speedup_achieved']:g}x), alt max {res['alt_max_m']:.0f} m, "
                       f"speed max {res['speed_max_m_s']:.1f} m/s, landed "
                       f"{res['land_dist_m']:.0f} m from home, {res['ending']}, "
                       f"ATTITUDE/LPN {res['rate_measured_hz']:.1f} Hz")
        else:
            click.echo(f"{head} FAILED after {res['wall_s']:.0f} s: {res['error']} "
                       f"(run folder kept: {res['run']})", err=True)

    if jobs == 1:
        for job in jobs_list:
            report(_fly_job(job))
    else:
        with ProcessPoolExecutor(jobs) as pool:
            futures = {pool.submit(_fly_job, job): job[0].name for job in jobs_list}
            for fut in as_completed(futures):
                try:
                    report(fut.result())
                except Exception as exc:  # noqa: BLE001 - a lost worker fails its flight only
                    report({"name": futures[fut], "ok": False, "wall_s": 0.0, "run": "?",
                            "error": f"worker failed: {type(exc).__name__}: {exc}"})
    rows = [row for p in plans if results[p.name]["ok"] for row in truth_rows(p, results[p.name])]
    truth = write_truth(out, rows)
    ok = [r for r in results.values() if r["ok"]]
    failed = [r for r in results.values() if not r["ok"]]
    flown = sum(r["flight"] == "yes" for r in ok)
    click.echo(f"{len(ok)} of {len(plans)} flights ok ({flown} took off) in "
               f"{time.monotonic() - started:.0f} s wall; wrote {2 * len(ok)} files and {truth}")
    if failed:
        click.echo("failed: " + ", ".join(f"{r['name']} ({r['error'].splitlines()[0]})"
                                          for r in failed), err=True)
    click.echo(f"now: mavclass label {out} --truth {truth}")


if __name__ == "__main__":
    main()
