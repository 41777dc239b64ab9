"""The rotorcraft autopilot's loop gains and limits, and a randomised vehicle's settings put into them."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class RotorGains:
    """Loop gains and limits (1/s, m/s, m/s^2, rad, rad/s)."""

    k_pos: float = 1.0  # position hold while holding
    k_cross: float = 0.8  # cross-track pull towards the leg line
    k_vel_h: float = 2.0
    k_vel_z: float = 3.0
    k_vel_i: float = 1.0
    i_acc_max: float = 2.0
    k_att: float = 5.0
    k_rate: float = 20.0
    k_yaw: float = 1.5
    a_brake: float = 1.2  # deceleration used for the approach speed profile
    k_ref: float = 2.0  # 1/s: the velocity reference's approach to the command
    a_slew: float = 2.0  # m/s^2: horizontal acceleration of the velocity reference (per axis)
    a_slew_z: float = 1.5  # m/s^2: vertical
    jerk_max: float = 6.0  # m/s^3
    a_h_max: float = 4.0
    a_up_max: float = 3.0
    a_down_max: float = 3.0
    v_up_max: float = 3.0
    v_down_max: float = 2.0
    tilt_max: float = np.radians(30.0)
    rate_max: float = 2.5
    yaw_rate_max: float = 1.2
    yaw_acc_max: float = 2.0  # rad/s^2, change of the heading-rate command
    reach_hold: float = 0.5  # m: a hold target counts as reached within this distance...
    reach_speed: float = 0.5  # m/s: ...once the vehicle has slowed below this
    reach_pass: float = 1.5  # m: a fly-through target
    accel_rp_max: float = np.inf  # rad/s^2: roll/pitch angular acceleration limit (ATC_ACCEL_R/P_MAX)
    accel_y_max: float = np.inf  # rad/s^2: yaw (ATC_ACCEL_Y_MAX)
    k_yaw_i: float = 0.0  # 1/s^2: yaw-rate integrator (trims out an uncancelled rotor torque)


# A helicopter's rotor and cyclic make it a slower, gentler platform than a small quadcopter.
HELI_GAINS = RotorGains(k_att=4.0, k_rate=14.0, yaw_rate_max=1.0)


def gains_from_limits(base: RotorGains, lim: dict[str, np.ndarray]) -> RotorGains:
    """The base gains with a randomised vehicle's per-vehicle settings (arrays (N,)) put in."""
    return replace(
        base, tilt_max=lim["tilt_max"], accel_rp_max=lim["accel_rp_max"], accel_y_max=lim["accel_y_max"],
        k_rate=lim["k_rate"], k_att=lim["k_att"], yaw_rate_max=lim["yaw_rate_max"],
        v_up_max=lim["climb_max"], v_down_max=lim["descent_max"], a_slew=lim["wp_accel"],
        a_slew_z=np.minimum(lim["wp_accel"], 2.5), a_h_max=lim["wp_accel"] + 2.0, jerk_max=lim["jerk_max"][:, None],
        a_brake=0.6 * lim["wp_accel"], yaw_acc_max=np.minimum(lim["accel_y_max"], 4.0),
        k_yaw_i=0.25 * lim["k_rate"] ** 2 if "trim_roll" in lim else 0.0,
    )
