"""ALT_HOLD for rotorcraft (multirotor and helicopter): the pilot flies the attitude, the autopilot
holds the height; vectorised over N vehicles, used by :class:`sim.autopilot.rotorcraft.RotorcraftAutopilot`
on a mission's ``althold`` legs.

As ArduCopter's ALT_HOLD (ArduCopter/mode_althold.cpp): the roll/pitch sticks give a lean angle
(``get_pilot_desired_lean_angles``: stick deflection scaled to ANGLE_MAX, circular limit), the yaw
stick a yaw rate (``get_pilot_desired_yaw_rate``: PILOT_Y_RATE, 202.5 deg/s default in 4.x), the
throttle a climb rate (PILOT_SPEED_UP 250 / PILOT_SPEED_DN 150 cm/s defaults) that moves the
altitude target, which is held when the throttle is centred. There is no horizontal position or
velocity loop: sticks centred, the vehicle is held level and drifts with the wind, its ground
speed approaching the wind's (with the drag time constant m / k_v). The lean target goes through
the autopilot's usual attitude shaping (ATC_ACCEL_R/P/Y_MAX); a helicopter keeps its tail-rotor
roll trim (ATC_HOVR_ROL_TRM, which AC_AttitudeControl_Heli adds in every attitude mode).

The pilot (what the leg's sticks cannot know beforehand, decided on the vehicle's state):
- eases a lean stick off as the ground speed along the lean nears the vehicle's top speed
  (its WPNAV-like ``speed_max``), as one flying by eye; a drawn vehicle with little drag would
  otherwise reach tens of m/s in a 6-s burst at 45 deg;
- brakes (stick direction nan) by leaning against the ground velocity, up to the stick's lean;
- brings it back when it has drifted more than ``FAR_M`` from home: leans towards home (up to
  0.8 of the lean limit) until it is within ``NEAR_M`` and slow, then the drawn sticks go on.
The altitude target stays within ``ALTITUDE`` (a fence) and within ``LEASH_Z`` of the vehicle.

The lean target itself is shaped as ArduCopter's input shaping does (ATC_INPUT_TC, the angle
target's acceleration limited by ATC_ACCEL_R/P_MAX), starting from the tilt the position
controller had: the thrust is projected on the actual body axis, so a stepped target would
step the motors. Back under position control the pilot's last lean is handed to the velocity
loop's acceleration reference (:attr:`AltHold.left`, :attr:`AltHold.f_h`).
"""

from __future__ import annotations

import numpy as np

from .mission_plan import MissionPlan, MissionProgress
from .rotor_gains import RotorGains
from .shaping import clip, follow

DEG = np.pi / 180.0
PILOT_Y_RATE = 202.5 * DEG  # rad/s, ArduCopter 4.x default
ATC_ACCEL_Y_MAX = 270.0 * DEG  # rad/s^2, ArduCopter default (27000 cdeg/s^2): the yaw rate is scaled with a vehicle's own
PILOT_SPEED_UP = 2.5  # m/s, ArduCopter default (250 cm/s)
PILOT_SPEED_DN = 1.5  # m/s (150 cm/s)
LEAN_MIN = 5.0 * DEG  # smallest lean of a lean burst
ALTITUDE = (5.0, 60.0)  # m above the ground the altitude target is kept in (the missions' working heights)
LEASH_Z = 2.0  # m: the altitude target never runs further than this from the vehicle
K_HEIGHT = 1.0  # 1/s: altitude error -> climb rate
FAR_M, NEAR_M = 100.0, 50.0  # m from home: the pilot starts / stops bringing the vehicle back
K_PILOT = 1.5  # 1/s: the pilot's lean per m/s of ground-velocity error when braking or bringing it back
DEADBAND = 0.3  # m/s: a pilot does not chase the last few tenths of a m/s (nearly still: sticks centred)
EASE = 0.25  # a lean stick is eased off over the last quarter of the top speed...
LOOK_AHEAD_S = 0.6  # s: ...of the speed it will have this much later (the lean takes time to come off)
ATC_INPUT_TC = 0.15  # s: attitude input time constant (ArduCopter default, AC_AttitudeControl.cpp)
LEAN_RATE_MAX = 2.0  # rad/s: fastest the shaped lean target moves
G = 9.81


