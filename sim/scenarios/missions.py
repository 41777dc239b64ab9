"""The `missions` scenario family: closed-loop flights of what real vehicles do.

Each vehicle gets a random mission of its own kind of aircraft
(:mod:`sim.autopilot.rotor_missions`, :mod:`sim.autopilot.wing_missions`) and
is flown by that kind's autopilot, all N vehicles of a batch advancing together.

A recording of ``seconds`` starts at a random point of its mission, so a batch
of short flights covers every phase (ground idle and take-off, climbs, legs,
turns, holds, descents, landing), not only take-offs: the vehicle is placed in
a consistent state for that point (on the leg at the leg's speed, or at the
hold point, or on the loiter circle) and flown for an unrecorded warm-up of
``WARMUP_S`` seconds so the recording starts without placement transients.
Scenario names say the mission kind and the phase at the start of the
recording, e.g. ``mission:survey@cruise``. ``start="beginning"`` records whole
flights instead: from mission time 0 (rotorcraft parked on the ground before the
idle hold ends, fixed-wing at launch), with no warm-up.

Phases in names: rotorcraft takeoff (includes idle on the ground), climb,
cruise, descent, turn, hold, land, landed; fixed-wing launch, climb, cruise,
descent, turn, loiter, approach, flare, goaround.

Ground contact (rotorcraft only): a rotorcraft on its idle leg or after
touchdown on its landing leg is parked, held exactly at rest with its centre of
mass at GROUND_Z (0.2 m up), level, yaw frozen, with zero derivatives (the
autopilot's contact hook, see :mod:`sim.autopilot.rotorcraft`); random start
points in those phases start parked. The fixed-wing has no ground model: it is
hand/catapult launched at 3-6 m and ~15 m/s and "lands" with an approach down a
4.5 deg glide path and a flare floating at 2.5-3 m, then goes around (touch-and-go).

Cost: about 1-3 ms per integration step for 1000 vehicles (1000 ten-second
flights of one class take ~3 s of CPU), dominated by the airframe derivative
and the autopilot's numpy calls.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..airframes import get_airframe
from ..airframes.base import Airframe
from ..airframes.fixedwing import FixedWing
from ..airframes.ranges import DrawnAirframes, draw_airframes
from ..autopilot.fbwa import FbwaPilot
from ..autopilot.fixedwing import FixedWingAutopilot, WingGains
from ..autopilot.mission_plan import PHASE_INDEX, MissionPlan, MissionProgress
from ..autopilot.rotor_missions import estimated_time as rotor_time
from ..autopilot.rotor_missions import rotor_mission, vehicle_envelope
from ..autopilot.rotorcraft import RotorcraftAutopilot
from ..autopilot.shaping import wrap
from ..autopilot.wing_missions import estimated_time as wing_time
from ..autopilot.wing_missions import speed_map, wing_mission
from ..integrate import rollout
from ..trajectory import TrajectoryBatch
from ..wind import WindField, calm, navigation_error, random_wind

WARMUP_S = 3.0
STARTS: tuple[str, ...] = ("random", "beginning")
# standard deviations of a randomised rotorcraft's position (m) and velocity (m/s) estimate errors
NAV_POSITION_SIGMA = (0.1, 0.5)
NAV_VELOCITY_SIGMA = (0.03, 0.12)
# "random": every flight draws its own airframe (sim.airframes.ranges); "reference": the paper's constants
AIRFRAME_MODES: tuple[str, ...] = ("random", "reference")
# (largest mean wind m/s, gust standard deviation m/s) per airframe. The reference quadcopter's
# linear drag (k_v/m = 1/s) makes every m/s of wind cost ~6 deg of tilt, so it gets less.
WIND_LIMITS: dict[str, tuple[float, float]] = {
    "quadcopter": (3.0, 0.6),
    "helicopter": (6.0, 1.0),
    "fixed-wing": (6.0, 1.0),
}



def _start_points(times: list[np.ndarray], holds: np.ndarray, seconds: float,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random mission point per vehicle: (leg index, fraction flown, holding?, hold time left)."""
    n = len(times)
    leg = np.zeros(n, int)
    frac = np.zeros(n)
    holding = np.zeros(n, bool)
    left = np.zeros(n)
    for i, est in enumerate(times):
        total = float(est.sum())
        tau = rng.uniform(0.0, max(total - seconds, 0.2 * total))
        cum = np.cumsum(est)
        k = int(min(np.searchsorted(cum, tau, side="right"), len(est) - 1))
        into = tau - (cum[k] - est[k])
        hold = holds[i, k] if np.isfinite(holds[i, k]) else 0.0
        flying = max(est[k] - hold - 1.0, 1e-6)
        leg[i] = k
        if into < flying:
            frac[i] = into / flying
        else:
            holding[i] = True
            left[i] = max(est[k] - into, 0.0) if np.isfinite(holds[i, k]) else np.inf
    return leg, frac, holding, left


