"""Random rotorcraft missions (quadcopter and helicopter): what multirotor and helicopter
operators fly, as leg lists for :class:`sim.autopilot.mission_plan.MissionPlan`.

Every mission starts on the ground (idle, then a vertical take-off) and ends
with a vertical landing followed by a hold there. On the ground the vehicle is
parked by the autopilot's contact hook (:mod:`sim.autopilot.rotorcraft`): held
still with its centre of mass at GROUND_Z (0.2 m up, about where a landed
vehicle's centre sits), level, during the idle leg and after touchdown.
Randomised vehicles also fly ``sticks`` (LOITER with a pilot) and ``althold`` (ALT_HOLD spells,
then RTL from wherever the vehicle drifted). Missions are made at least ``min_seconds`` long (by estimated flight time) so a
long recording does not run out of mission.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mission_plan import Leg, estimated_leg_times

GROUND_Z = -0.2  # NED z of a vehicle standing on the ground, m
PILOT_CLIMB = (2.5, 1.5)  # m/s: ALT_HOLD full-throttle climb and descent (PILOT_SPEED_UP/_DN defaults), for planning
KINDS: tuple[str, ...] = ("survey", "patrol", "inspection", "hover", "delivery")
KIND_WEIGHTS: tuple[float, ...] = (0.25, 0.3, 0.15, 0.1, 0.2)
# randomised vehicles also fly LOITER with a pilot on the sticks (short velocity bursts, stops, height
# nudges) and ALT_HOLD (lean bursts, hands off drifting with the wind, yaw and throttle; sim.autopilot.althold)
VEHICLE_KINDS: tuple[str, ...] = KINDS + ("sticks", "althold")
VEHICLE_KIND_WEIGHTS: tuple[float, ...] = (0.17, 0.2125, 0.085, 0.085, 0.1275, 0.17, 0.15)  # 0.85 x the six, 0.15


@dataclass(frozen=True)
class RotorEnvelope:
    """Speeds, distances and heights that suit one rotorcraft kind."""

    speed: tuple[float, float]  # cruise ground speed range, m/s
    climb: tuple[float, float]  # vertical speed range for take-off and climbs, m/s
    altitude: tuple[float, float]  # working height range, m
    hop: tuple[float, float]  # patrol leg length range, m
    transit: tuple[float, float]  # delivery transit distance range, m


ENVELOPES: dict[str, RotorEnvelope] = {
    # the reference quadcopter has strong linear drag (k_v/m = 1/s): it cannot fly fast
    "quadcopter": RotorEnvelope((1.5, 4.5), (0.8, 2.5), (5.0, 40.0), (15.0, 80.0), (60.0, 200.0)),
    "helicopter": RotorEnvelope((3.0, 10.0), (1.0, 3.0), (10.0, 60.0), (30.0, 200.0), (150.0, 500.0)),
}


def estimated_time(start: np.ndarray, legs: list[Leg]) -> np.ndarray:
    """Rough seconds each leg takes (distance / speed + hold), for choosing a start phase."""
    return estimated_leg_times(start, legs, min_speed=0.3)


class _Builder:
    """Appends legs and keeps track of where the vehicle is."""

    def __init__(self, start: np.ndarray) -> None:
        self.pos = np.asarray(start, float).copy()
        self.legs: list[Leg] = []

    def go(self, target: np.ndarray, speed: float, hold: float = 0.0, yaw_rate: float = 0.0,
           phase: str | None = None) -> None:
        target = np.asarray(target, float)
        d = target - self.pos
        if phase is None:
            horiz, up = float(np.hypot(d[0], d[1])), float(-d[2])
            phase = "cruise" if abs(up) <= 0.4 * horiz else ("climb" if up > 0 else "descent")
        self.legs.append(Leg(tuple(target), float(speed), phase, hold=float(hold), yaw_rate=float(yaw_rate)))
        self.pos = target


def vehicle_envelope(speed_max: float, climb_max: float) -> RotorEnvelope:
    """One randomised vehicle's envelope: its own WPNAV-like top speed and climb rate, in the
    geometry (heights, leg lengths) both rotorcraft classes share, so where and how far a
    mission goes says nothing about the class."""
    return RotorEnvelope((min(1.0, 0.5 * speed_max), speed_max), (min(0.5, 0.5 * climb_max), climb_max),
                         (5.0, 60.0), (15.0, 200.0), (60.0, 500.0))


def rotor_mission(airframe: str, rng: np.random.Generator, min_seconds: float,
                  envelope: RotorEnvelope | None = None) -> tuple[str, np.ndarray, list[Leg], bool]:
    """(kind, start point (3,), legs, face_heading) of one random mission (``envelope``: the
    vehicle's own, else the class's reference :data:`ENVELOPES`)."""
    env = envelope or ENVELOPES[airframe]
    kind = (str(rng.choice(KINDS, p=KIND_WEIGHTS)) if envelope is None
            else str(rng.choice(VEHICLE_KINDS, p=VEHICLE_KIND_WEIGHTS)))
    start = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), GROUND_Z])
    b = _Builder(start)
    climb = rng.uniform(*env.climb)
    alt = rng.uniform(*env.altitude)
    b.go(start, climb, hold=rng.uniform(0.5, 8.0), phase="takeoff")  # idle on the ground
    b.go(start + [0, 0, -alt], climb, hold=rng.uniform(0.0, 3.0), phase="takeoff")
    face = bool(rng.random() < 0.75)

    def budget_left() -> bool:
        return float(estimated_time(start, b.legs).sum()) < min_seconds

    if kind == "survey":
        heading = rng.uniform(-np.pi, np.pi)
        along = np.array([np.cos(heading), np.sin(heading), 0.0])
        across = np.array([-along[1], along[0], 0.0]) * rng.choice([-1.0, 1.0])
        length = rng.uniform(3.0, 10.0) * env.hop[0]
        spacing = rng.uniform(0.15, 0.3) * env.hop[0] * 2
        speed = rng.uniform(*env.speed)
        corner = b.pos + rng.uniform(-1, 1, 3) * [30, 30, 0]
        b.go(corner, speed)
        i = 0
        while budget_left() or i < 2:
            b.go(b.pos + along * length * (1 if i % 2 == 0 else -1), speed)
            b.go(b.pos + across * spacing, speed)
            i += 1
    elif kind == "patrol":
        while budget_left() or len(b.legs) < 5:
            hop = rng.uniform(*env.hop)
            ang = rng.uniform(-np.pi, np.pi)
            h = rng.uniform(*env.altitude) if rng.random() < 0.5 else -b.pos[2]
            tgt = np.array([b.pos[0] + hop * np.cos(ang), b.pos[1] + hop * np.sin(ang), -h])
            hold = rng.uniform(2.0, 15.0) if rng.random() < 0.3 else 0.0
            b.go(tgt, rng.uniform(*env.speed), hold=hold)
    elif kind == "inspection":
        face = True
        while budget_left() or len(b.legs) < 5:
            hop = rng.uniform(0.3, 1.0) * env.hop[0] * 2
            ang = rng.uniform(-np.pi, np.pi)
            tgt = b.pos + [hop * np.cos(ang), hop * np.sin(ang), 0.0]
            b.go(tgt, rng.uniform(env.speed[0], np.mean(env.speed)), hold=rng.uniform(2.0, 6.0))
            pan = rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.5)
            b.go(tgt, 1.0, hold=rng.uniform(8.0, 30.0), yaw_rate=pan)  # pan the camera
            dz = rng.uniform(3.0, 15.0) * rng.choice([-1.0, 1.0])
            z = float(np.clip(b.pos[2] + dz, -env.altitude[1], -env.altitude[0]))
            b.go(b.pos * [1, 1, 0] + [0, 0, z], rng.uniform(*env.climb), hold=rng.uniform(3.0, 10.0))
    elif kind == "hover":
        face = False
        while budget_left() or len(b.legs) < 4:
            nudge = np.append(rng.uniform(-3.0, 3.0, 2), rng.uniform(-1.0, 1.0))
            b.go(b.pos + nudge, rng.uniform(0.3, 1.0), hold=rng.uniform(10.0, 60.0))
    elif kind == "sticks":  # LOITER: the pilot pushes a stick for a few seconds, lets go, pushes again
        face = bool(rng.random() < 0.4)
        while budget_left() or len(b.legs) < 6:
            speed = rng.uniform(0.5, env.speed[1])
            ang = rng.uniform(-np.pi, np.pi)
            hop = speed * rng.uniform(1.0, 8.0)
            dz = rng.uniform(-3.0, 3.0) if rng.random() < 0.3 else 0.0
            z = float(np.clip(b.pos[2] + dz, -env.altitude[1], -env.altitude[0]))
            tgt = np.array([b.pos[0] + hop * np.cos(ang), b.pos[1] + hop * np.sin(ang), z])
            pan = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 0.8) if rng.random() < 0.2 else 0.0
            b.go(tgt, speed, hold=rng.uniform(0.0, 4.0) if rng.random() < 0.6 else 0.0, yaw_rate=pan)
    elif kind == "althold":
        face = False
        _althold_spells(b, rng, env, budget_left)
    else:  # delivery: out, down to each drop, back up, on to the next; then home
        cruise = rng.uniform(*env.altitude)
        fast = rng.uniform(np.mean(env.speed), env.speed[1])
        b.go(b.pos * [1, 1, 0] + [0, 0, -cruise], rng.uniform(*env.climb), phase="climb")
        while True:
            dist = rng.uniform(*env.transit)
            ang = rng.uniform(-np.pi, np.pi)
            drop = np.array([b.pos[0] + dist * np.cos(ang), b.pos[1] + dist * np.sin(ang), -cruise])
            b.go(drop, fast)
            b.go(drop * [1, 1, 0] + [0, 0, -rng.uniform(3.0, 6.0)], rng.uniform(*env.climb),
                 hold=rng.uniform(5.0, 15.0))
            b.go(drop, rng.uniform(*env.climb))
            if not budget_left():
                break
        b.go(start + [0, 0, -cruise], fast)

    home = np.array([start[0], start[1], b.pos[2]])
    # RTL (always after ALT_HOLD: the vehicle is wherever it drifted): drawn vehicles return at their own
    # WPNAV-like speed
    if kind == "althold" or np.linalg.norm(home - b.pos) > 1.0:
        b.go(home, rng.uniform(*env.speed) if envelope is None else rng.uniform(0.6, 1.0) * env.speed[1])
    b.go(start, rng.uniform(0.6, 1.5), phase="land")
    return kind, start, b.legs, face


def _althold_spells(b: _Builder, rng: np.random.Generator, env: RotorEnvelope, budget_left) -> None:
    """ALT_HOLD pilot input as a run of ``althold`` legs (:mod:`sim.autopilot.althold` scales the
    deflections to the vehicle): lean bursts of 0.5-6 s (5 deg to the lean limit, any direction from
    the nose), often followed by a brake, hands-off spells of 2-20 s (level, drifting with the wind),
    yaw-rate bursts and climb/descent bursts. The legs' targets are where the spell starts: the
    vehicle goes wherever the wind and the sticks take it, and RTL flies home from there."""
    pos = tuple(b.pos)
    height = -b.pos[2]
    lo, hi = env.altitude
    n = 0

    def spell(seconds: float, stick: tuple[float, float, float, float]) -> None:
        b.legs.append(Leg(pos, 0.0, "althold", hold=float(seconds), stick=stick))

    while budget_left() or n < 6:
        what = rng.choice(4, p=(0.4, 0.3, 0.15, 0.15))
        if what == 0:  # lean burst, then the pilot brakes or lets go
            spell(rng.uniform(0.5, 6.0), (rng.uniform(0.0, 1.0), rng.uniform(-np.pi, np.pi), 0.0, 0.0))
            if rng.random() < 0.6:
                spell(rng.uniform(1.0, 4.0), (rng.uniform(0.5, 1.0), np.nan, 0.0, 0.0))
        elif what == 1:  # hands off: level, drifting
            spell(rng.uniform(2.0, 20.0), (0.0, 0.0, 0.0, 0.0))
        elif what == 2:  # yaw
            spell(rng.uniform(0.5, 4.0), (0.0, 0.0, 0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0)))
        else:  # throttle: climb or descend, kept within the working heights
            seconds = rng.uniform(1.0, 6.0)
            up = rng.uniform(0.3, 1.0) * (1.0 if rng.random() < 0.5 else -1.0)
            dh = up * seconds * (PILOT_CLIMB[0] if up > 0 else PILOT_CLIMB[1])
            if not lo <= height + dh <= hi:
                up, dh = -up, -dh
            height = float(np.clip(height + dh, lo, hi))
            spell(seconds, (0.0, 0.0, up, 0.0))
        n += 1
    spell(rng.uniform(2.0, 5.0), (0.0, 0.0, 0.0, 0.0))  # hands off before the mode switch to RTL