class AltHold:
    """The ALT_HOLD state of N vehicles (altitude targets, who is being brought back) and the
    sticks' translation into climb-rate, yaw-rate and thrust-direction commands.

    ``gains``: the autopilot's gains (per-vehicle arrays for drawn vehicles: ``tilt_max`` is
    ANGLE_MAX, ``v_up_max`` / ``v_down_max`` the climb limits, ``accel_y_max``, ``yaw_rate_max``);
    ``speed_max`` (N,) the vehicle's top speed, m/s; ``heli``: ATC_RATE_Y_MAX-limited yaw
    (3 x the AUTO yaw rate limit, :mod:`sim.airframes.ranges`)."""

    def __init__(self, plan: MissionPlan, gains: RotorGains, speed_max: np.ndarray | float, heli: bool) -> None:
        if plan.stick is None or plan.manual is None:
            raise ValueError("the plan has no althold legs")
        n = len(plan)
        self.plan = plan
        ones = np.ones(n)
        self.tilt = gains.tilt_max * ones
        self.v_cap = speed_max * ones
        self.climb_up = np.minimum(PILOT_SPEED_UP, gains.v_up_max) * ones
        self.climb_dn = np.minimum(PILOT_SPEED_DN, gains.v_down_max) * ones
        rate = PILOT_Y_RATE * np.minimum(1.0, gains.accel_y_max / ATC_ACCEL_Y_MAX) * ones
        self.yaw_rate = np.minimum(rate, 3.0 * gains.yaw_rate_max) if heli else rate
        self.home = plan.start[:, :2]
        self.z_hold = np.zeros(n)
        self.active = np.zeros(n, bool)  # in ALT_HOLD at the last call
        self.returning = np.zeros(n, bool)
        self._t_last = -np.inf
        self.acc = gains.accel_rp_max * ones
        self.h_ref = np.zeros((n, 2))  # shaped lean target as tan(lean) x its world direction
        self.h_rate = np.zeros((n, 2))
        self._leaning = np.zeros(n, bool)
        self.f_h = np.zeros((n, 2))  # last horizontal specific-force demand (fx, fy), m/s^2
        self.left = np.zeros(n, bool)  # left ALT_HOLD at the last hand-over
        # the sticks scaled to each vehicle, per leg (N, K): gathered only when a vehicle changes leg
        st = plan.stick
        defl = st[..., 0]
        lean = np.minimum(np.maximum(defl * self.tilt[:, None], np.where(defl > 0.0, LEAN_MIN, 0.0)),
                          self.tilt[:, None])
        self._tables = (plan.manual, lean, np.tan(lean), np.nan_to_num(st[..., 1]), np.isnan(st[..., 1]),
                        np.where(st[..., 2] >= 0.0, st[..., 2] * self.climb_up[:, None],
                                 st[..., 2] * self.climb_dn[:, None]),
                        st[..., 3] * self.yaw_rate[:, None])
        self._seen: np.ndarray | None = None
        self._now: tuple = ()

    def _legs(self, pr: MissionProgress) -> tuple:
        """(manual, lean, tan lean, direction from the nose, brake, climb rate, yaw rate) at the current legs."""
        if self._seen is None or not np.array_equal(self._seen, pr.leg):
            self._seen = pr.leg.copy()
            self._now = tuple(tab[pr.rows, pr.leg] for tab in self._tables)
        return self._now

    def on_legs(self, pr: MissionProgress) -> np.ndarray:
        """(N,) bool: on an althold leg."""
        return self._legs(pr)[0]

    def hand_over(self, pr: MissionProgress, before: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """After the mission moved on: vehicles leaving ALT_HOLD start their next leg (RTL) from where
        they are. Returns who is in ALT_HOLD now."""
        now = self.on_legs(pr)
        self.left = left = before & ~now
        if left.any():
            pr.start_leg_at(left, pos)
        return now

    def guidance(self, t: float, x: np.ndarray, manual: np.ndarray, pr: MissionProgress, vz_cmd: np.ndarray,
                 yaw_ref: np.ndarray, yaw_ff: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vertical velocity command (height held, moved by the throttle), yaw reference and yaw-rate
        feed-forward (the yaw stick; heading held when centred) for the ALT_HOLD rows."""
        step = max(t - self._t_last, 0.0) if np.isfinite(self._t_last) else 0.0
        self._t_last = max(t, self._t_last)
        climb, yaw_rate = self._legs(pr)[5:]
        z = x[:, 2]
        entering = manual & ~self.active
        self.z_hold = np.where(entering, z, self.z_hold)
        z_hold = clip(self.z_hold - climb * step, -ALTITUDE[1], -ALTITUDE[0])
        self.z_hold = np.where(manual, clip(z_hold, z - LEASH_Z, z + LEASH_Z), self.z_hold)
        vz = clip(-climb + K_HEIGHT * (self.z_hold - z), -self.climb_up, self.climb_dn)
        yawing = manual & (yaw_rate != 0.0)
        self.active = manual.copy()
        self.returning &= manual
        return (np.where(manual, vz, vz_cmd), np.where(yawing, x[:, 8], yaw_ref),
                np.where(manual, yaw_rate, yaw_ff))

    def thrust_direction(self, x: np.ndarray, manual: np.ndarray, pr: MissionProgress, fz: np.ndarray,
                         fx: np.ndarray, fy: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal specific-force demand (fx, fy) that tilts the thrust (vertical part ``fz``) to the
        pilot's lean, for the ALT_HOLD rows (the others keep ``fx``, ``fy``)."""
        _, lean, tan_lean, offset, brake = self._legs(pr)[:5]
        vx, vy = x[:, 3], x[:, 4]
        to_x, to_y = self.home[:, 0] - x[:, 0], self.home[:, 1] - x[:, 1]
        dist = np.hypot(to_x, to_y)
        slow = vx * vx + vy * vy < 1.5**2
        self.returning = manual & ((dist > FAR_M) | (self.returning & ~((dist < NEAR_M) & slow)))
        # lean bursts: a direction from the nose, eased off near the top speed
        ang = x[:, 8] + offset
        ux, uy = np.cos(ang), np.sin(ang)
        # the speed it is heading for: the pilot sees the vehicle still accelerating on its present lean
        v_ahead = vx * ux + vy * uy + LOOK_AHEAD_S * G * (self.h_ref[:, 0] * ux + self.h_ref[:, 1] * uy)
        ease = clip((self.v_cap - v_ahead) / (EASE * self.v_cap), 0.0, 1.0)
        hx, hy = tan_lean * ease * ux, tan_lean * ease * uy
        # braking, or bringing it back: lean against the error from the ground velocity wanted
        flying = self.returning | brake
        if (flying & manual).any():
            v_home = np.minimum(0.6 * self.v_cap, 0.3 * np.maximum(dist - 0.5 * NEAR_M, 0.0))
            k = np.where(self.returning, v_home / np.maximum(dist, 1e-9), 0.0)
            ex, ey = k * to_x - vx, k * to_y - vy
            e = np.hypot(ex, ey)
            gain = K_PILOT * np.maximum(e - DEADBAND, 0.0) / np.maximum(e, 1e-9)
            ax, ay = gain * ex, gain * ey
            cap = np.where(self.returning, np.tan(0.8 * self.tilt), tan_lean)
            a = np.hypot(ax, ay) / G
            s = np.minimum(1.0, cap / np.maximum(a, 1e-9)) / G
            hx, hy = np.where(flying, ax * s, hx), np.where(flying, ay * s, hy)
        start = manual & ~self._leaning  # shaping starts from the position controller's tilt
        if start.any():
            self.h_ref[start, 0] = fx[start] / -fz[start]
            self.h_ref[start, 1] = fy[start] / -fz[start]
            self.h_rate[start] = 0.0
        self._leaning = manual.copy()
        self.h_ref, self.h_rate = follow(self.h_ref, self.h_rate, np.stack([hx, hy], axis=1), 1.0 / ATC_INPUT_TC,
                                         LEAN_RATE_MAX, self.acc[:, None], step)
        self.f_h = -fz[:, None] * self.h_ref
        return np.where(manual, self.f_h[:, 0], fx), np.where(manual, self.f_h[:, 1], fy)

    def yaw_limits(self, auto: np.ndarray | float, manual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(heading-rate command limit, body yaw-rate limit): the pilot's yaw rate in ALT_HOLD (full
        stick is the limit), else the AUTO ones (0.8 x and 1 x ``auto``)."""
        return np.where(manual, self.yaw_rate, 0.8 * auto), np.where(manual, self.yaw_rate, auto)
