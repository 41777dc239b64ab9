"""Quadcopter (paper Sec. III-A, reference parameters of DESIGN.md) and the rotorcraft body
the helicopter shares.

Frames. The paper writes the rotorcraft equations z-up: world (x, y, z-up), body
FLU, R = Rz(psi) Ry(theta) Rx(phi), thrust along +z body, gravity along -z. This
module reports the canonical NED/FRD state instead, obtained by conjugating with
S = diag(1, -1, -1) (a rotation by pi about x, so cross products are preserved):

    north = x, east = -y, down = -z          (positions and velocities alike)
    roll = phi, pitch = -theta, yaw = -psi   (R_ned = S R_zup S = Rz(yaw) Ry(pitch) Rx(roll))
    p = p, q = -q, r = -r                    (body FRD = S body FLU)

Written directly in NED/FRD the equations become

    dv/dt  = (-u1 R e_z - k_v (v - wind)) / m + g e_z      (thrust along -z body)
    dw/dt  = I^-1 (tau - k_w w - w x I w),  tau = (u2, -u3, -u4)
    deta/dt = W(roll, pitch) w                              (the usual ZYX Euler-rate matrix)

with u1..u4 from the reference mixer unchanged, so the same motor speeds give the
same physics as the paper: hover holds, more thrust climbs (z decreases), and a
positive FRD yaw rate turns the heading clockwise seen from above.

Controls keep the reference meaning (motor speeds in rad/s, rotor i at index i-1):
u2 = l (T4 - T2) rolls right (NED roll increases), u3 = l (T1 - T3) pitches nose
down (NED pitch decreases), u4 = tau1 - tau2 + tau3 - tau4 yaws left (NED yaw decreases).

Euler-rate singularity: W contains 1/cos(pitch). Open-loop paper runs can tumble
through pitch = +-90 deg, so |cos(pitch)| is clamped to >= 1e-6 (sign kept). The
yaw rate is then huge but finite, never NaN/Inf.

All dynamics work on "rows": arrays shaped (12, N) (one row per state component),
which keeps each numpy operation on a contiguous vector of N vehicles. The public
``derivative`` takes and returns (N, 12) like every airframe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Airframe, AirframeParams, col
from .kinematics import euler_rates


@dataclass(frozen=True)
class QuadcopterParams(AirframeParams):
    """Reference quadcopter (DESIGN.md)."""

    m: float = 0.5
    g: float = 9.81
    l: float = 0.2  # noqa: E741  (arm length, the paper's symbol)
    kT: float = 3e-5
    kD: float = 1e-6
    k_drag_linear: float = 0.5
    k_drag_angular: float = 0.02
    Ixx: float = 5e-3
    Iyy: float = 5e-3
    Izz: float = 9e-3
    omega_min: float = 40.0
    omega_max: float = 400.0

    @property
    def hover_omega(self) -> float | np.ndarray:
        """Motor speed at which four rotors carry the weight: sqrt(m g / (4 kT)) (per vehicle if drawn)."""
        w = np.sqrt(self.m * self.g / (4.0 * self.kT))
        return w if isinstance(w, np.ndarray) and w.ndim else float(w)


def _rows(*values: float | np.ndarray) -> np.ndarray:
    """Stack scalars or (N,) arrays into row factors (k, 1) or (k, N) for the (k, N) row layout."""
    vals = np.broadcast_arrays(*[np.asarray(v, float) for v in values])
    return np.stack(vals).reshape(len(values), -1)


class RotorcraftBody(Airframe):
    """Shared rotorcraft equations (paper eqs. for translational and rotational
    acceleration), given a map from controls to (u1, u2, u3, u4) in the z-up sense."""

    def _init_body(self, m: float, g: float, k_v: float, k_w: float,
                   Ixx: float, Iyy: float, Izz: float) -> None:
        # parameters are floats or per-vehicle (N,) arrays; the row factors below are (k, 1) or (k, N)
        self.g = g
        self._kv_m = k_v / m
        # scaling of (u1, u2, u3, u4) into NED accelerations: (-u1/m, u2/Ixx, -u3/Iyy, -u4/Izz)
        self._wrench_scale = _rows(-1.0 / m, 1.0 / Ixx, -1.0 / Iyy, -1.0 / Izz)
        self._kw_I = k_w / _rows(Ixx, Iyy, Izz)
        # gyroscopic factors of -I^-1 (w x I w) for a diagonal I
        self._gyro = _rows((Izz - Iyy) / Ixx, (Ixx - Izz) / Iyy, (Iyy - Ixx) / Izz)

    def _accelerations(self, u: np.ndarray) -> np.ndarray:
        """(4, N) rows (-u1/m, u2/Ixx, -u3/Iyy, -u4/Izz) from control rows (nc, N)."""
        raise NotImplementedError

    def rows_derivative(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """d(state)/dt in row layout: x (12, N), u (nc, N), wind (3, N) or None -> (12, N)."""
        a = self._accelerations(u)
        c = np.cos(x[6:9])
        s = np.sin(x[6:9])
        cr, cp, cy = c
        sr, sp, sy = s
        out = np.empty((12, x.shape[1]))
        out[0:3] = x[3:6]
        f = a[0]  # -u1/m: thrust acceleration along body z (down)
        spcr_f = sp * cr * f
        sr_f = sr * f
        out[3] = cy * spcr_f + sy * sr_f
        out[4] = sy * spcr_f - cy * sr_f
        out[5] = cp * cr * f + self.g
        v_air = x[3:6] if wind is None else x[3:6] - wind
        out[3:6] -= self._kv_m * v_air
        euler_rates(out, x, cr, sr, cp, sp)
        w = x[9:12]
        # I^-1 (tau - k_w w - w x I w) for diagonal I: gyroscopic terms g_i * (q r, p r, p q)
        out[9:12] = a[1:4] - self._kw_I * w - self._gyro * (w[[1, 0, 0]] * w[[2, 2, 1]])
        return out


class Quadcopter(RotorcraftBody):
    """Four rotors, controls = motor speeds w1..w4 (rad/s), clipped to [40, 400]."""

    name = "quadcopter"
    mav_type = 2
    control_names = ("w1", "w2", "w3", "w4")

    def __init__(self, params: QuadcopterParams | None = None) -> None:
        self.params = params or QuadcopterParams()
        P = self.params
        self._init_body(P.m, P.g, P.k_drag_linear, P.k_drag_angular, P.Ixx, P.Iyy, P.Izz)
        # u1 = kT sum w^2, u2 = l kT (w4^2 - w2^2), u3 = l kT (w1^2 - w3^2),
        # u4 = kD (w1^2 - w2^2 + w3^2 - w4^2), each times its factor of _wrench_scale
        self._scale = self._wrench_scale * _rows(P.kT, P.l * P.kT, P.l * P.kT, P.kD)

    def _accelerations(self, u: np.ndarray) -> np.ndarray:
        # explicit differences (not a mixer matrix product): equal motor speeds give exactly zero torque
        s = u * u
        out = np.empty_like(s)
        out[0] = (s[0] + s[2]) + (s[1] + s[3])
        out[1] = s[3] - s[1]
        out[2] = s[0] - s[2]
        out[3] = (s[0] + s[2]) - (s[1] + s[3])
        out *= self._scale
        return out

    def clip_control(self, control: np.ndarray) -> np.ndarray:
        return np.clip(control, col(self.params.omega_min), col(self.params.omega_max))

    def trim_control(self, n: int) -> np.ndarray:
        """All four motors at hover speed (202.2 rad/s with the reference parameters)."""
        return np.broadcast_to(col(self.params.hover_omega), (n, 4)).copy()