def _leg_geometry(plan: MissionPlan, leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rows = np.arange(len(plan))
    prev = np.where((leg > 0)[:, None], plan.target[rows, np.maximum(leg - 1, 0)], plan.start)
    return prev, plan.target[rows, leg]


def _rotor_start(plan: MissionPlan, pr: MissionProgress, frac: np.ndarray, face: np.ndarray,
                 yaw_fixed: np.ndarray) -> np.ndarray:
    """Consistent states on the sampled legs: on the line at the leg speed, or still at a hold point."""
    prev, tgt = _leg_geometry(plan, pr.leg)
    d = tgt - prev
    length = np.linalg.norm(d, axis=1)
    unit = d / np.maximum(length, 1e-6)[:, None]
    hold = pr.holding[:, None]
    x = np.zeros((len(plan), 12))
    x[:, 0:3] = np.where(hold, tgt, prev + frac[:, None] * d)
    to_go = (1.0 - frac) * length
    speed = np.minimum(pr.value(plan.speed), np.sqrt(2.0 * 1.2 * to_go))
    speed = np.where(pr.holding | (length < 1e-3), 0.0, speed)
    x[:, 3:6] = unit * speed[:, None]
    x[:, 5] = np.clip(x[:, 5], -3.0, 2.0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    x[:, 8] = np.where(face & (np.hypot(d[:, 0], d[:, 1]) > 3.0), heading, yaw_fixed)
    return x


def _wing_start(plan: MissionPlan, pr: MissionProgress, frac: np.ndarray, ap: FixedWingAutopilot,
                wind_mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Consistent airborne states: on the leg (its heading, climb angle and airspeed) or on the
    loiter circle in a steady banked turn."""
    prev, tgt = _leg_geometry(plan, pr.leg)
    n = len(plan)
    d = tgt - prev
    horiz = np.hypot(d[:, 0], d[:, 1])
    speed = pr.value(plan.speed)
    radius = pr.value(plan.radius)
    circling = pr.holding & (radius > 0)
    x = np.zeros((n, 12))
    # on the leg
    x[:, 0:3] = prev + frac[:, None] * d
    heading = np.where(horiz > 1.0, np.arctan2(d[:, 1], d[:, 0]), rng.uniform(-np.pi, np.pi, n))
    gamma = np.where(horiz > 1.0, np.clip(np.arctan2(-d[:, 2], np.maximum(horiz, 1e-6)),
                                          -np.radians(8), np.radians(12)), 0.0)
    roll = np.zeros(n)
    # on the circle
    ang = rng.uniform(-np.pi, np.pi, n)
    lam = pr.value(plan.direction)
    r_safe = np.maximum(radius, 1.0)
    on_circle = tgt + np.stack([r_safe * np.cos(ang), r_safe * np.sin(ang), np.zeros(n)], axis=1)
    x[:, 0:3] = np.where(circling[:, None], on_circle, x[:, 0:3])
    heading = np.where(circling, ang + lam * 0.5 * np.pi, heading)
    gamma = np.where(circling, 0.0, gamma)
    roll = np.where(circling, lam * np.arctan(speed**2 / (9.81 * r_safe)), roll)
    holding_straight = pr.holding & ~circling
    x[:, 0:3] = np.where(holding_straight[:, None], tgt, x[:, 0:3])

    air = speed[:, None] * np.stack([np.cos(gamma) * np.cos(heading), np.cos(gamma) * np.sin(heading),
                                     -np.sin(gamma)], axis=1)
    x[:, 3:6] = air + wind_mean
    alpha = ap.alpha_for_lift(speed, np.cos(gamma) / np.cos(roll))
    x[:, 6] = roll
    x[:, 7] = gamma + alpha
    x[:, 8] = wrap(heading)
    turn = 9.81 * np.tan(roll) / speed  # steady turn: body rates of a constant yaw rate
    x[:, 10] = turn * np.sin(roll) * np.cos(x[:, 7])
    x[:, 11] = turn * np.cos(roll) * np.cos(x[:, 7])
    return x


def _phase_names(kinds: list[str], pr: MissionProgress, turning: np.ndarray) -> list[str]:
    names = pr.phase_names()
    land = PHASE_INDEX["land"]
    codes = pr.value(pr.plan.phase)
    for i in range(len(names)):
        if pr.holding[i] and codes[i] == land:
            names[i] = "landed"
        elif pr.leg[i] == 0 and codes[i] == PHASE_INDEX["takeoff"]:
            names[i] = "takeoff"  # idle on the ground before lift-off
        elif turning[i] and not pr.holding[i] and names[i] in ("cruise", "climb", "descent"):
            names[i] = "turn"
    return [f"mission:{k}@{p}" for k, p in zip(kinds, names, strict=True)]


@dataclass
class MissionFlight:
    """A mission batch plus what tests and plots need to check it: the plan, the leg each
    vehicle was on at each sample (and whether it was holding) and the wind it flew in."""

    batch: TrajectoryBatch
    plan: MissionPlan
    leg: np.ndarray  # (N, T) leg index at each sample
    holding: np.ndarray  # (N, T) bool
    wind: np.ndarray  # (N, T, 3) true wind at each sample, NED m/s
    wind_estimate: np.ndarray  # (N, 3) the mean wind the autopilot assumed
    drawn: DrawnAirframes | None = None  # the randomised vehicles (None: reference airframe)


class _Logged:
    """Controller wrapper that keeps the mission progress at the recorded sample times."""

    def __init__(self, ap: FixedWingAutopilot | RotorcraftAutopilot, field: WindField | None,
                 every: int, dt: float) -> None:
        self.ap, self.field, self.every, self.dt = ap, field, every, dt
        self.leg: list[np.ndarray] = []
        self.holding: list[np.ndarray] = []
        self.wind: list[np.ndarray] = []

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        u = self.ap(t, state)
        step = int(round(t / self.dt))
        if step % self.every == 0 and step // self.every == len(self.leg):
            pr = self.ap.progress
            self.leg.append(pr.leg.copy())
            self.holding.append(pr.holding.copy())
            if self.field is not None:
                self.wind.append(self.field(t))
        return u


@dataclass
class MissionSetup:
    """Everything a mission flight needs before its recorded integration (:func:`setup_missions`):
    the streaming simulator integrates it chunk by chunk, :func:`fly_missions` in one go."""

    airframe: str
    frame: Airframe
    x_start: np.ndarray  # (N, 12) state at the first recorded sample
    autopilot: FixedWingAutopilot | RotorcraftAutopilot
    recorded: WindField  # the air on the recording's clock (calm when the flight has no wind)
    wind_on: bool  # whether the dynamics feel ``recorded`` (False: still air)
    ground: Callable | None  # rotorcraft ground-contact hook
    names: list[str]  # scenario name per vehicle
    plan: MissionPlan
    field: WindField  # the whole wind record (warm-up included)
    drawn: DrawnAirframes | None
    dt: float
    every: int  # integration steps per recorded sample
    n_samples: int

    @property
    def wind(self) -> WindField | None:
        """The wind the recorded rollout is given (None: still air)."""
        return self.recorded if self.wind_on else None


def setup_missions(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                   dt: float = 0.01, wind: bool = True, start: str = "random", missions_of: str | None = None,
                   wind_scale: float = 1.0, airframes: str = "random", drawn: DrawnAirframes | None = None,
                   air: WindField | None = None) -> MissionSetup:
    """The draws and the warm-up of :func:`fly_missions` (same arguments, same ``rng`` use), stopped
    before the recorded integration. ``drawn`` (with ``airframes="random"``): the vehicles, already
    drawn, that fly these missions (a vehicle keeps its airframe, its tail rotor's trim included,
    from one mission to the next); the ``rng`` is used as when they are drawn here. ``air``: the wind
    record (:attr:`MissionSetup.field`) they fly on in, kept instead of a new one (its mean wind is the
    site's: it does not turn and change speed between one mission and the next)."""
    if n < 1 or seconds <= 0:
        raise ValueError("need n >= 1 vehicles and seconds > 0")
    if start not in STARTS:
        raise ValueError(f"start must be one of {', '.join(STARTS)}, got {start!r}")
    every = int(round(1.0 / (rate * dt)))
    if every < 1 or abs(every * rate * dt - 1.0) > 1e-9:
        raise ValueError(f"rate {rate} Hz must divide the integration rate {1.0 / dt:g} Hz")
    n_samples = max(int(round(seconds * rate)), 1)
    if airframes not in AIRFRAME_MODES:
        raise ValueError(f"airframes must be one of {', '.join(AIRFRAME_MODES)}, got {airframes!r}")
    frame = get_airframe(airframe)
    plans = missions_of or airframe
    if isinstance(get_airframe(plans), FixedWing) != isinstance(frame, FixedWing):
        raise ValueError(f"a {airframe} cannot fly {plans} missions")
    given, drawn, source = drawn, None, None
    if given is not None and (airframes != "random" or plans != airframe or given.size != n):
        raise ValueError(f"drawn airframes fly their own missions, randomised, {n} of them")
    if airframes == "random":
        air_seed = int(rng.integers(2**63))  # the airframes' own stream: plans and wind draws stay apart
        drawn = given if given is not None else draw_airframes(airframe, n, np.random.default_rng(air_seed))
        source = drawn if plans == airframe else draw_airframes(plans, n, np.random.default_rng(air_seed))
        frame = drawn.frame
    if not wind_scale >= 0.0:
        raise ValueError(f"wind_scale must be >= 0, got {wind_scale}")
    warmup = WARMUP_S if start == "random" else 0.0
    plan_seconds = max(1.3 * seconds, 60.0) + warmup
    fixed_wing = isinstance(frame, FixedWing)

    kinds, starts, legs, times, face = [], [], [], [], []
    for i in range(n):
        if fixed_wing:
            if source is None:
                kind, origin, ls = wing_mission(rng, plan_seconds)
            else:
                lim = source.limits
                kind, origin, ls = wing_mission(rng, plan_seconds, speed_map(lim["cruise_lo"][i], lim["cruise_hi"][i]),
                                                bank_scale=float(lim["bank_max"][i] / np.radians(35.0)), manual=True)
            times.append(wing_time(origin, ls))
        else:
            env = None if source is None else vehicle_envelope(source.limits["speed_max"][i],
                                                               source.limits["climb_max"][i])
            kind, origin, ls, f = rotor_mission(plans, rng, plan_seconds, env)
            times.append(rotor_time(origin, ls))
            face.append(f)
        kinds.append(kind)
        starts.append(origin)
        legs.append(ls)
    plan = MissionPlan.from_legs(kinds, np.array(starts), legs)
    if start == "random":
        leg, frac, holding, left = _start_points(times, plan.hold, seconds, rng)
    else:  # mission time 0: the first guidance call starts the idle hold
        leg, frac, holding, left = np.zeros(n, int), np.zeros(n), np.zeros(n, bool), np.full(n, np.inf)
    pr = MissionProgress(plan, leg)
    pr.holding[:] = holding
    pr.hold_until[:] = np.where(holding, left, np.inf)

    max_mean, gust = WIND_LIMITS[plans] if source is None else (source.limits["wind_max"], source.limits["gust_max"])
    field: WindField = (random_wind(n, warmup + seconds + 1.0, rng, max_mean, gust).scaled(wind_scale) if wind
                        else calm(n, warmup + seconds + 1.0))
    if air is not None and wind:
        if air.mean.shape[0] != n:
            raise ValueError(f"the air given holds {air.mean.shape[0]} vehicles' wind, not {n}")
        field = air
    ap: FixedWingAutopilot | RotorcraftAutopilot
    if fixed_wing:
        gains = None if drawn is None else replace(WingGains(), bank_max=drawn.limits["bank_max"], lift_on_reference=True)
        pilot = None if drawn is None else FbwaPilot.for_vehicles(plan, drawn.limits)  # FBWA on the stick legs
        ap = FixedWingAutopilot(frame, pr, wind_estimate=field.mean, gains=gains, pilot=pilot)
        x0 = _wing_start(plan, pr, frac, ap, field.mean, rng)
    else:
        face_arr = np.array(face, bool)
        yaw_fixed = rng.uniform(-np.pi, np.pi, n)
        x0 = _rotor_start(plan, pr, frac, face_arr, yaw_fixed)
        # standing on the ground: the idle leg, or after touchdown (holding on the landing leg)
        parked = (pr.leg == 0) | (pr.holding & (pr.leg == plan.n_legs - 1))
        nav = None
        if drawn is not None:  # GPS/EKF wander of the position and velocity estimate (mission clock)
            nav_rng = np.random.default_rng([air_seed, 1])
            nav = navigation_error(n, warmup + seconds + 1.0, nav_rng, nav_rng.uniform(*NAV_POSITION_SIGMA, n),
                                   nav_rng.uniform(*NAV_VELOCITY_SIGMA, n))
        ap = RotorcraftAutopilot(frame, pr, face_arr, x0[:, 8], wind_estimate=field.mean, parked=parked,
                                 limits=None if drawn is None else drawn.limits, nav_error=nav)
    ground = None if fixed_wing else ap.ground

    warm_steps = int(round(warmup / dt))
    if warm_steps:
        warm = rollout(frame, x0, ap, dt=dt, n_samples=2, sample_every=warm_steps,
                       wind=field if wind else None, ground=ground)
        x_start = np.array(warm.states[:, -1])
        if fixed_wing:
            course = np.arctan2(x_start[:, 4], x_start[:, 3])
            turning = np.abs(wrap(ap.course_cmd - course)) > 0.4
        else:
            turning = ap.face & (np.abs(wrap(ap.yaw_ref - x_start[:, 8])) > 0.4)
    else:
        x_start, turning = x0, np.zeros(n, bool)
    names = _phase_names(kinds, pr, turning)

    ap.t_offset = warmup
    recorded = field.shifted(warmup)
    return MissionSetup(airframe, frame, x_start, ap, recorded, wind, ground, names, plan, field, drawn, dt,
                        every, n_samples)


def fly_missions(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                 dt: float = 0.01, wind: bool = True, start: str = "random", missions_of: str | None = None,
                 wind_scale: float = 1.0, airframes: str = "random") -> MissionFlight:
    """:func:`mission_batch` with the mission bookkeeping kept (see :class:`MissionFlight`).

    ``missions_of`` draws the missions and the wind as for that airframe (same kind:
    rotorcraft or fixed-wing), so two airframes given equal ``rng`` states fly the very
    same plans in the same air: twin flights (with randomised airframes the plans and wind
    follow that class's vehicles drawn from the same random state). ``wind_scale``
    multiplies the whole wind (mean and gusts). ``airframes``: one of :data:`AIRFRAME_MODES`.
    """
    su = setup_missions(airframe, n, seconds, rate, rng, dt=dt, wind=wind, start=start, missions_of=missions_of,
                        wind_scale=wind_scale, airframes=airframes)
    logged = _Logged(su.autopilot, su.recorded, su.every, dt)
    run = rollout(su.frame, su.x_start, logged, dt=dt, n_samples=su.n_samples, sample_every=su.every,
                  wind=su.wind, ground=su.ground)
    batch = TrajectoryBatch(
        airframe=airframe, time=run.time, states=np.ascontiguousarray(run.states),
        derivatives=np.ascontiguousarray(run.derivatives), scenarios=su.names,
        controls=np.ascontiguousarray(run.controls), params=su.frame.params.as_dict(),
        airframe_params=None if su.drawn is None else su.drawn.record(),
    )
    return MissionFlight(batch, su.plan, np.stack(logged.leg, axis=1), np.stack(logged.holding, axis=1),
                         np.stack(logged.wind, axis=1), su.field.mean, su.drawn)


def mission_batch(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                  dt: float = 0.01, wind: bool = True, start: str = "random",
                  airframes: str = "random") -> TrajectoryBatch:
    """N closed-loop mission flights of one airframe, ``seconds`` long, sampled at ``rate`` Hz.

    ``rate`` must divide 1/dt (100 Hz at dt = 0.01 records every step). ``wind`` turns on a
    seeded mean wind and gusts per vehicle (:mod:`sim.wind`). ``start`` is "random" (a random
    phase of each mission, after a warm-up) or "beginning" (whole flights from mission time 0).
    ``airframes`` "random" (default: each flight its own vehicle, :mod:`sim.airframes.ranges`) or
    "reference" (the paper's constants). Deterministic for a given ``rng`` state.
    """
    return fly_missions(airframe, n, seconds, rate, rng, dt=dt, wind=wind, start=start, airframes=airframes).batch
