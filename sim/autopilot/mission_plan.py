"""Missions as padded leg tables, and the vectorised tracker that steps through them.

A mission is a list of legs; each leg flies to a target point (NED) at a speed,
then optionally holds there (rotorcraft: hover, possibly panning in yaw;
fixed-wing: circles of a given radius). A rotorcraft ``althold`` leg is a spell of
ALT_HOLD pilot input instead (:mod:`sim.autopilot.althold`): it starts at once and
lasts its ``hold`` seconds wherever the vehicle drifts. N missions of different lengths are
padded into (N, K) arrays so one autopilot call serves the whole batch with no
Python loop over vehicles. The last leg of every mission holds forever.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Phase labels of legs, used in scenario names: "hold"/"loiter" replace a leg's phase while holding,
# and the scenario namer adds "landed" (holding after a landing) and "turn" (big heading change).
PHASES: tuple[str, ...] = (
    "takeoff", "climb", "cruise", "descent", "hold", "land", "turn",
    "launch", "loiter", "approach", "flare", "goaround", "althold",
)
PHASE_INDEX: dict[str, int] = {name: i for i, name in enumerate(PHASES)}


@dataclass
class Leg:
    """One leg of one mission, before batching."""

    target: tuple[float, float, float]  # NED m
    speed: float  # m/s along the leg (ground speed for rotorcraft, airspeed for fixed-wing)
    phase: str  # what the vehicle is doing on the way (see PHASES)
    hold: float = 0.0  # s spent at the target after reaching it; 0 flies through, inf stays
    radius: float = 0.0  # fixed-wing loiter radius while holding, m
    direction: float = 1.0  # fixed-wing loiter sense: +1 clockwise seen from above, -1 counter
    yaw_rate: float = 0.0  # rotorcraft yaw pan rate while holding, rad/s (inspection)
    # a pilot's stick spell instead of autopilot guidance (empty: an autopilot leg). Its values are the
    # pilot model's: ALT_HOLD (rotorcraft althold legs, sim.autopilot.althold) lean 0..1 of the lean
    # limit, its direction from the nose (rad; nan: brake against the ground velocity with up to that
    # lean), throttle -1..1 of the pilot's descent/climb rate, yaw -1..1 of the pilot yaw rate; FBWA
    # (fixed-wing, sim.autopilot.fbwa.StickLeg) duration, roll, pitch, throttle, ramp, hold height
    stick: tuple[float, ...] = ()


def estimated_leg_times(start: np.ndarray, legs: list[Leg], horizontal: bool = False,
                        min_speed: float = 0.0) -> np.ndarray:
    """Rough seconds each leg takes (distance / speed + hold + 1 s), for choosing a start phase.

    ``horizontal`` measures only the horizontal distance (a fixed-wing's climbs cost no extra
    time at its airspeed); ``min_speed`` keeps slow legs (vertical creeps) finite.
    """
    out = []
    prev = np.asarray(start, float)
    for leg in legs:
        tgt = np.asarray(leg.target, float)
        hold = leg.hold if np.isfinite(leg.hold) else 0.0
        d = tgt - prev
        dist = np.hypot(d[0], d[1]) if horizontal else np.linalg.norm(d)
        out.append(dist / max(leg.speed, min_speed) + hold + 1.0)
        prev = tgt
    return np.array(out)


@dataclass
class MissionPlan:
    """N missions padded to K legs; row n is vehicle n."""

    kinds: list[str]
    start: np.ndarray  # (N, 3) where leg 0 begins (for leg geometry)
    target: np.ndarray  # (N, K, 3)
    speed: np.ndarray  # (N, K)
    hold: np.ndarray  # (N, K)
    radius: np.ndarray  # (N, K)
    direction: np.ndarray  # (N, K)
    yaw_rate: np.ndarray  # (N, K)
    phase: np.ndarray  # (N, K) int index into PHASES
    n_legs: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (N,) real legs per mission
    stick: np.ndarray | None = None  # (N, K, F) pilot sticks (Leg.stick, zeros on autopilot legs); None: none
    manual: np.ndarray | None = None  # (N, K) bool: a pilot's stick leg; None with ``stick``

    @classmethod
    def from_legs(cls, kinds: list[str], starts: np.ndarray, legs: list[list[Leg]]) -> MissionPlan:
        """Pad per-vehicle leg lists; the last leg of each is made to hold forever."""
        n = len(legs)
        k = max(len(ls) for ls in legs)
        target = np.zeros((n, k, 3))
        speed = np.zeros((n, k))
        hold = np.zeros((n, k))
        radius = np.zeros((n, k))
        direction = np.ones((n, k))
        yaw_rate = np.zeros((n, k))
        phase = np.zeros((n, k), int)
        width = max(len(leg.stick) for ls in legs for leg in ls)
        stick = np.zeros((n, k, width)) if width else None
        manual = np.zeros((n, k), bool) if width else None
        for i, ls in enumerate(legs):
            padded = ls + [ls[-1]] * (k - len(ls))
            for j, leg in enumerate(padded):
                target[i, j] = leg.target
                speed[i, j] = leg.speed
                hold[i, j] = leg.hold
                radius[i, j] = leg.radius
                direction[i, j] = leg.direction
                yaw_rate[i, j] = leg.yaw_rate
                phase[i, j] = PHASE_INDEX[leg.phase]
                if stick is not None and leg.stick:
                    stick[i, j, :len(leg.stick)] = leg.stick
                    manual[i, j] = True
            hold[i, len(ls) - 1:] = np.inf
        return cls(list(kinds), np.asarray(starts, float), target, speed, hold, radius,
                   direction, yaw_rate, phase, np.array([len(ls) for ls in legs]), stick, manual)

    def __len__(self) -> int:
        return self.target.shape[0]

    @property
    def n_max(self) -> int:
        return self.target.shape[1]


@dataclass
class CurrentLegs:
    """Each vehicle's current leg, gathered from the plan once per leg change (not per step)."""

    leg: np.ndarray  # (N,) the leg indices these rows were gathered for
    target: np.ndarray  # (N, 3)
    prev: np.ndarray  # (N, 3) start of the leg
    unit: np.ndarray  # (N, 3) unit vector along the leg (0 for a zero-length leg)
    length: np.ndarray  # (N,)
    length_h: np.ndarray  # (N,) horizontal length
    unit_h: np.ndarray  # (N, 2) unit vector along the horizontal leg (0 if it has none)
    heading: np.ndarray  # (N,) direction of the horizontal leg, rad
    speed: np.ndarray
    hold: np.ndarray
    radius: np.ndarray
    direction: np.ndarray
    yaw_rate: np.ndarray


