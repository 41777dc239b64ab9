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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import AirframeParams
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

    @property
    def hover_thrust(self) -> float:
        return self.m * self.g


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
        self._lo = np.array([0.0, -2.0 * mg, -P.cyclic_max, -P.cyclic_max])
        self._hi = np.array([3.0 * mg, 2.0 * mg, P.cyclic_max, P.cyclic_max])

    def _accelerations(self, u: np.ndarray) -> np.ndarray:
        tml = u[0] * self.params.l
        out = np.empty((4, u.shape[1]))
        out[0] = u[0]
        out[1] = tml * np.sin(u[2])
        out[2] = tml * np.sin(u[3])
        out[3] = u[1] * self.params.d
        out *= self._wrench_scale[:, None]
        return out

    def clip_control(self, control: np.ndarray) -> np.ndarray:
        return np.clip(control, self._lo, self._hi)

    def trim_control(self, n: int) -> np.ndarray:
        """Main rotor carries the weight, no tail thrust, cyclic centred."""
        out = np.zeros((n, 4))
        out[:, 0] = self.params.hover_thrust
        return out
