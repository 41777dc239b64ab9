"""Random fixed-wing missions, as leg lists for :class:`sim.autopilot.mission_plan.MissionPlan`.

The fixed-wing model has no ground contact, so take-off is a hand or catapult
launch: the mission starts airborne at 3-6 m and about 15 m/s and climbs out.
Landing is an approach down a glide path to 5 m, a flare that floats a few
hundred metres at 2.5-3 m and 15 m/s (where the wheels would touch; lower
would put gusty flights below ground), then a go-around (touch-and-go) and a loiter. Loiter radii follow from the airspeed
and a bank of 15-28 deg, inside the autopilot's 35 deg bank limit.

Randomised vehicles also fly ``fbwa``: after the launch and climb-out a pilot flies
ArduPlane FBWA on the sticks (:class:`sim.autopilot.fbwa.StickLeg` spells: turns up to
the bank limit, climbs and dives to the pitch limits, throttle changes across the
plane's speed range, hands-off spells), then the plane returns home in AUTO (RTL
loiter) and flies the approach as the other kinds do.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .fbwa import FULL, IDLE, StickLeg
from .mission_plan import Leg, estimated_leg_times

KINDS: tuple[str, ...] = ("survey", "patrol", "loiter", "circuit")
KIND_WEIGHTS: tuple[float, ...] = (0.25, 0.35, 0.2, 0.2)
# randomised vehicles: FBWA with a pilot on the sticks too
VEHICLE_KINDS: tuple[str, ...] = KINDS + ("fbwa",)
VEHICLE_KIND_WEIGHTS: tuple[float, ...] = (0.2, 0.3, 0.17, 0.18, 0.15)
FBWA_SECONDS = (60.0, 180.0)  # least time of stick flying per fbwa mission
CLIMB_SLOPE = np.radians(7.0)  # leg slopes the planner uses (the autopilot allows 12 up, 8 down)
DESCENT_SLOPE = np.radians(5.0)
GLIDE_SLOPE = np.radians(4.5)
FLARE_START_M = 5.0  # height where the glide path ends and the flare begins
FLARE_HEIGHT_M = (2.5, 3.0)  # float height: gusts move it by up to ~1.5 m, it must stay airborne


def loiter_radius(speed: float, rng: np.random.Generator, bank_scale: float = 1.0) -> float:
    """Circle radius for a bank angle drawn in 15-28 deg (times ``bank_scale``) at this airspeed."""
    return float(speed**2 / (9.81 * np.tan(np.radians(rng.uniform(15.0, 28.0) * bank_scale))))


def speed_map(cruise_lo: float, cruise_hi: float) -> Callable[[float], float]:
    """Maps the reference plane's mission speeds (launch and flare at 15 m/s, cruise up to 26 m/s)
    onto one vehicle's own range, so a slow foam plane and a fast one fly the same kinds of legs."""
    def v(ref: float) -> float:
        if ref <= 15.0:
            return cruise_lo * ref / 15.0
        return cruise_lo + (ref - 15.0) / 11.0 * (cruise_hi - cruise_lo)
    return v


def _same(ref: float) -> float:
    return ref


def estimated_time(start: np.ndarray, legs: list[Leg]) -> np.ndarray:
    """Rough seconds each leg takes (horizontal distance / airspeed + hold; a stick spell its duration)."""
    est = estimated_leg_times(start, legs, horizontal=True)
    for j, leg in enumerate(legs):
        if isinstance(leg, StickLeg):
            est[j] = leg.duration
    return est


