"""Cascaded rotorcraft autopilot (quadcopter and helicopter), vectorised over N vehicles.

The loops are the usual multirotor cascade, written in NED/FRD:

    mission leg -> desired velocity (along-track speed profile + cross-track pull,
         capped to what the tilt limit can fly against the wind estimate)
      -> smooth velocity reference -> desired acceleration (PI velocity loop, plus
         drag feed-forward on the wind estimate) -> thrust vector -> desired
         roll/pitch for the yaw wanted
      -> attitude P loop -> body-rate commands -> rate loop with the airframe's
         inertia, drag and gyroscopic terms -> FRD torques -> actuators.

The velocity reference (acceleration- and jerk-limited) and the heading-rate
command (acceleration-limited) are shaped so thrust, tilt and yaw torque never
step when a mission target switches. The last step is the only airframe-specific one (:func:`quad_motor_speeds`,
:func:`heli_controls`). Limits on tilt, rates and speeds keep flights inside
what small rotorcraft fly (tilt <= 30 deg commanded, rates <= 2.5 / 1.2 rad/s).

ALT_HOLD (``althold`` legs, :mod:`sim.autopilot.althold`): the horizontal position and velocity
loops are bypassed, the pilot's lean sets the thrust direction, the vertical loop holds the height
the throttle moves, the yaw stick sets the heading rate; back under position control the velocity
loop starts from the vehicle's velocity and the pilot's last lean.

Ground contact: a vehicle on its mission's idle leg (leg 0) or that has touched
down on its final landing leg is *parked*: :meth:`RotorcraftAutopilot.ground`,
the :func:`sim.integrate.rollout` contact hook, holds it exactly at rest on the
ground (z = GROUND_Z, still, level, yaw frozen), because a vehicle standing on
its skids does not move and the classifier must see it as static. While parked
the loops are reset (the motors run at hover thrust, no torque), so take-off
starts from rest without a state or actuator step when the idle hold ends; the
wind feed-forward is blended in over ``LIFTOFF_BLEND_S`` after lift-off so the
attitude demand does not step either. Landing legs slow down to
``LAND_SPEED`` near the ground and keep it until touchdown (within ``TOUCH_HEIGHT`` of the ground below
``TOUCH_SPEED``), then the vehicle snaps to parked: a velocity step of about
the landing speed, as on real skids.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..airframes.base import col
from ..airframes.helicopter import Helicopter
from ..airframes.quadcopter import Quadcopter, RotorcraftBody
from .althold import AltHold
from .mission_plan import PHASE_INDEX, MissionProgress
from .mixers import heli_controls, quad_motor_speeds
from .rotor_gains import HELI_GAINS, RotorGains, gains_from_limits
from .rotor_missions import GROUND_Z
from .shaping import clip, follow, wrap

LAND_SPEED = 0.2  # m/s: slowest descent on a landing leg, so it reaches the ground
LAND_SLOWING = 0.5  # 1/s: landing descent limited to LAND_SPEED + this * height above ground
TOUCH_HEIGHT = 0.02  # m above GROUND_Z at which a slow landing vehicle is on its skids
TOUCH_SPEED = 0.3  # m/s: touchdown vertical speed below which it parks (at or below ground: always)
I_YAW_MAX = 40.0  # rad/s^2: bound on the helicopter's yaw-rate integrator
LIFTOFF_BLEND_S = 1.5  # s over which the wind feed-forward is blended in after lift-off


class RotorcraftAutopilot:
    """Controller callable for :func:`sim.integrate.rollout`: ``(t, state (N,12)) -> controls``.

    ``face_heading`` (N,) bool: point the nose along each horizontal leg (else keep
    ``yaw_fixed``). ``wind_estimate`` (N, 3) is the steady wind an autopilot's
    estimator converges to; gusts are not known to it. ``t_offset`` is added to the
    rollout clock so a warm-up and the recorded run share one mission clock.
    ``parked`` (N,) bool: vehicles standing on the ground at the start (they must be
    at rest at z = GROUND_Z); pass :meth:`ground` as the rollout's ``ground`` hook.
    ``limits``: per-vehicle settings drawn with a randomised airframe
    (:func:`sim.airframes.ranges.draw_airframes`): tilt, acceleration and speed limits,
    loop gains, actuator lags (motor time constant, rotor flapping lag) and the
    helicopter's tail-rotor handling (roll trim, collective-to-yaw feed-forward).
    ``nav_error``: t -> (N, 6) errors of the autopilot's position (m) and velocity (m/s)
    estimate (:func:`sim.wind.navigation_error`); guidance and the velocity loop fly
    on the estimate, so a vehicle holding position wanders as a real one does.
    """

    def __init__(self, frame: RotorcraftBody, progress: MissionProgress, face_heading: np.ndarray,
                 yaw_fixed: np.ndarray, wind_estimate: np.ndarray | None = None,
                 gains: RotorGains | None = None, parked: np.ndarray | None = None,
                 limits: dict[str, np.ndarray] | None = None,
                 nav_error: Callable[[float], np.ndarray] | None = None) -> None:
        if not isinstance(frame, (Quadcopter, Helicopter)):
            raise TypeError("RotorcraftAutopilot flies a Quadcopter or a Helicopter")
        self.frame = frame
        P = frame.params
        self.m, self.grav = P.m, P.g
        self.k_v, self.k_w = P.k_drag_linear, P.k_drag_angular
        self.inertia = np.array([P.Ixx, P.Iyy, P.Izz])
        # gyroscopic factors of I^-1 (w x I w) for a diagonal inertia
        self.gyro = np.array([(P.Izz - P.Iyy) / P.Ixx, (P.Ixx - P.Izz) / P.Iyy, (P.Iyy - P.Ixx) / P.Izz])
        self.progress = progress
        self.face = np.asarray(face_heading, bool)
        self.yaw_fixed = np.asarray(yaw_fixed, float)
        n = len(progress.plan)
        self.wind = np.zeros((n, 3)) if wind_estimate is None else np.asarray(wind_estimate, float)
        self.gains = gains or (HELI_GAINS if isinstance(frame, Helicopter) else RotorGains())
        heli = isinstance(frame, Helicopter)
        self._tail = heli and frame._tail
        # actuator lags (s) per control: motors for a multirotor, the cyclic (flapping) for a helicopter
        self._lag = np.zeros((n, 4))
        self._col2yaw = np.zeros(n)
        self._col2yaw_lag = np.full(n, 0.1)
        if limits is not None:
            self.gains = gains_from_limits(self.gains, limits)
            if heli:
                self._lag[:, 2:4] = limits["flap_tau"][:, None]
                self._col2yaw, self._col2yaw_lag = limits["col2yaw"], limits["col2yaw_lag"]
            else:
                self._lag[:] = limits["motor_tau"][:, None]
        self.nav_error = nav_error
        self._u_act: np.ndarray | None = None  # lagged actuator state
        self._tm_lag: np.ndarray | None = None  # collective as the yaw feed-forward sees it
        self._tail_last = np.zeros(n)
        self.i_yaw = np.zeros(n)
        self._rate_cmd: np.ndarray | None = None  # acceleration-limited body-rate targets
        self._acc_lim = np.stack(np.broadcast_arrays(self.gains.accel_rp_max, self.gains.accel_rp_max,
                                                     self.gains.accel_y_max), axis=-1)
        self._shaped = bool(np.isfinite(self._acc_lim).any())
        self.t_offset = 0.0
        self.yaw_ref = self.yaw_fixed.copy()
        self.i_acc = np.zeros((n, 3))  # velocity-loop integrator: gusts and wind-estimate errors
        self._t_last = 0.0
        self.v_ref: np.ndarray | None = None  # (N, 3) smoothed velocity reference
        self.a_ref = np.zeros((n, 3))  # its acceleration
        self.dyaw = np.zeros(n)  # smoothed heading-rate command
        self._a_ref_max = np.stack(np.broadcast_arrays(self.gains.a_slew, self.gains.a_slew, self.gains.a_slew_z),
                                   axis=-1)
        plan = progress.plan
        self._corner = _corner_speeds(plan.start, plan.target, plan.speed, plan.hold)
        air_max = 0.75 * self.grav * np.tan(self.gains.tilt_max) * self.m / self.k_v
        self._wind_excess = self.wind[:, 0] ** 2 + self.wind[:, 1] ** 2 - air_max**2
        # ground contact: parked vehicles, the leg each parked on, the landing leg that ends on
        # the ground (-1: none), and the wind feed-forward factor (0 on the ground, 1 in the air)
        self.parked = np.zeros(n, bool) if parked is None else np.asarray(parked, bool).copy()
        self._park_leg = np.where(self.parked, progress.leg, -1)
        last = np.maximum(plan.n_legs - 1, 0)
        self._touch_leg = np.where(plan.phase[progress.rows, last] == PHASE_INDEX["land"], last, -1)
        self._lift = np.where(self.parked, 0.0, 1.0)
        # ALT_HOLD legs (randomised vehicles): the pilot flies the attitude (sim.autopilot.althold)
        self.althold = None if plan.stick is None else AltHold(
            plan, self.gains, 10.0 if limits is None else limits["speed_max"], heli)
        self._manual = np.zeros(n, bool)

    def ground(self, t: float, state: np.ndarray) -> np.ndarray:
        """Rollout contact hook: the (N,) mask of parked vehicles, held still on the ground.

        Releases vehicles whose mission has moved on from the leg they parked on (the idle
        hold is over: take-off) and parks those touching down on their landing leg, writing
        the resting pose (z = GROUND_Z, at rest, level, yaw kept) into their state rows."""
        pr = self.progress
        if self.parked.any():
            self.parked &= pr.leg == self._park_leg
        z, vz = state[:, 2], state[:, 5]
        touch = ((pr.leg == self._touch_leg) & ~self.parked
                 & (((z >= GROUND_Z - TOUCH_HEIGHT) & (np.abs(vz) < TOUCH_SPEED)) | (z >= GROUND_Z)))
        if touch.any():
            yaw = state[touch, 8]
            state[touch, 2:] = 0.0
            state[touch, 2] = GROUND_Z
            state[touch, 8] = yaw
            self.parked |= touch
            self._park_leg[touch] = pr.leg[touch]
        return self.parked

    def _airspeed_scale(self, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
        """Factor in [0, 1] on a horizontal velocity command so the airspeed it implies stays
        flyable within the tilt limit (drag k_v * airspeed must fit in m g tan(tilt)), keeping
        its direction: into a headwind the vehicle flies slower but stays on its line."""
        wx, wy = self.wind[:, 0], self.wind[:, 1]
        vv = vx * vx + vy * vy
        vw = vx * wx + vy * wy
        disc = np.maximum(vw * vw - vv * self._wind_excess, 0.0)
        return clip((vw + np.sqrt(disc)) / np.maximum(vv, 1e-12), 0.0, 1.0)

    def _leg_frame(self, pos: np.ndarray) -> tuple:
        """Current legs and where each vehicle is relative to its leg line."""
        c = self.progress.current()
        rel = pos - c.prev
        along = rel[:, 0] * c.unit[:, 0] + rel[:, 1] * c.unit[:, 1] + rel[:, 2] * c.unit[:, 2]
        cross = rel - along[:, None] * c.unit
        off = c.target - pos
        err = np.sqrt(off[:, 0] * off[:, 0] + off[:, 1] * off[:, 1] + off[:, 2] * off[:, 2])
        to_go = np.where(c.length > 1e-3, c.length - along, err)
        return c, cross, off, err, to_go

    def guidance(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired NED velocity (N, 3), yaw (N,) and yaw-rate feed-forward (N,); advances the mission."""
        G, pr = self.gains, self.progress
        pos = x[:, 0:3]
        c, cross, off, err, to_go = self._leg_frame(pos)
        slow = x[:, 3] ** 2 + x[:, 4] ** 2 + x[:, 5] ** 2 < G.reach_speed**2
        reached = np.where(c.hold == 0.0, (to_go < G.reach_pass) & (err < 3.0 * G.reach_pass),
                           (err < G.reach_hold) & slow)
        landing = pr.leg == self._touch_leg
        reached = np.where(landing, self.parked, reached | self.parked)  # a landing ends on the skids
        ah = self.althold
        if ah is not None:  # an ALT_HOLD spell starts at once, wherever the vehicle is
            reached |= ah.on_legs(pr) & ~pr.holding
        pr.update(t, reached)
        if ah is not None:
            self._manual = ah.hand_over(pr, self._manual, pos)
        if reached.any():  # the leg may have changed: recompute its geometry
            c, cross, off, err, to_go = self._leg_frame(pos)

        corner = pr.value(self._corner)
        dist = np.abs(to_go)
        stop = np.sqrt(corner * corner + 2.0 * G.a_brake * dist)
        v_along = np.sign(to_go) * np.minimum(np.minimum(c.speed, stop), corner + G.k_pos * dist)
        # steep legs: slow down along the line rather than leave it when the climb rate limits
        vz = v_along * c.unit[:, 2]
        v_along *= np.minimum(1.0, np.where(vz < 0, G.v_up_max, G.v_down_max) / np.maximum(np.abs(vz), 1e-9))
        v_cmd = np.where(pr.holding[:, None], G.k_pos * off, v_along[:, None] * c.unit - G.k_cross * cross)
        v_h = np.hypot(v_cmd[:, 0], v_cmd[:, 1])
        scale = np.minimum(1.0, np.maximum(c.speed, 0.5) / np.maximum(v_h, 1e-9))
        scale *= self._airspeed_scale(v_cmd[:, 0] * scale, v_cmd[:, 1] * scale)
        v_cmd[:, :2] *= scale[:, None]
        # landing: slow down towards the ground, but keep descending until touchdown
        landing = (pr.leg == self._touch_leg) & ~self.parked
        if landing.any():
            near = LAND_SPEED + LAND_SLOWING * np.maximum(GROUND_Z - pos[:, 2], 0.0)
            v_cmd[:, 2] = np.where(landing, clip(v_cmd[:, 2], LAND_SPEED, near), v_cmd[:, 2])
        v_cmd[:, 2] = clip(v_cmd[:, 2], -G.v_up_max, G.v_down_max)

        # yaw: along the leg when it is mostly horizontal and long enough, pan or hold while holding
        use_leg = self.face & (c.length_h > 3.0) & ~pr.holding
        panning = pr.holding & (c.yaw_rate != 0.0)
        self.yaw_ref = np.where(use_leg, c.heading, np.where(panning, x[:, 8], self.yaw_ref))
        yaw_ff = np.where(panning, c.yaw_rate, 0.0)
        if ah is not None and self._manual.any():
            v_cmd[:, 2], self.yaw_ref, yaw_ff = ah.guidance(t, x, self._manual, pr, v_cmd[:, 2], self.yaw_ref, yaw_ff)
        return v_cmd, self.yaw_ref, yaw_ff

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        G, F = self.gains, self.frame
        t = t + self.t_offset
        x = np.asarray(state)
        if self.nav_error is not None:  # position and velocity as the estimator has them
            x = x.copy()
            x[:, 0:6] += self.nav_error(t)
        v_cmd, yaw_cmd, yaw_ff = self.guidance(t, x)
        vel = x[:, 3:6]
        roll, pitch, yaw = x[:, 6], x[:, 7], x[:, 8]
        rates = x[:, 9:12]

        # velocity loop -> acceleration -> thrust vector (NED, per unit mass)
        step = max(t - self._t_last, 0.0)  # 0 if called again at the same time
        self._t_last = max(t, self._t_last)
        if self.v_ref is None:
            self.v_ref = np.array(vel)
        # the velocity reference follows the command with limited acceleration and jerk (no thrust
        # or tilt steps when a target switches); its acceleration is fed forward
        self.v_ref, self.a_ref = follow(self.v_ref, self.a_ref, v_cmd, G.k_ref, self._a_ref_max,
                                        G.jerk_max, step)
        parked = self.parked
        if parked.any():  # on the ground: loops at rest, so take-off starts from rest
            self.v_ref[parked] = 0.0
            self.a_ref[parked] = 0.0
            self.i_acc[parked] = 0.0
            self.dyaw[parked] = 0.0
            self.yaw_ref[parked] = yaw[parked]
        self._lift = np.where(parked, 0.0, np.minimum(self._lift + step / LIFTOFF_BLEND_S, 1.0))
        manual = self._manual if self._manual.any() else None
        if manual is not None:  # ALT_HOLD: no horizontal velocity loop (its reference follows the vehicle)
            self.v_ref[manual, :2] = vel[manual, :2]
            self.a_ref[manual, :2] = 0.0
            self.i_acc[manual, :2] = 0.0
        if self.althold is not None and self.althold.left.any():  # back under position control: the
            back = self.althold.left  # acceleration reference takes over from the pilot's last lean
            kvm = np.broadcast_to(self.k_v / self.m, back.shape)[back, None]
            self.v_ref[back, :2] = vel[back, :2]
            self.a_ref[back, :2] = self.althold.f_h[back] - kvm * (vel[back, :2] - self.wind[back, :2])
        err = self.v_ref - vel
        self.i_acc = clip(self.i_acc + step * G.k_vel_i * err, -G.i_acc_max, G.i_acc_max)
        acc_h = G.k_vel_h * err[:, :2] + self.i_acc[:, :2] + self.a_ref[:, :2]
        acc_h *= np.minimum(1.0, G.a_h_max / np.maximum(np.hypot(acc_h[:, 0], acc_h[:, 1]), 1e-9))[:, None]
        acc_z = clip(G.k_vel_z * err[:, 2] + self.i_acc[:, 2] + self.a_ref[:, 2], -G.a_up_max, G.a_down_max)
        # cancel the drag the airframe will feel (blended in after lift-off: none on the ground)
        drag = col(self.k_v / self.m) * (vel - self._lift[:, None] * self.wind)
        fx = acc_h[:, 0] + drag[:, 0]
        fy = acc_h[:, 1] + drag[:, 1]
        fz = np.minimum(acc_z + drag[:, 2] - self.grav, -0.3 * self.grav)  # thrust supplies a - g, upwards
        if manual is not None:  # the thrust tilted to the pilot's lean
            fx, fy = self.althold.thrust_direction(x, manual, self.progress, fz, fx, fy, step)
        shrink = np.minimum(1.0, -fz * np.tan(G.tilt_max) / np.maximum(np.hypot(fx, fy), 1e-9))
        fx *= shrink
        fy *= shrink

        # desired body z axis (down) = -f/|f|, expressed in the frame of the *current* heading
        # (the yaw loop turns the nose on its own; tilting for the commanded heading would push
        # the wrong way while a big heading change is under way)
        cy, sy = np.cos(yaw), np.sin(yaw)
        bx = -(cy * fx + sy * fy)
        by = sy * fx - cy * fy
        bz = -fz
        norm = np.sqrt(bx * bx + by * by + bz * bz)
        roll_d = np.arcsin(clip(-by / norm, -1.0, 1.0))
        pitch_d = np.arctan2(bx, bz)
        if self._tail:  # lean against the tail rotor's side force (ATC_HOVR_ROL_TRM), ramped in after lift-off
            roll_d = roll_d - self._lift * np.arctan(self._tail_last / np.maximum(self.m * norm, 1e-6))

        # thrust along the actual body z axis, so a transient tilt does not drop the vehicle
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        along_b3 = (fx * (cy * sp * cr + sy * sr) + fy * (sy * sp * cr - cy * sr) + fz * (cp * cr))
        thrust = self.m * np.maximum(-along_b3, 0.3 * self.grav)

        # attitude loop (Euler-rate commands) -> body-rate commands
        droll = G.k_att * (roll_d - roll)
        dpitch = G.k_att * (pitch_d - pitch)
        y_cmd, y_max = ((0.8 * G.yaw_rate_max, G.yaw_rate_max) if manual is None
                        else self.althold.yaw_limits(G.yaw_rate_max, manual))
        dyaw = clip(G.k_yaw * wrap(yaw_cmd - yaw) + yaw_ff, -y_cmd, y_cmd)
        self.dyaw = self.dyaw + clip(dyaw - self.dyaw, -G.yaw_acc_max * step, G.yaw_acc_max * step)
        dyaw = self.dyaw  # heading rate command with limited change: no yaw-torque steps
        p_c = clip(droll - sp * dyaw, -G.rate_max, G.rate_max)
        q_c = clip(cr * dpitch + sr * cp * dyaw, -G.rate_max, G.rate_max)
        r_c = clip(-sr * dpitch + cr * cp * dyaw, -y_max, y_max)

        # rate loop: torque that gives the wanted angular acceleration, with drag and gyroscopic terms
        p, q, r = rates[:, 0], rates[:, 1], rates[:, 2]
        (ix, iy, iz), (gx, gy, gz), kr, kw = self.inertia, self.gyro, G.k_rate, self.k_w
        # the rate targets move with limited angular acceleration (input shaping with ATC_ACCEL_*_MAX;
        # no limit: inf), the rate loop's feedback itself is not limited
        if self._shaped:
            if self._rate_cmd is None:
                self._rate_cmd = np.stack([p_c, q_c, r_c], axis=1)
            lim = self._acc_lim * step
            self._rate_cmd = self._rate_cmd + clip(np.stack([p_c, q_c, r_c], axis=1) - self._rate_cmd, -lim, lim)
            p_c, q_c, r_c = self._rate_cmd[:, 0], self._rate_cmd[:, 1], self._rate_cmd[:, 2]
        acc_p = kr * (p_c - p)
        acc_q = kr * (q_c - q)
        if self._tail:
            self.i_yaw = clip(self.i_yaw + step * G.k_yaw_i * (r_c - r), -I_YAW_MAX, I_YAW_MAX)
            self.i_yaw[parked] = 0.0
        acc_r = kr * (r_c - r) + self.i_yaw
        tau = np.empty((len(p), 3))
        tau[:, 0] = ix * (acc_p + gx * q * r) + kw * p
        tau[:, 1] = iy * (acc_q + gy * p * r) + kw * q
        tau[:, 2] = iz * (acc_r + gz * p * q) + kw * r
        if isinstance(F, Quadcopter):
            return self._lagged(quad_motor_speeds(F, thrust, tau), step)
        q_ff = 0.0
        if self._tail:  # collective-to-yaw feed-forward on a lagged collective (H_COL2YAW)
            tm = np.maximum(thrust, 0.0)
            if self._tm_lag is None:
                self._tm_lag = tm.copy()
            self._tm_lag = self._tm_lag + (tm - self._tm_lag) * (1.0 - np.exp(-step / self._col2yaw_lag))
            q_ff = self._col2yaw * F.params.torque_coeff * self._tm_lag**1.5
        u = self._lagged(heli_controls(F, thrust, tau, q_ff), step)
        self._tail_last = u[:, 1]
        return u

    def _lagged(self, u: np.ndarray, step: float) -> np.ndarray:
        """Actuators follow their commands with first-order lags (motor spin-up, rotor flapping)."""
        if self._u_act is None or not self._lag.any():
            self._u_act = u
            return u
        a = 1.0 - np.exp(-step / np.maximum(self._lag, 1e-9))
        self._u_act = self._u_act + a * (u - self._u_act)
        return self._u_act


def _corner_speeds(start: np.ndarray, target: np.ndarray, speed: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """Speed allowed when passing each target (N, K): slow down for sharp turns, stop to hold."""
    prev = np.concatenate([start[:, None, :], target[:, :-1]], axis=1)
    leg_in = target - prev
    leg_out = np.concatenate([target[:, 1:] - target[:, :-1], np.zeros_like(target[:, :1])], axis=1)
    n_in = np.linalg.norm(leg_in, axis=2)
    n_out = np.linalg.norm(leg_out, axis=2)
    cos_turn = np.einsum("nkj,nkj->nk", leg_in, leg_out) / np.maximum(n_in * n_out, 1e-9)
    next_speed = np.concatenate([speed[:, 1:], speed[:, -1:]], axis=1)
    corner = np.minimum(speed, next_speed) * clip(cos_turn, 0.0, 1.0) ** 2
    return np.where((hold > 0) | (n_out < 1e-6), 0.0, corner)
