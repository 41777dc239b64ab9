"""Fixed-wing autopilot: airspeed on throttle, altitude via pitch on elevator, course via bank
on aileron, rudder for coordination and yaw damping. Vectorised over N vehicles.

Guidance: straight legs are followed with a cross-track vector field (course
command bends towards the leg line), holds are circles flown with the orbit
vector field plus the bank that the circle needs; the altitude reference runs
linearly along each leg (a glide or climb path), turned into a flight-path-angle
command. Control: coordinated-turn Euler-rate commands become body-rate
commands; rate loops ask for moments (with the inertia, Ixz coupling and
gyroscopic terms), and the surfaces come from inverting the airframe's own
linear moment coefficients *at the commanded state* (commanded rates and angle
of attack, zero sideslip; the autopilot knows its aircraft). The aircraft's
natural stiffness and damping (Cm_alpha, Cn_beta, Cl_p, Cm_q) thus still act on
the errors: cancelling them on measured values made gust-induced sideslip run
away. The rudder tracks the coordinated-turn yaw rate plus a sideslip term
(coordination) and damps the lightly damped Dutch roll. Throttle comes from
the drag, climb and airspeed-error force through the propeller law. Bank and
pitch commands pass through rate- and acceleration-limited references and the
throttle through a slew limit, so surfaces never step when a target switches.
The autopilot sees the mean wind (an estimator's value) but not the gusts.
Vehicles on a stick leg fly FBWA instead (:mod:`sim.autopilot.fbwa`): their bank, pitch and
throttle targets come from the pilot's sticks, not from the course and energy loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..airframes.fixedwing import FixedWing
from .fbwa import FbwaPilot
from .mission_plan import MissionProgress
from .shaping import clip, follow, wrap

G0 = 9.81


@dataclass(frozen=True)
class WingGains:
    """Loop gains (1/s unless noted) and limits (rad, rad/s, m/s)."""

    k_path: float = 1.0 / 40.0  # 1/m, cross-track vector field
    chi_inf: float = np.radians(60.0)  # approach angle to the leg far from it
    k_orbit: float = 2.0
    k_course: float = 0.5
    k_h: float = 0.04  # rad/m
    k_gamma: float = 1.0
    k_airspeed: float = 0.6  # m/s^2 per m/s
    k_roll: float = 3.0
    k_pitch: float = 3.0
    k_beta: float = 1.0
    k_p: float = 12.0
    k_q: float = 12.0
    k_r: float = 8.0
    bank_max: float = np.radians(35.0)
    k_bank_ref: float = 3.0  # 1/s: the bank reference's approach to its command
    roll_rate_ref: float = np.radians(45.0)  # rad/s, fastest roll of the bank reference
    roll_acc_ref: float = 4.0  # rad/s^2
    pitch_rate_ref: float = np.radians(15.0)
    pitch_acc_ref: float = 2.0
    throttle_rate: float = 0.5  # 1/s
    pitch_max: float = np.radians(20.0)
    # angle of attack (pitch and elevator feed-forward) from the lift of the shaped bank reference, not of
    # the bank command (which steps at a waypoint: with a 55 deg bank limit that stepped the elevator)
    lift_on_reference: bool = False
    gamma_up: float = np.radians(12.0)
    gamma_down: float = np.radians(8.0)
    p_max: float = 1.5
    q_max: float = 1.0
    r_max: float = 1.0
    reach: float = 30.0  # m: along-track distance at which a fly-through target counts as reached
    reach_loiter: float = 25.0  # m beyond the circle radius at which a loiter target counts as reached





class FixedWingAutopilot:
    """Controller callable for :func:`sim.integrate.rollout`: ``(t, state (N,12)) -> (N, 4)``."""

    def __init__(self, frame: FixedWing, progress: MissionProgress, wind_estimate: np.ndarray | None = None,
                 gains: WingGains | None = None, pilot: FbwaPilot | None = None) -> None:
        self.frame = frame
        self.pilot = pilot  # FBWA on the stick legs (None: AUTO only)
        self.P = frame.params
        self.progress = progress
        n = len(progress.plan)
        self.wind = np.zeros((n, 3)) if wind_estimate is None else np.asarray(wind_estimate, float)
        self.gains = gains or WingGains()
        self.t_offset = 0.0
        P = self.P
        omega_max = P.prop_rpm_max * 2.0 * np.pi / 60.0
        self.k_prop = P.rho * P.prop_diameter**4 / (4.0 * np.pi**2) * omega_max**2 * P.Ct
        # lift slope with the elevator at its pitch-trim setting: CL = cl_trim0 + cl_trim_a * alpha
        self.cl_trim_a = P.CL_alpha - P.CL_de * P.Cm_alpha / P.Cm_de
        self.cl_trim0 = P.CL0 - P.CL_de * P.Cm0 / P.Cm_de
        self.course_cmd = np.zeros(n)  # last course command, for the "turn" phase label
        self.bank_ref: np.ndarray | None = None  # (N,) rate- and acceleration-limited bank reference
        self.bank_rate = np.zeros(n)
        self.pitch_ref: np.ndarray | None = None
        self.pitch_rate = np.zeros(n)
        self.throttle = np.zeros(n)
        self._t_last = 0.0

    def alpha_for_lift(self, airspeed: np.ndarray, load: np.ndarray) -> np.ndarray:
        """Angle of attack that gives lift = load * weight at this airspeed (elevator trimmed)."""
        P = self.P
        qs = 0.5 * P.rho * P.S * airspeed**2
        cl = load * P.m * G0 / qs
        return clip((cl - self.cl_trim0) / self.cl_trim_a, -0.1, 0.25)

    def guidance(self, t: float, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Course command, bank feed-forward, altitude reference, climb-angle feed-forward and
        airspeed command for each vehicle; advances the mission."""
        G, pr = self.gains, self.progress
        pos = x[:, 0:3]

        def geometry() -> tuple:
            c = pr.current()
            rel_x, rel_y = pos[:, 0] - c.prev[:, 0], pos[:, 1] - c.prev[:, 1]
            ux, uy = c.unit_h[:, 0], c.unit_h[:, 1]
            along = rel_x * ux + rel_y * uy
            cross = rel_y * ux - rel_x * uy  # > 0: right of the leg
            d_c = np.hypot(pos[:, 0] - c.target[:, 0], pos[:, 1] - c.target[:, 1])
            return c, along, cross, d_c

        c, along, cross, d_c = geometry()
        reached = np.where(c.radius > 0, d_c < c.radius + G.reach_loiter, c.length_h - along < G.reach)
        if self.pilot is not None:  # a stick leg ends when its spell is over
            manual, over = self.pilot.spells(t, pr, x)
            reached = np.where(manual, over, reached)
        pr.update(t, reached)
        if reached.any():
            c, along, cross, d_c = geometry()

        # straight-leg course: bend towards the leg line
        chi_line = c.heading - G.chi_inf * (2.0 / np.pi) * np.arctan(G.k_path * cross)
        # loiter course: orbit vector field around the target
        lam = c.direction
        ang = np.arctan2(pos[:, 1] - c.target[:, 1], pos[:, 0] - c.target[:, 0])
        r_safe = np.maximum(c.radius, 1.0)
        chi_orbit = ang + lam * (0.5 * np.pi + np.arctan(G.k_orbit * (d_c - r_safe) / r_safe))
        circling = pr.holding & (c.radius > 0)
        chi_c = np.where(circling, chi_orbit, chi_line)

        v_c = c.speed
        bank_ff = np.where(circling & (d_c < 2.0 * r_safe), lam * np.arctan(v_c * v_c / (G0 * r_safe)), 0.0)

        # altitude: linear along the leg (climb or glide path), the target's altitude while holding
        frac = clip(along / np.maximum(c.length_h, 1e-6), 0.0, 1.0)
        h_tgt, h_prev = -c.target[:, 2], -c.prev[:, 2]
        level = pr.holding | (c.length_h < 1e-3)
        h_ref = np.where(level, h_tgt, h_prev + frac * (h_tgt - h_prev))
        gamma_ff = np.where(level, 0.0, np.arctan2(h_tgt - h_prev, np.maximum(c.length_h, 1e-6)))
        self.course_cmd = chi_c
        return chi_c, bank_ff, h_ref, gamma_ff, v_c

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        G, P = self.gains, self.P
        t = t + self.t_offset
        x = np.asarray(state)
        chi_c, bank_ff, h_ref, gamma_ff, v_c = self.guidance(t, x)
        vel = x[:, 3:6]
        roll, pitch, yaw = x[:, 6], x[:, 7], x[:, 8]
        p, q, r = x[:, 9], x[:, 10], x[:, 11]
        cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
        cy, sy = np.cos(yaw), np.sin(yaw)

        # air data from the wind estimate: airspeed, alpha, beta
        va = vel - self.wind
        ub = cy * cp * va[:, 0] + sy * cp * va[:, 1] - sp * va[:, 2]
        vb = ((cy * sp * sr - sy * cr) * va[:, 0] + (sy * sp * sr + cy * cr) * va[:, 1]
              + cp * sr * va[:, 2])
        wb = ((cy * sp * cr + sy * sr) * va[:, 0] + (sy * sp * cr - cy * sr) * va[:, 1]
              + cp * cr * va[:, 2])
        V = np.maximum(np.sqrt(ub * ub + vb * vb + wb * wb), 5.0)
        alpha = np.arctan2(wb, ub)
        beta = np.arcsin(clip(vb / V, -1.0, 1.0))
        qs = 0.5 * P.rho * P.S * V * V

        # course -> bank (coordinated turn), altitude -> flight path angle -> pitch
        chi = np.arctan2(vel[:, 1], vel[:, 0])
        v_g = np.maximum(np.hypot(vel[:, 0], vel[:, 1]), 1.0)
        turn_rate = G.k_course * wrap(chi_c - chi)
        bank_c = clip(np.arctan(v_g * turn_rate / G0) + bank_ff, -G.bank_max, G.bank_max)
        h = -x[:, 2]
        gamma_c = clip(gamma_ff + G.k_h * (h_ref - h), -G.gamma_down, G.gamma_up)
        gamma = np.arcsin(clip(-va[:, 2] / V, -1.0, 1.0))
        step = max(t - self._t_last, 0.0)  # 0 if called again at the same time
        self._t_last = max(t, self._t_last)
        manual = None
        if self.pilot is not None:  # FBWA: the sticks' bank, pitch and throttle
            manual, bank_m, pitch_m, throttle_m = self.pilot.commands(self, t, x, V)
            if manual.any():
                bank_c = np.where(manual, bank_m, bank_c)
                self.course_cmd = np.where(manual, chi, self.course_cmd)
            else:
                manual = None
        # lift for the bank flown (randomised vehicles: the shaped reference's, which does not step at a
        # waypoint) on the commanded climb (FBWA: on the flight path flown)
        bank_lift = self.bank_ref if G.lift_on_reference and self.bank_ref is not None else bank_c
        gamma_lift = gamma_c if manual is None else np.where(manual, gamma, gamma_c)
        load = np.cos(gamma_lift) / np.maximum(np.cos(bank_lift), 0.5)
        alpha_c = self.alpha_for_lift(V, load)
        pitch_c = gamma_c + alpha_c + G.k_gamma * (gamma_c - gamma)
        pitch_c = clip(pitch_c, -G.pitch_max, G.pitch_max)

        # throttle: drag + climb + airspeed error, through the propeller law T = k throttle^2
        cd = P.CD0 + P.CD_alpha * alpha
        thrust = qs * cd + P.m * G0 * np.sin(gamma_c) + P.m * G.k_airspeed * (v_c - V)
        throttle = np.sqrt(clip(thrust, 0.0, self.k_prop) / self.k_prop)
        if manual is not None:
            pitch_c = np.where(manual, pitch_m, pitch_c)
            throttle = np.where(manual, throttle_m, throttle)

        # bank and pitch references move towards their commands with limited rate and acceleration
        # (no surface steps when the course or climb command jumps at a waypoint); their rates
        # are feed-forward
        if self.bank_ref is None:
            self.bank_ref, self.pitch_ref, self.throttle = np.array(roll), np.array(pitch), throttle
        self.bank_ref, self.bank_rate = follow(self.bank_ref, self.bank_rate, bank_c, G.k_bank_ref,
                                                G.roll_rate_ref, G.roll_acc_ref, step)
        self.pitch_ref, self.pitch_rate = follow(self.pitch_ref, self.pitch_rate, pitch_c, G.k_bank_ref,
                                                  G.pitch_rate_ref, G.pitch_acc_ref, step)
        # the throttle moves at a finite rate too, as an energy controller's would
        self.throttle = self.throttle + clip(throttle - self.throttle, -G.throttle_rate * step,
                                              G.throttle_rate * step)
        throttle = self.throttle
        # Euler-rate commands -> body-rate commands (plus sideslip feedback on yaw)
        droll = G.k_roll * (self.bank_ref - roll) + self.bank_rate
        dpitch = G.k_pitch * (self.pitch_ref - pitch) + self.pitch_rate
        dyaw = G0 * np.tan(roll) / V
        p_c = clip(droll - sp * dyaw, -G.p_max, G.p_max)
        q_c = clip(cr * dpitch + sr * cp * dyaw, -G.q_max, G.q_max)
        r_c = clip(-sr * dpitch + cr * cp * dyaw + G.k_beta * beta, -G.r_max, G.r_max)

        # rate loop: moments for the wanted angular accelerations, then invert the coefficients
        pd, qd, rd = G.k_p * (p_c - p), G.k_q * (q_c - q), G.k_r * (r_c - r)
        hx = P.Ixx * p - P.Ixz * r
        hy = P.Iyy * q
        hz = P.Izz * r - P.Ixz * p
        mx = P.Ixx * pd - P.Ixz * rd + (q * hz - r * hy)
        my = P.Iyy * qd + (r * hx - p * hz)
        mz = P.Izz * rd - P.Ixz * pd + (p * hy - q * hx)
        # Surfaces that give these moments if the vehicle were at its commanded rates, angle of
        # attack and zero sideslip: the airframe's own stiffness and damping (Cm_alpha, Cn_beta,
        # Cl_p, Cm_q) then act on the errors from those, on top of the feedback above. Cancelling
        # them on measured values instead would trade strong natural stability for weaker loops.
        pn_c = p_c * P.b / (2.0 * V)
        qn_c = q_c * P.c / (2.0 * V)
        da = (mx / (qs * P.b) - P.Cl0 - P.Cl_p * pn_c) / P.Cl_da
        de = (my / (qs * P.c) - P.Cm0 - P.Cm_alpha * alpha_c - P.Cm_q * qn_c) / P.Cm_de
        dr = (mz / (qs * P.b) - P.Cn0 - P.Cn_p * pn_c) / P.Cn_dr
        return np.stack([throttle, da, de, dr], axis=1)