class _Builder:
    """Appends legs, stretching climbs and descents so their slope stays flyable."""

    def __init__(self, start: np.ndarray, heading: float, v: Callable[[float], float] = _same) -> None:
        self.v = v
        self.pos = np.asarray(start, float).copy()
        self.heading = heading
        self.legs: list[Leg] = []

    def go(self, target: np.ndarray, speed: float, phase: str | None = None, hold: float = 0.0,
           radius: float = 0.0, direction: float = 1.0) -> None:
        target = np.asarray(target, float).copy()
        d = target - self.pos
        horiz = float(np.hypot(d[0], d[1]))
        up = float(-d[2])
        slope = CLIMB_SLOPE if up > 0 else DESCENT_SLOPE
        if phase not in ("approach", "flare") and horiz > 1.0 and abs(up) > horiz * np.tan(slope):
            target[:2] = self.pos[:2] + d[:2] * (abs(up) / np.tan(slope)) / horiz  # stretch the leg
        if phase is None:
            phase = "cruise" if abs(up) < 5.0 else ("climb" if up > 0 else "descent")
        if horiz > 1.0:
            self.heading = float(np.arctan2(target[1] - self.pos[1], target[0] - self.pos[0]))
        self.legs.append(Leg(tuple(target), float(self.v(speed)), phase, hold=float(hold),
                             radius=float(radius), direction=float(direction)))
        self.pos = target

    def ahead(self, distance: float, turn: float = 0.0) -> np.ndarray:
        h = self.heading + turn
        return self.pos + [distance * np.cos(h), distance * np.sin(h), 0.0]

    def landing(self, runway: np.ndarray, direction: float, rng: np.random.Generator) -> None:
        """Approach down the glide path to ``runway``, flare, go around and climb away."""
        u = np.array([np.cos(direction), np.sin(direction), 0.0])
        h_app = rng.uniform(30.0, 50.0)
        app_len = (h_app - FLARE_START_M) / np.tan(GLIDE_SLOPE)
        entry = runway - u * app_len
        entry[2] = -h_app
        b_side = np.array([-u[1], u[0], 0.0]) * rng.choice([-1.0, 1.0]) * 250.0
        self.go(entry - u * 300.0 + b_side, rng.uniform(17.0, 20.0), phase="descent")  # base leg
        self.go(entry, rng.uniform(16.0, 18.0), phase="descent")
        touch = runway.copy()
        touch[2] = -FLARE_START_M
        self.go(touch, rng.uniform(16.0, 17.0), phase="approach")
        flare_end = touch + u * rng.uniform(150.0, 300.0)
        flare_end[2] = -rng.uniform(*FLARE_HEIGHT_M)
        self.go(flare_end, 15.0, phase="flare")
        climb_out = flare_end + u * 500.0
        climb_out[2] = -40.0
        self.go(climb_out, 17.0, phase="goaround")


def stick_spell(rng: np.random.Generator, where: np.ndarray, throttle: float,
                v: Callable[[float], float]) -> StickLeg:
    """One random spell of FBWA stick inputs, flown around ``where`` (the pilot's field, NED)."""
    r = rng.random()
    roll = pitch = 0.0
    hold = bool(rng.random() < 0.6)
    if r < 0.35:  # a turn, often at the bank limit; sometimes climbing or diving
        roll = rng.choice([-1.0, 1.0]) * (1.0 if rng.random() < 0.4 else rng.uniform(0.3, 1.0))
        duration = rng.uniform(1.0, 10.0)
        if rng.random() < 0.25:
            hold, pitch = False, rng.uniform(-0.6, 0.8)
    elif r < 0.6:  # a climb or a dive, often to the pitch limit, with throttle to match
        hold = False
        up = rng.random() < 0.55
        pitch = (1.0 if rng.random() < 0.35 else rng.uniform(0.3, 1.0)) * (1.0 if up else -1.0)
        duration = rng.uniform(1.0, 6.0) if up else rng.uniform(1.0, 4.0)
        if rng.random() < 0.6:
            throttle = FULL if up else (IDLE if rng.random() < 0.5 else rng.uniform(0.0, 0.3))
    elif r < 0.8:  # a speed change across the plane's range, wings level
        throttle = IDLE if rng.random() < 0.1 else (FULL if rng.random() < 0.1 else rng.uniform(0.0, 1.0))
        duration = rng.uniform(3.0, 10.0)
        hold = bool(rng.random() < 0.8)
    else:  # hands off: centred sticks
        hold = False
        duration = rng.uniform(2.0, 8.0)
    phase = "turn" if abs(roll) > 0.2 else ("climb" if pitch > 0.2 else ("descent" if pitch < -0.2 else "cruise"))
    ramp = rng.uniform(0.05, 0.3) if rng.random() < 0.5 else rng.uniform(0.5, 2.0)  # brisk or gentle
    speed = v(15.0 + 11.0 * float(np.clip(throttle, 0.0, 1.0)))
    return StickLeg(tuple(where), float(speed), phase, duration=float(duration), roll=float(roll),
                    pitch=float(pitch), throttle=float(throttle), ramp=float(ramp), hold_height=hold)