class MissionProgress:
    """Which leg each vehicle is on, and whether it is holding at that leg's target.

    ``update`` depends only on the time it is given, so calling it twice at
    the same ``t`` (or from a controller evaluated more than once per step)
    changes nothing the second time.
    """

    def __init__(self, plan: MissionPlan, leg: np.ndarray | None = None) -> None:
        self.plan = plan
        n = len(plan)
        self.rows = np.arange(n)
        self.leg = np.zeros(n, int) if leg is None else np.asarray(leg, int).copy()
        self.holding = np.zeros(n, bool)
        self.hold_until = np.full(n, np.inf)
        self._current: CurrentLegs | None = None
        self._start_leg: np.ndarray | None = None  # (N,) leg whose start point is overridden (-1: none)
        self._start_pos = np.zeros((n, 3))

    def current(self) -> CurrentLegs:
        """The current legs' data; recomputed only when some vehicle has changed leg."""
        c = self._current
        if c is not None and np.array_equal(c.leg, self.leg):
            return c
        p = self.plan
        tgt, prev = self.target(), self.previous()
        d = tgt - prev
        length = np.sqrt(np.sum(d * d, axis=1))
        unit = d / np.maximum(length, 1e-9)[:, None]
        unit[length < 1e-9] = 0.0
        j = self.leg
        length_h = np.hypot(d[:, 0], d[:, 1])
        unit_h = d[:, :2] / np.maximum(length_h, 1e-9)[:, None]
        unit_h[length_h < 1e-9] = 0.0
        self._current = c = CurrentLegs(
            leg=j.copy(), target=tgt, prev=prev, unit=unit, length=length,
            length_h=length_h, unit_h=unit_h, heading=np.arctan2(d[:, 1], d[:, 0]),
            speed=p.speed[self.rows, j], hold=p.hold[self.rows, j], radius=p.radius[self.rows, j],
            direction=p.direction[self.rows, j], yaw_rate=p.yaw_rate[self.rows, j])
        return c

    def target(self) -> np.ndarray:
        return self.plan.target[self.rows, self.leg]

    def previous(self) -> np.ndarray:
        """Start point of the current leg: the previous target, or the mission start (or where
        :meth:`start_leg_at` put it)."""
        prev = self.plan.target[self.rows, np.maximum(self.leg - 1, 0)]
        prev = np.where((self.leg > 0)[:, None], prev, self.plan.start)
        if self._start_leg is not None:
            prev = np.where((self.leg == self._start_leg)[:, None], self._start_pos, prev)
        return prev

    def start_leg_at(self, mask: np.ndarray, pos: np.ndarray) -> None:
        """The current legs of the ``mask`` vehicles start from ``pos`` (N, 3) rather than the
        previous target: after an ALT_HOLD spell the vehicle is wherever the wind and the pilot
        took it, and the leg that follows (RTL) flies from there."""
        if self._start_leg is None:
            self._start_leg = np.full(len(self.rows), -1)
        self._start_leg[mask] = self.leg[mask]
        self._start_pos[mask] = pos[mask]
        self._current = None

    def value(self, table: np.ndarray, offset: int = 0) -> np.ndarray:
        """Per-vehicle entry of an (N, K) table at the current leg (+ offset, clipped)."""
        j = np.clip(self.leg + offset, 0, self.plan.n_max - 1)
        return table[self.rows, j]

    def update(self, t: float, reached: np.ndarray) -> None:
        """Start holding where a target is reached; move on when the hold time is over."""
        new = reached & ~self.holding
        if new.any():
            self.holding |= new
            self.hold_until[new] = t + self.value(self.plan.hold)[new]
        done = self.holding & (t >= self.hold_until) & (self.leg < self.plan.n_max - 1)
        if done.any():
            self.leg[done] += 1
            self.holding[done] = False
            self.hold_until[done] = np.inf

    def phase_names(self) -> list[str]:
        """Current phase of each vehicle, for scenario names."""
        codes = self.value(self.plan.phase)
        names = [PHASES[c] for c in codes]
        for i in np.flatnonzero(self.holding):
            if names[i] != "althold":
                names[i] = "loiter" if self.plan.radius[i, self.leg[i]] > 0 else "hold"
        return names
