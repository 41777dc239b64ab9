"""ArduPlane FBWA for the fixed-wing autopilot, and the pilot who flies it.

FBWA (ArduPlane ``mode_fbwa.cpp``): the roll stick commands a bank angle up to the
bank limit (``ROLL_LIMIT_DEG``, the vehicle's own 35-55 deg), the pitch stick a pitch
angle between ``PTCH_LIM_MIN_DEG`` (-25 deg default) and ``PTCH_LIM_MAX_DEG`` (+20 deg),
and the throttle stick the throttle directly (``THR_MIN`` 0 to ``THR_MAX`` 100 %, no
airspeed control). Centred sticks hold wings level and pitch 0, less ``STAB_PITCH_DOWN``
(2 deg) scaled by how far the throttle is below ``TRIM_THROTTLE``
(``Plane::adjust_nav_pitch_throttle``). Stall prevention (``STALL_PREVENTION`` = 1,
``Plane::update_load_factor``): with r = airspeed / ``AIRSPEED_MIN`` the bank is held
within acos(1 / r^2), never under 25 deg, and within 25 deg when r <= 1. The autopilot
turns these targets into surfaces through its rate- and acceleration-limited bank and
pitch references and its throttle slew limit, with the rudder coordinating as in AUTO.

The stick inputs come from the mission (:class:`StickLeg`: spells of 1-10 s of bank,
pitch and throttle, gentle or brisk); :class:`FbwaPilot` plays them and, as a real
pilot does, keeps the plane flying: more throttle and the nose down when slow, less
throttle and the nose up when fast, a climb when low, a descent when high, a turn back
when far from the field. All per vehicle, vectorised over N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .mission_plan import Leg, MissionPlan, MissionProgress
from .shaping import clip, wrap


class FixedWingAutopilot(Protocol):
    """What the pilot reads from the fixed-wing autopilot that flies his sticks
    (:class:`sim.autopilot.fixedwing.FixedWingAutopilot`; named here, not imported: that
    module imports this one)."""

    P: Any  # the airframe's parameters
    progress: MissionProgress
    k_prop: np.ndarray
    throttle: np.ndarray
    bank_ref: np.ndarray | None

    def alpha_for_lift(self, airspeed: np.ndarray, load: np.ndarray) -> np.ndarray: ...

G0 = 9.81
DEG = np.pi / 180.0
PTCH_LIM_MAX = 20.0 * DEG  # PTCH_LIM_MAX_DEG default
PTCH_LIM_MIN = -25.0 * DEG  # PTCH_LIM_MIN_DEG default
STAB_PITCH_DOWN = 2.0 * DEG  # STAB_PITCH_DOWN default
STALL_ROLL_FLOOR = 25.0 * DEG  # the bank stall prevention always allows
IDLE, FULL = -1.0, 2.0  # StickLeg.throttle values for idle and full throttle


@dataclass
class StickLeg(Leg):
    """A spell of FBWA flight: the pilot moves the sticks to these positions (taking ``ramp`` s)
    and holds them for ``duration`` s. ``throttle`` is the pilot's intent: a fraction 0..1 of the
    plane's speed range (he sets the throttle that holds that speed), or :data:`IDLE` / :data:`FULL`.
    ``hold_height``: the pilot works the pitch stick to keep his height instead of holding it."""

    duration: float = 1.0
    roll: float = 0.0  # roll stick -1..1 (+: right)
    pitch: float = 0.0  # pitch stick -1..1 (+: nose up)
    throttle: float = 0.5
    ramp: float = 0.2
    hold_height: bool = False

    def __post_init__(self) -> None:  # the plan's stick table carries them (MissionPlan.stick)
        self.stick = (self.duration, self.roll, self.pitch, self.throttle, max(self.ramp, 0.02),
                      float(self.hold_height))


@dataclass(frozen=True)
class PilotLimits:
    """Where the pilot keeps the plane (m, m/s multiples, s)."""

    height: tuple[float, float] = (30.0, 150.0)  # safe band; corrections start 10-15 m inside it
    radius: float = 600.0  # m from the field; turns back early enough to stay inside it
    slow: float = 1.25  # x stall: add throttle, nose down (predicted airspeed); done at 1.45 x stall
    fast: float = 0.92  # x top speed: throttle back, nose up; done at 0.85
    look_ahead: float = 2.5  # s the pilot anticipates height and airspeed
    period: float = 0.1  # s between the pilot's decisions (his reaction time)


class FbwaPilot:
    """Stick spells per vehicle (the plan's stick table) and the pilot's corrections; the autopilot asks it
    for FBWA bank, pitch and throttle targets of the vehicles on a stick leg."""

    def __init__(self, plan: MissionPlan, stall: np.ndarray, top_speed: np.ndarray, bank_max: np.ndarray,
                 limits: PilotLimits | None = None) -> None:
        if plan.stick is None or plan.manual is None:
            raise ValueError("the plan has no stick legs")
        n = len(plan)
        self.manual = plan.manual
        self.table = plan.stick  # duration, roll, pitch, throttle, ramp, hold_height (StickLeg.stick)
        self.stall = np.asarray(stall, float)
        self.top = np.asarray(top_speed, float)
        self.bank_max = np.asarray(bank_max, float)
        self.airspeed_min = 1.2 * self.stall  # AIRSPEED_MIN for stall prevention
        self.lim = limits or PilotLimits()
        self.rows = np.arange(n)
        self.clock_leg = np.full(n, -1)
        self.clock_t0 = np.zeros(n)
        self.h_hold = np.zeros(n)
        self.sticks = np.zeros((n, 3))  # roll, pitch, throttle as the pilot holds them
        self.slow = np.zeros(n, bool)
        self.fast = np.zeros(n, bool)
        self.low = np.zeros(n, bool)
        self.high = np.zeros(n, bool)
        self.far = np.zeros(n, bool)
        self.want = np.zeros((n, 3))  # where the pilot is moving the sticks to
        self.stick_rate = np.ones(n)  # stick travel per second
        self.v_last = np.zeros(n)
        self.v_dot = np.zeros(n)
        self.t_last = 0.0  # time of the last decision
        self.t_decide = -np.inf  # time of the next decision
        self._new_spell = False
        self._legs: object = None  # the progress's current legs the next two were gathered for
        self._manual = np.zeros(n, bool)
        self._duration = np.zeros(n)
        self.active = np.zeros(n, bool)  # vehicles that were in FBWA at the last call
        self.trim: np.ndarray | None = None  # TRIM_THROTTLE per vehicle (set on the first call)
        self.targets: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the last FBWA targets

    @classmethod
    def for_vehicles(cls, plan: MissionPlan, limits: dict[str, np.ndarray]) -> FbwaPilot | None:
        """The pilot of drawn vehicles (``DrawnAirframes.limits``); None when no mission has a stick leg."""
        if plan.manual is None:
            return None
        return cls(plan, limits["stall"], limits["cruise_hi"], limits["bank_max"])

    def spells(self, t: float, pr: MissionProgress, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(on a stick leg, its spell is over) per vehicle; starts the spell clock of a new stick leg."""
        c = pr.current()  # gathered again only when a vehicle changes leg
        if c is not self._legs:
            self._legs, self._manual, self._duration = c, self.manual[self.rows, c.leg], self.table[self.rows, c.leg, 0]
        manual = self._manual
        if not manual.any():
            return manual, manual
        new = manual & (pr.leg != self.clock_leg)
        if new.any():
            self._new_spell = True
            self.clock_leg = np.where(new, pr.leg, self.clock_leg)
            self.clock_t0 = np.where(new, t, self.clock_t0)
            lo, hi = self.lim.height
            self.h_hold = np.where(new, clip(-x[:, 2], lo + 25.0, hi - 25.0), self.h_hold)
        over = manual & (t - self.clock_t0 >= self._duration)
        return manual, over

    def trim_throttle(self, ap: FixedWingAutopilot) -> np.ndarray:
        """TRIM_THROTTLE: the throttle of level flight at the plane's trim airspeed."""
        if self.trim is None:
            v_trim = np.asarray(ap.P.trim_airspeed, float) + np.zeros_like(self.stall)
            self.trim = np.maximum(self.level_throttle(ap, v_trim, np.zeros_like(v_trim)), 0.05)
        return self.trim

    def level_throttle(self, ap: FixedWingAutopilot, airspeed: np.ndarray, climb: np.ndarray) -> np.ndarray:
        """Throttle that holds ``airspeed`` on a climb angle ``climb`` (the pilot knows his plane)."""
        P = ap.P
        alpha = ap.alpha_for_lift(airspeed, np.cos(climb))
        thrust = 0.5 * P.rho * P.S * airspeed**2 * (P.CD0 + P.CD_alpha * alpha) + P.m * G0 * np.sin(climb)
        return np.sqrt(clip(thrust, 0.0, ap.k_prop) / ap.k_prop)

    def commands(self, ap: FixedWingAutopilot, t: float, x: np.ndarray,
                 airspeed: np.ndarray) -> tuple[np.ndarray, ...]:
        """(manual, bank, pitch, throttle) targets: FBWA for the vehicles on a stick leg (when
        none is, only ``manual``, the rest None). The pilot decides, moves the sticks and FBWA turns
        them into targets every :attr:`PilotLimits.period` s (his reaction time; RC frames come faster,
        but the autopilot's shaped references smooth the steps) and when a spell starts."""
        manual, _ = self.spells(t, ap.progress, x)
        if not manual.any():
            self.active = manual
            return manual, None, None, None
        entered = manual & ~self.active
        if entered.any():  # take over the sticks where AUTO left the plane: wings and throttle as they are
            throttle = ap.throttle if ap.bank_ref is not None else self.trim_throttle(ap)  # (starting in FBWA)
            self.sticks = np.where(entered[:, None], np.stack(
                [clip(x[:, 6] / self.bank_max, -1, 1), np.zeros_like(airspeed), throttle], axis=1), self.sticks)
            self.want = np.where(entered[:, None], self.sticks, self.want)
            for flag in (self.slow, self.fast, self.low, self.high, self.far):
                flag &= ~entered
            self.v_last = np.where(entered, airspeed, self.v_last)
            self.v_dot = np.where(entered, 0.0, self.v_dot)
        self.active = manual
        if self._new_spell or t >= self.t_decide - 1e-9 or self.targets is None:
            elapsed = min(t - self.t_last, self.lim.period)
            self.decide(ap, t, x, airspeed)
            move = (elapsed * self.stick_rate)[:, None]
            self.sticks = self.sticks + clip(self.want - self.sticks, -move, move)
            self.targets = self.fbwa_targets(ap, self.sticks, airspeed)
        return (manual, *self.targets)

    def decide(self, ap: FixedWingAutopilot, t: float, x: np.ndarray, airspeed: np.ndarray) -> None:
        """The pilot's wish for the sticks: the spell's, unless the plane is slow, fast, low, high or far."""
        pr, lim = ap.progress, self.lim
        spell = self.table[self.rows, pr.leg]
        V = airspeed
        since = t - self.t_last
        if since > 0.0:  # airspeed trend, smoothed over ~1 s (gusts)
            self.v_dot += (since / (1.0 + since)) * ((V - self.v_last) / since - self.v_dot)
        self.v_last, self.t_last = np.array(V), t
        self.t_decide, self._new_spell = t + lim.period, False
        h = -x[:, 2]
        climb_rate = -x[:, 5]
        h_ahead = h + lim.look_ahead * climb_rate
        v_slow = V + lim.look_ahead * np.minimum(self.v_dot, 0.0)
        v_fast = V + lim.look_ahead * np.maximum(self.v_dot, 0.0)
        lo, hi = lim.height
        self.low = (self.low | (h_ahead < lo + 12.0)) & (h < lo + 30.0)
        self.high = (self.high | (h_ahead > hi - 12.0)) & (h > hi - 30.0)
        self.slow = (self.slow | (v_slow < lim.slow * self.stall)) & (V < 1.45 * self.stall)
        self.fast = (self.fast | (v_fast > lim.fast * self.top)) & (V > 0.85 * self.top)
        home = pr.target()  # a stick leg's target is the pilot's field
        dx, dy = home[:, 0] - x[:, 0], home[:, 1] - x[:, 1]
        to_home = wrap(np.arctan2(dy, dx) - np.arctan2(x[:, 4], x[:, 3]))
        turn = V * V / (G0 * np.tan(0.9 * self.bank_max))  # radius of his turn back
        turn_back = np.maximum(lim.radius - 2.0 * turn - 60.0, 150.0)
        self.far = (self.far | (np.hypot(dx, dy) > turn_back)) & (np.abs(to_home) > 20.0 * DEG)

        # what the spell asks for: its sticks, or the pitch that holds the height; the throttle that
        # holds the wanted airspeed on the climb the pitch gives (or idle / full)
        roll_w, pitch_w, thr_i = spell[:, 1], spell[:, 2], spell[:, 3]
        v_want = 1.35 * self.stall + clip(thr_i, 0.0, 1.0) * 0.95 * (self.top - 1.35 * self.stall)
        alpha_level = ap.alpha_for_lift(V, 1.0 / np.maximum(np.cos(x[:, 6]), 0.5))
        gamma_hold = clip(0.04 * (self.h_hold - h) - 0.15 * climb_rate / np.maximum(V, 1.0), -8 * DEG, 8 * DEG)
        pitch_w = np.where(spell[:, 5] > 0.5, (alpha_level + gamma_hold) / PTCH_LIM_MAX, pitch_w)
        intended = np.where(pitch_w > 0, pitch_w * PTCH_LIM_MAX, -pitch_w * PTCH_LIM_MIN) - alpha_level
        thr_w = self.level_throttle(ap, v_want, clip(intended, -10 * DEG, 15 * DEG))
        thr_w = np.where(thr_i <= IDLE, 0.0, np.where(thr_i >= FULL, 1.0, thr_w))
        rate = 1.0 / np.maximum(spell[:, 4], 0.02)  # stick travel per second (0 ramp off the stick legs)

        # the pilot keeps it flying
        worried = self.low | self.high | self.slow | self.fast | self.far
        if worried.any():
            level = alpha_level / PTCH_LIM_MAX
            roll_w = np.where(self.far, np.sign(to_home) * 0.9, roll_w)
            pitch_w = np.where(self.low, level + 0.4, np.where(self.high, level - 0.35, pitch_w))
            thr_w = np.where(self.low, np.maximum(thr_w, 0.8), np.where(self.high, np.minimum(thr_w, 0.3), thr_w))
            pitch_w = np.where(self.slow, np.minimum(pitch_w, level + np.where(self.low, 0.1, -0.25)), pitch_w)
            thr_w = np.where(self.slow, 1.0, thr_w)
            pitch_w = np.where(self.fast, np.maximum(pitch_w, level + np.where(self.high, 0.0, 0.3)), pitch_w)
            thr_w = np.where(self.fast & ~self.slow, 0.0, thr_w)
            roll_w = np.where(self.slow | self.low, clip(roll_w, -0.4, 0.4), roll_w)
            rate = np.where(worried, np.maximum(rate, 2.5), rate)
        self.want = np.stack([clip(roll_w, -1, 1), clip(pitch_w, -1, 1), clip(thr_w, 0, 1)], axis=1)
        self.stick_rate = rate

    def fbwa_targets(self, ap: FixedWingAutopilot, sticks: np.ndarray,
                     airspeed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ArduPlane's FBWA from stick positions: (bank, pitch, throttle)."""
        roll_s, pitch_s, throttle = sticks[:, 0], sticks[:, 1], sticks[:, 2]
        bank = roll_s * self.bank_max
        r = airspeed / self.airspeed_min  # stall prevention: the load the airspeed allows
        allowed = np.where(r > 1.0, np.maximum(np.arccos(clip(1.0 / (r * r), 0.0, 1.0)), STALL_ROLL_FLOOR),
                           STALL_ROLL_FLOOR)
        allowed = np.minimum(allowed, self.bank_max)
        bank = clip(bank, -allowed, allowed)
        pitch = np.where(pitch_s > 0, pitch_s * PTCH_LIM_MAX, -pitch_s * PTCH_LIM_MIN)
        trim = self.trim_throttle(ap)
        pitch = pitch - STAB_PITCH_DOWN * clip((trim - throttle) / trim, 0.0, 1.0)
        pitch = clip(pitch, PTCH_LIM_MIN, PTCH_LIM_MAX)
        return bank, pitch, throttle
