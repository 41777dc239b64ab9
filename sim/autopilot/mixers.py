"""The rotorcraft autopilot's last step: total thrust and body torques to actuator commands (the
quadcopter's motor mixer inverted, the helicopter's main/tail rotor and cyclic equations)."""

from __future__ import annotations

import numpy as np

from ..airframes.base import col
from ..airframes.helicopter import Helicopter
from ..airframes.quadcopter import Quadcopter
from .shaping import clip

_YAW_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])  # rotor drag-torque directions of the mixer


def quad_motor_speeds(frame: Quadcopter, thrust: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Inverse of the motor mixer: total thrust (N,) and FRD torques (N, 3) -> motor speeds (N, 4).

    The mixer (reference, z-up) is u2 = l (T4 - T2), u3 = l (T1 - T3),
    u4 = kD/kT (T1 - T2 + T3 - T4), and the FRD torque is (u2, -u3, -u4). If a
    motor would leave its range the yaw torque is given up first.
    """
    P = frame.params
    u2, u3, u4 = tau[:, 0], -tau[:, 1], -tau[:, 2]
    t_min, t_max = P.kT * P.omega_min**2, P.kT * P.omega_max**2
    quarter, roll_d, pitch_d = 0.25 * thrust, u2 / (2 * P.l), u3 / (2 * P.l)
    base = np.empty((len(thrust), 4))
    base[:, 0] = quarter + pitch_d
    base[:, 1] = quarter - roll_d
    base[:, 2] = quarter - pitch_d
    base[:, 3] = quarter + roll_d
    t_min, t_max = col(t_min), col(t_max)
    base = clip(base, t_min, t_max)
    y = u4 * (P.kT / (4 * P.kD))
    y = np.where(np.abs(y) < 1e-12, 1e-12, y)[:, None] * _YAW_SIGNS  # per-motor yaw share, never 0
    room = np.where(y > 0, t_max - base, t_min - base) / y  # >= 0: how much of the yaw share fits
    scale = clip(room.min(axis=1), 0.0, 1.0)
    return np.sqrt(clip(base + scale[:, None] * y, t_min, t_max) * (1.0 / col(P.kT)))


def heli_controls(frame: Helicopter, thrust: np.ndarray, tau: np.ndarray,
                  rotor_torque: np.ndarray | float = 0.0) -> np.ndarray:
    """Main thrust, tail thrust and cyclic angles from the torque equations
    u2 = Tm l sin(cyclic roll), u3 = Tm l sin(cyclic pitch), u4 = Tr d + Q, FRD torque (u2, -u3, -u4);
    ``rotor_torque`` is the autopilot's estimate of the main rotor's reaction torque Q (H_COL2YAW)."""
    P = frame.params
    tm = clip(thrust, 0.2 * P.m * P.g, 2.5 * P.m * P.g)
    s_max = np.sin(P.cyclic_max)
    roll_c = np.arcsin(clip(tau[:, 0] / (tm * P.l), -s_max, s_max))
    pitch_c = np.arcsin(clip(-tau[:, 1] / (tm * P.l), -s_max, s_max))
    tail = clip((-tau[:, 2] - rotor_torque) / P.d, -2.0 * P.m * P.g, 2.0 * P.m * P.g)
    return np.stack([tm, tail, roll_c, pitch_c], axis=1)
