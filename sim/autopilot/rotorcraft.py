"""Cascaded rotorcraft autopilot (quadcopter and helicopter), vectorised over N vehicles.

The loops are the usual multirotor cascade, written in NED/FRD:

    mission leg -> desired velocity (along-track speed profile + cross-track pull)
      -> desired acceleration (velocity P loop, plus drag feed-forward on the
         wind estimate) -> thrust vector -> desired roll/pitch for the yaw wanted
      -> attitude P loop -> body-rate commands -> rate loop with the airframe's
         inertia, drag and gyroscopic terms -> FRD torques -> actuators.

The last step is the only airframe-specific one (:func:`quad_motor_speeds`,
:func:`heli_controls`). Limits on tilt, rates and speeds keep flights inside
what small rotorcraft fly (tilt <= 30 deg commanded, rates <= 2.5 / 1.2 rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..airframes.helicopter import Helicopter
from ..airframes.quadcopter import Quadcopter, RotorcraftBody
from .mission_plan import MissionProgress


@dataclass(frozen=True)
class RotorGains:
    """Loop gains and limits (1/s, m/s, m/s^2, rad, rad/s)."""

    k_pos: float = 1.0  # position hold while holding
    k_cross: float = 0.8  # cross-track pull towards the leg line
    k_vel_h: float = 2.0
    k_vel_z: float = 3.0
    k_att: float = 5.0
    k_rate: float = 20.0
    k_yaw: float = 1.5
    a_brake: float = 1.2  # deceleration used for the approach speed profile
    a_h_max: float = 4.0
    a_up_max: float = 3.0
    a_down_max: float = 3.0
    v_up_max: float = 3.0
    v_down_max: float = 2.0
    tilt_max: float = np.radians(30.0)
    rate_max: float = 2.5
    yaw_rate_max: float = 1.2
    reach_hold: float = 0.5  # m: a hold target counts as reached within this distance
    reach_pass: float = 1.5  # m: a fly-through target


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def quad_motor_speeds(frame: Quadcopter, thrust: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Inverse of the motor mixer: total thrust (N,) and FRD torques (N, 3) -> motor speeds (N, 4).

    The mixer (reference, z-up) is u2 = l (T4 - T2), u3 = l (T1 - T3),
    u4 = kD/kT (T1 - T2 + T3 - T4), and the FRD torque is (u2, -u3, -u4). If a
    motor would leave its range the yaw torque is given up first.
    """
    P = frame.params
    u2, u3, u4 = tau[:, 0], -tau[:, 1], -tau[:, 2]
    base = np.stack([thrust / 4 + u3 / (2 * P.l), thrust / 4 - u2 / (2 * P.l),
                     thrust / 4 - u3 / (2 * P.l), thrust / 4 + u2 / (2 * P.l)], axis=1)
    t_min, t_max = P.kT * P.omega_min**2, P.kT * P.omega_max**2
    base = np.clip(base, t_min, t_max)
    yaw = (u4 * P.kT / (4 * P.kD))[:, None] * np.array([1.0, -1.0, 1.0, -1.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(yaw > 0, (t_max - base) / yaw, np.where(yaw < 0, (t_min - base) / yaw, np.inf))
    scale = np.clip(room.min(axis=1), 0.0, 1.0)
    per_motor = np.clip(base + scale[:, None] * yaw, t_min, t_max)
    return np.sqrt(per_motor / P.kT)


def heli_controls(frame: Helicopter, thrust: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Main thrust, tail thrust and cyclic angles from the torque equations
    u2 = Tm l sin(cyclic roll), u3 = Tm l sin(cyclic pitch), u4 = Tr d, FRD torque (u2, -u3, -u4)."""
    P = frame.params
    tm = np.clip(thrust, 0.2 * P.m * P.g, 2.5 * P.m * P.g)
    s_max = np.sin(P.cyclic_max)
    roll_c = np.arcsin(np.clip(tau[:, 0] / (tm * P.l), -s_max, s_max))
    pitch_c = np.arcsin(np.clip(-tau[:, 1] / (tm * P.l), -s_max, s_max))
    tail = np.clip(-tau[:, 2] / P.d, -2.0 * P.m * P.g, 2.0 * P.m * P.g)
    return np.stack([tm, tail, roll_c, pitch_c], axis=1)


class RotorcraftAutopilot:
    """Controller callable for :func:`sim.integrate.rollout`: ``(t, state (N,12)) -> controls``.

    ``face_heading`` (N,) bool: point the nose along each horizontal leg (else keep
    ``yaw_fixed``). ``wind_estimate`` (N, 3) is the steady wind an autopilot's
    estimator converges to; gusts are not known to it. ``t_offset`` is added to the
    rollout clock so a warm-up and the recorded run share one mission clock.
    """

    def __init__(self, frame: RotorcraftBody, progress: MissionProgress, face_heading: np.ndarray,
                 yaw_fixed: np.ndarray, wind_estimate: np.ndarray | None = None,
                 gains: RotorGains | None = None) -> None:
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
        self.g = gains or RotorGains()
        self.t_offset = 0.0
        self.yaw_ref = self.yaw_fixed.copy()
        plan = progress.plan
        self._corner = _corner_speeds(plan.start, plan.target, plan.speed, plan.hold)

    def guidance(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired NED velocity (N, 3), yaw (N,) and yaw-rate feed-forward (N,); advances the mission."""
        G, pr = self.g, self.progress
        pos = x[:, 0:3]
        tgt, prev = pr.target(), pr.previous()
        leg = tgt - prev
        length = np.linalg.norm(leg, axis=1)
        unit = leg / np.maximum(length, 1e-6)[:, None]
        rel = pos - prev
        along = np.einsum("ij,ij->i", rel, unit)
        cross = rel - along[:, None] * unit
        to_go = np.where(length > 1e-3, length - along, np.linalg.norm(tgt - pos, axis=1))
        err = np.linalg.norm(tgt - pos, axis=1)
        passing = pr.value(pr.plan.hold) == 0.0
        reached = np.where(passing, (to_go < G.reach_pass) & (err < 3.0 * G.reach_pass),
                           err < G.reach_hold)
        pr.update(t, reached)
        if reached.any():  # the leg may have changed: recompute its geometry
            tgt, prev = pr.target(), pr.previous()
            leg = tgt - prev
            length = np.linalg.norm(leg, axis=1)
            unit = leg / np.maximum(length, 1e-6)[:, None]
            rel = pos - prev
            along = np.einsum("ij,ij->i", rel, unit)
            cross = rel - along[:, None] * unit
            to_go = np.where(length > 1e-3, length - along, np.linalg.norm(tgt - pos, axis=1))

        speed = pr.value(pr.plan.speed)
        corner = pr.value(self._corner)
        stop = np.sqrt(corner**2 + 2.0 * G.a_brake * np.abs(to_go))
        v_along = np.sign(to_go) * np.minimum(np.minimum(speed, stop), corner + G.k_pos * np.abs(to_go))
        v_leg = v_along[:, None] * unit - G.k_cross * cross
        v_hold = G.k_pos * (tgt - pos)
        v_cmd = np.where(pr.holding[:, None], v_hold, v_leg)
        v_h = np.linalg.norm(v_cmd[:, :2], axis=1)
        v_h_max = np.maximum(speed, 0.5)
        v_cmd[:, :2] *= np.minimum(1.0, v_h_max / np.maximum(v_h, 1e-9))[:, None]
        v_cmd[:, 2] = np.clip(v_cmd[:, 2], -G.v_up_max, G.v_down_max)

        # yaw: along the leg when it is mostly horizontal and long enough, pan or hold while holding
        horiz = np.linalg.norm(leg[:, :2], axis=1)
        heading = np.arctan2(leg[:, 1], leg[:, 0])
        use_leg = self.face & (horiz > 3.0) & ~pr.holding
        pan = pr.value(pr.plan.yaw_rate)
        panning = pr.holding & (pan != 0.0)
        self.yaw_ref = np.where(use_leg, heading, self.yaw_ref)
        self.yaw_ref = np.where(panning, x[:, 8], self.yaw_ref)
        yaw_ff = np.where(panning, pan, 0.0)
        return v_cmd, self.yaw_ref, yaw_ff

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        G, F = self.g, self.frame
        t = t + self.t_offset
        x = np.asarray(state)
        v_cmd, yaw_cmd, yaw_ff = self.guidance(t, x)
        vel = x[:, 3:6]
        roll, pitch, yaw = x[:, 6], x[:, 7], x[:, 8]
        rates = x[:, 9:12]

        # velocity loop -> acceleration -> thrust vector (NED, per unit mass)
        acc = np.empty_like(vel)
        acc[:, :2] = G.k_vel_h * (v_cmd[:, :2] - vel[:, :2])
        a_h = np.linalg.norm(acc[:, :2], axis=1)
        acc[:, :2] *= np.minimum(1.0, G.a_h_max / np.maximum(a_h, 1e-9))[:, None]
        acc[:, 2] = np.clip(G.k_vel_z * (v_cmd[:, 2] - vel[:, 2]), -G.a_up_max, G.a_down_max)
        acc += (self.k_v / self.m) * (vel - self.wind)  # cancel the drag the airframe will feel
        f = acc.copy()
        f[:, 2] -= self.grav  # thrust per unit mass must supply a - g
        f[:, 2] = np.minimum(f[:, 2], -0.3 * self.grav)  # always push upwards
        f_h = np.linalg.norm(f[:, :2], axis=1)
        f_h_max = -f[:, 2] * np.tan(G.tilt_max)
        f[:, :2] *= np.minimum(1.0, f_h_max / np.maximum(f_h, 1e-9))[:, None]

        # desired body z axis (down) = -f/|f|, expressed in the heading frame
        cy, sy = np.cos(yaw_cmd), np.sin(yaw_cmd)
        bx = -(cy * f[:, 0] + sy * f[:, 1])
        by = -(-sy * f[:, 0] + cy * f[:, 1])
        bz = -f[:, 2]
        norm = np.sqrt(bx * bx + by * by + bz * bz)
        roll_d = np.arcsin(np.clip(-by / norm, -1.0, 1.0))
        pitch_d = np.arctan2(bx, bz)

        # thrust along the actual body z axis, so a transient tilt does not drop the vehicle
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        cyaw, syaw = np.cos(yaw), np.sin(yaw)
        b3 = np.stack([cyaw * sp * cr + syaw * sr, syaw * sp * cr - cyaw * sr, cp * cr], axis=1)
        thrust = self.m * np.maximum(-np.einsum("ij,ij->i", f, b3), 0.3 * self.grav)

        # attitude loop (Euler-rate commands) -> body-rate commands
        droll = G.k_att * (roll_d - roll)
        dpitch = G.k_att * (pitch_d - pitch)
        dyaw = np.clip(G.k_yaw * _wrap(yaw_cmd - yaw) + yaw_ff, -0.8 * G.yaw_rate_max, 0.8 * G.yaw_rate_max)
        p_c = droll - sp * dyaw
        q_c = cr * dpitch + sr * cp * dyaw
        r_c = -sr * dpitch + cr * cp * dyaw
        w_c = np.stack([np.clip(p_c, -G.rate_max, G.rate_max), np.clip(q_c, -G.rate_max, G.rate_max),
                        np.clip(r_c, -G.yaw_rate_max, G.yaw_rate_max)], axis=1)

        # rate loop: torque that gives the wanted angular acceleration, with drag and gyroscopic terms
        p, q, r = rates[:, 0], rates[:, 1], rates[:, 2]
        wdot = G.k_rate * (w_c - rates)
        gyro = np.stack([q * r, p * r, p * q], axis=1) * self.gyro
        tau = self.inertia * (wdot + gyro) + self.k_w * rates
        if isinstance(F, Quadcopter):
            return quad_motor_speeds(F, thrust, tau)
        return heli_controls(F, thrust, tau)


def _corner_speeds(start: np.ndarray, target: np.ndarray, speed: np.ndarray, hold: np.ndarray) -> np.ndarray:
    """Speed allowed when passing each target (N, K): slow down for sharp turns, stop to hold."""
    prev = np.concatenate([start[:, None, :], target[:, :-1]], axis=1)
    leg_in = target - prev
    leg_out = np.concatenate([target[:, 1:] - target[:, :-1], np.zeros_like(target[:, :1])], axis=1)
    n_in = np.linalg.norm(leg_in, axis=2)
    n_out = np.linalg.norm(leg_out, axis=2)
    cos_turn = np.einsum("nkj,nkj->nk", leg_in, leg_out) / np.maximum(n_in * n_out, 1e-9)
    next_speed = np.concatenate([speed[:, 1:], speed[:, -1:]], axis=1)
    corner = np.minimum(speed, next_speed) * np.clip(cos_turn, 0.0, 1.0) ** 2
    return np.where((hold > 0) | (n_out < 1e-6), 0.0, corner)