def wing_mission(rng: np.random.Generator, min_seconds: float, v: Callable[[float], float] = _same,
                 bank_scale: float = 1.0, manual: bool = False) -> tuple[str, np.ndarray, list[Leg]]:
    """(kind, launch point (3,), legs) of one random mission. ``v`` maps the reference plane's
    speeds onto this vehicle's (:func:`speed_map`), ``bank_scale`` its loiter banks; ``manual``
    (randomised vehicles) adds the ``fbwa`` kind to the draw."""
    kind = str(rng.choice(VEHICLE_KINDS, p=VEHICLE_KIND_WEIGHTS) if manual else rng.choice(KINDS, p=KIND_WEIGHTS))
    heading = rng.uniform(-np.pi, np.pi)
    start = np.array([rng.uniform(-200, 200), rng.uniform(-200, 200), -rng.uniform(3.0, 6.0)])
    b = _Builder(start, heading, v)
    cruise_alt = rng.uniform(50.0, 150.0)
    b.go(b.ahead(250.0) + [0, 0, -25.0 - b.pos[2]], rng.uniform(15.0, 16.0), phase="launch")
    b.go(b.ahead(300.0, rng.uniform(-0.5, 0.5)) * [1, 1, 0] + [0, 0, -cruise_alt],
         rng.uniform(16.0, 19.0), phase="climb")

    def budget_left() -> bool:
        return float(estimated_time(start, b.legs).sum()) < min_seconds

    if kind == "survey":
        along = np.array([np.cos(b.heading), np.sin(b.heading), 0.0])
        across = np.array([-along[1], along[0], 0.0]) * rng.choice([-1.0, 1.0])
        length = rng.uniform(400.0, 1000.0)
        spacing = rng.uniform(120.0, 200.0)
        speed = rng.uniform(17.0, 24.0)
        i = 0
        while budget_left() or i < 2:
            b.go(b.pos + along * length * (1 if i % 2 == 0 else -1), speed)
            b.go(b.pos + across * spacing, speed)
            i += 1
    elif kind == "patrol":
        while budget_left() or len(b.legs) < 6:
            hop = rng.uniform(400.0, 1500.0)
            tgt = b.ahead(hop, rng.uniform(-2.5, 2.5))
            tgt[2] = -rng.uniform(50.0, 200.0) if rng.random() < 0.4 else b.pos[2]  # altitude changes
            speed = rng.uniform(15.0, 26.0)
            if rng.random() < 0.25:
                b.go(tgt, speed, hold=rng.uniform(30.0, 120.0), radius=loiter_radius(v(speed), rng, bank_scale),
                     direction=rng.choice([-1.0, 1.0]))
            else:
                b.go(tgt, speed)
    elif kind == "loiter":
        centre = b.ahead(rng.uniform(500.0, 1500.0), rng.uniform(-2.0, 2.0))
        while budget_left() or len(b.legs) < 4:
            speed = rng.uniform(16.0, 22.0)
            centre[2] = -rng.uniform(50.0, 200.0)
            b.go(centre, speed, hold=rng.uniform(60.0, 300.0), radius=loiter_radius(v(speed), rng, bank_scale),
                 direction=rng.choice([-1.0, 1.0]))
    elif kind == "fbwa":  # the pilot flies the sticks around where the climb-out ended, then RTL
        field = b.pos.copy()
        flown, least = 0.0, rng.uniform(*FBWA_SECONDS)
        before = float(estimated_time(start, b.legs).sum())
        throttle = rng.uniform(0.2, 0.8)
        while flown < least or before + flown < min_seconds:  # (budget_left, summed as it goes)
            spell = stick_spell(rng, field, throttle, v)
            throttle = spell.throttle if 0.0 <= spell.throttle <= 1.0 else rng.uniform(0.2, 0.8)
            b.legs.append(spell)
            flown += spell.duration
        speed = rng.uniform(16.0, 20.0)
        home = start * [1, 1, 0] + [0, 0, field[2]]  # RTL at the height the pilot started from
        b.go(home, speed, hold=rng.uniform(20.0, 60.0), radius=loiter_radius(v(speed), rng, bank_scale),
             direction=rng.choice([-1.0, 1.0]))
    else:  # circuit: touch-and-goes around a rectangular pattern
        runway = start * [1, 1, 0]
        while budget_left() or len(b.legs) < 8:
            b.go(b.ahead(rng.uniform(300.0, 600.0), rng.uniform(-0.3, 0.3)) * [1, 1, 0] + [0, 0, -60.0],
                 rng.uniform(17.0, 22.0))
            b.landing(runway, heading, rng)

    if kind != "circuit":
        b.landing(start * [1, 1, 0], rng.uniform(-np.pi, np.pi), rng)
    speed = rng.uniform(16.0, 20.0)
    centre = b.ahead(400.0)
    centre[2] = -rng.uniform(50.0, 80.0)
    b.go(centre, speed, hold=np.inf, radius=loiter_radius(v(speed), rng, bank_scale), direction=rng.choice([-1.0, 1.0]))
    return kind, start, b.legs
