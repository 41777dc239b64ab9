"""Single-rotor helicopter (paper Sec. III-C, reference parameters of DESIGN.md).

The paper models the helicopter with the quadcopter's equations of motion; only
the map from actuators to thrust and torques differs:

    u1 = Tm, u2 = Tm l sin(cyclic_roll), u3 = Tm l sin(cyclic_pitch), u4 = Tr d

These are the reference's z-up quantities; they enter the NED/FRD equations
exactly as for the quadcopter (see :mod:`sim.airframes.quadcopter` for the frame
mapping): FRD torque = (u2, -u3, -u4). So, in NED terms, positive cyclic roll
rolls right (roll increases), positive cyclic pitch tilts the disc forward (pitch
decreases, nose down) and positive tail thrust yaws left (yaw decreases).
Controls are clipped to Tm in [0, 3 m g], Tr in [-2 m g, 2 m g] N and cyclic
angles to +-0.4 rad (wider than every paper scenario, which use up to 20 deg).

Tail rotor (off in the paper's helicopter, on in randomised ones): a real single
rotor helicopter's main rotor drags the fuselage round with a reaction torque that
grows with collective, Q = torque_coeff * Tm^1.5 (sign = rotor direction), and the
tail rotor that cancels it also pushes the tail sideways: a body-y (FRD) force Tr,
since a tail thrust Tr at distance d behind the mast gives the yaw torque Tr d.
In hover the main rotor must lean against that force, so the helicopter hangs
rolled by its hover trim angle (ArduPilot's ATC_HOVR_ROL_TRM), see :meth:`hover_trim`.
With ``torque_coeff = side_force = 0`` (the paper) the equations are the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import AirframeParams
from .kinematics import body_to_ned
from .quadcopter import RotorcraftBody


@dataclass(frozen=True)
class HelicopterParams(AirframeParams):
    """Reference helicopter (DESIGN.md)."""

    m: float = 1.5
    g: float = 9.81
    l: float = 0.3  # noqa: E741  (moment arm, the paper's symbol)
    d: float = 0.9
    Ixx: float = 0.03
    Iyy: float = 0.04
    Izz: float = 0.05
    k_drag_linear: float = 0.5
    k_drag_angular: float = 0.05
    cyclic_max: float = 0.4
    torque_coeff: float = 0.0  # main-rotor reaction torque per Tm^1.5 (z-up u4 sense, signed), 0: none
    side_force: float = 0.0  # 1: the tail thrust also pushes the body sideways (FRD y), 0: the paper

    @property
    def hover_thrust(self) -> float | np.ndarray:
        return self.m * self.g


def torque_coeff_for_trim(m: float | np.ndarray, g: float, d: float | np.ndarray,
                          trim_roll: float | np.ndarray) -> float | np.ndarray:
    """The reaction-torque coefficient that makes a helicopter hover rolled by ``trim_roll`` (rad, signed)."""
    return d * np.sin(trim_roll) / (np.sqrt(m * g) * np.cos(trim_roll) ** 1.5)


class Helicopter(RotorcraftBody):
    """Controls = (main thrust Tm N, tail thrust Tr N, cyclic roll rad, cyclic pitch rad)."""

    name = "helicopter"
    mav_type = 4
    control_names = ("main_thrust", "tail_thrust", "cyclic_roll", "cyclic_pitch")

    def __init__(self, params: HelicopterParams | None = None) -> None:
        self.params = params or HelicopterParams()
        P = self.params
        self._init_body(P.m, P.g, P.k_drag_linear, P.k_drag_angular, P.Ixx, P.Iyy, P.Izz)
        mg = P.m * P.g
        z = np.zeros_like(np.asarray(mg, float))
        cmax = z + P.cyclic_max
        self._lo = np.stack([z, -2.0 * mg + z, -cmax, -cmax], axis=-1)  # (4,) or (N, 4)
        self._hi = np.stack([3.0 * mg + z, 2.0 * mg + z, cmax, cmax], axis=-1)
        self._tail = bool(np.any(np.asarray(P.torque_coeff) != 0.0) or np.any(np.asarray(P.side_force) != 0.0))
        self._side_m = P.side_force / P.m

    def _accelerations(self, u: np.ndarray) -> np.ndarray:
        tml = u[0] * self.params.l
        out = np.empty((4, u.shape[1]))
        out[0] = u[0]
        out[1] = tml * np.sin(u[2])
        out[2] = tml * np.sin(u[3])
        out[3] = u[1] * self.params.d
        if self._tail:
            out[3] += self.params.torque_coeff * np.maximum(u[0], 0.0) ** 1.5
        out *= self._wrench_scale
        return out

    def rows_derivative(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """The rotorcraft equations, plus the tail rotor's side force along body y when modelled."""
        out = super().rows_derivative(x, u, wind)
        if self._tail:
            _, r01, _, _, r11, _, _, r21, _, *_ = body_to_ned(x[6], x[7], x[8])
            a = self._side_m * u[1]
            out[3] += a * r01
            out[4] += a * r11
            out[5] += a * r21
        return out

    def clip_control(self, control: np.ndarray) -> np.ndarray:
        return np.clip(control, self._lo, self._hi)

    def hover_trim(self) -> tuple[float | np.ndarray, np.ndarray]:
        """(roll, controls) of a still hover. Without a tail rotor: level, the main rotor carries the
        weight. With one (side force on): the roll at which the leaning main rotor balances the
        tail's side force, Tm = m g cos(roll), Tr = -m g sin(roll), Tr d + Q(Tm) = 0 (fixed point)."""
        P = self.params
        mg = P.m * P.g + np.zeros_like(np.asarray(P.d, float))
        roll = np.zeros_like(mg)
        if self._tail:
            for _ in range(60):
                roll = np.arcsin(np.clip(P.torque_coeff * (mg * np.cos(roll)) ** 1.5 / (mg * P.d), -0.5, 0.5))
        tm = mg * np.cos(roll)
        tail = -P.torque_coeff * tm**1.5 / P.d if self._tail else np.zeros_like(mg)
        u = np.stack(np.broadcast_arrays(tm, tail, 0.0 * roll, 0.0 * roll), axis=-1)
        return (roll if roll.ndim else float(roll)), u

    def trim_control(self, n: int) -> np.ndarray:
        """Hover controls (:meth:`hover_trim`); without a tail rotor: the main rotor carries the weight,
        no tail thrust, cyclic centred."""
        if not self._tail:
            out = np.zeros((n, 4))
            out[:, 0] = self.params.hover_thrust
            return out
        return np.broadcast_to(self.hover_trim()[1], (n, 4)).copy()
