"""Fixed-wing aircraft (paper Sec. III-B, reference parameters of DESIGN.md).

The reference model integrates body velocities (u, v, w); here the canonical
NED/FRD state is integrated directly, which is the same dynamics:

    v_b     = R^T (v_ned - wind)                       air-relative body velocity
    F_b     = aero(alpha, beta, rates, surfaces) + prop thrust (body x)
    dv/dt   = R F_b / m + g e_z                        (equals the body equations
                                                         with their w x v terms)
    dw/dt   = I^-1 (tau - w x I w),  I = [[Ixx,0,-Ixz],[0,Iyy,0],[-Ixz,0,Izz]]
    deta/dt = W(roll, pitch) w

Aerodynamics: alpha = atan2(w, u), beta = asin(v / V); coefficients are linear
in alpha, beta, the normalised rates (q c / 2V, p b / 2V) and the deflections;
lift and drag are rotated from the wind axes into body axes. Propeller thrust =
rho D^4 / (4 pi^2) * Omega^2 * Ct with Omega = throttle * 8000 rpm. The airspeed
is floored at 1e-3 m/s (as the reference does) so V -> 0 stays finite.

Controls (throttle 0..1, aileron, elevator, rudder in rad) keep the reference's
signs: positive aileron rolls right, positive elevator pitches nose down,
positive rudder yaws left. Deflections are clipped to +-0.35, +-0.44, +-0.52 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Airframe, AirframeParams
from .kinematics import body_to_ned, euler_rates

V_MIN = 1e-3  # airspeed floor (m/s) guarding alpha, beta and the normalised rates


@dataclass(frozen=True)
class FixedWingParams(AirframeParams):
    """Reference fixed-wing (DESIGN.md)."""

    m: float = 1.0
    g: float = 9.81
    Ixx: float = 0.03
    Iyy: float = 0.04
    Izz: float = 0.05
    Ixz: float = 0.01
    rho: float = 1.225
    S: float = 0.3
    b: float = 1.5
    c: float = 0.2
    CD0: float = 0.02
    CL0: float = 0.1
    Cm0: float = 0.0
    CY0: float = 0.0
    Cl0: float = 0.0
    Cn0: float = 0.0
    CD_alpha: float = 0.05
    CL_alpha: float = 5.7
    Cm_alpha: float = -0.8
    CY_beta: float = -0.1
    Cl_beta: float = -0.1
    Cn_beta: float = 0.1
    CD_q: float = 0.0
    CL_q: float = 0.0
    Cm_q: float = -2.0
    CY_p: float = 0.0
    Cl_p: float = -0.5
    Cn_p: float = -0.02
    CD_de: float = 0.0
    CL_de: float = 0.5
    Cm_de: float = -1.0
    CY_dr: float = 0.1
    Cl_da: float = 0.3
    Cn_dr: float = -0.1
    prop_rpm_max: float = 8000.0
    prop_diameter: float = 0.25
    Ct: float = 0.1
    trim_airspeed: float = 20.0
    trim_throttle: float = 0.5
    aileron_max: float = 0.35
    elevator_max: float = 0.44
    rudder_max: float = 0.52


class FixedWing(Airframe):
    """Controls = (throttle 0..1, aileron rad, elevator rad, rudder rad)."""

    name = "fixed-wing"
    mav_type = 1
    control_names = ("throttle", "aileron", "elevator", "rudder")

    def __init__(self, params: FixedWingParams | None = None) -> None:
        self.params = P = params or FixedWingParams()
        # per-vehicle parameters (randomised airframes) make the inertia (3, 3, N) and the
        # coefficient table (6, 8, N); one airframe keeps plain matrices (the paper's fast path)
        self._batched = P.per_vehicle
        z = np.zeros_like(np.asarray(P.m * P.Ixx * P.b * P.c, float))
        self._inertia = np.array([[P.Ixx + z, z, -P.Ixz + z], [z, P.Iyy + z, z], [-P.Ixz + z, z, P.Izz + z]])
        if self._batched:
            self._inv_inertia = np.linalg.inv(self._inertia.transpose(2, 0, 1)).transpose(1, 2, 0)
        else:
            self._inv_inertia = np.linalg.inv(self._inertia)
        omega_max = P.prop_rpm_max * 2.0 * np.pi / 60.0
        self._k_prop_m = P.rho * P.prop_diameter**4 / (4.0 * np.pi**2) * omega_max**2 * P.Ct / P.m
        # coefficient table over features (1, alpha, beta, qc/2V, pb/2V, aileron, elevator, rudder);
        # force rows are divided by m, moment rows multiplied by their reference length
        o = 0.0 + z
        coef = np.array([
            [P.CL0 + z, P.CL_alpha + z, o, P.CL_q + z, o, o, P.CL_de + z, o],
            [P.CD0 + z, P.CD_alpha + z, o, P.CD_q + z, o, o, P.CD_de + z, o],
            [P.CY0 + z, o, P.CY_beta + z, o, P.CY_p + z, o, o, P.CY_dr + z],
            [P.Cl0 + z, o, P.Cl_beta + z, o, P.Cl_p + z, P.Cl_da + z, o, o],
            [P.Cm0 + z, P.Cm_alpha + z, o, P.Cm_q + z, o, o, P.Cm_de + z, o],
            [P.Cn0 + z, o, P.Cn_beta + z, o, P.Cn_p + z, o, o, P.Cn_dr + z],
        ])
        self._coef = coef * np.array([1 / P.m + z, 1 / P.m + z, 1 / P.m + z, P.b + z, P.c + z, P.b + z])[:, None]
        self._half_rho_S = 0.5 * P.rho * P.S
        self._lo = np.stack(np.broadcast_arrays(o, -P.aileron_max + z, -P.elevator_max + z, -P.rudder_max + z), -1)
        self._hi = np.stack(np.broadcast_arrays(1.0 + z, P.aileron_max + z, P.elevator_max + z, P.rudder_max + z), -1)

    def rows_derivative(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """d(state)/dt in row layout: x (12, N), u (4, N), wind (3, N) or None -> (12, N)."""
        P = self.params
        n = x.shape[1]
        *rot, cr, sr, cp, sp = body_to_ned(x[6], x[7], x[8])
        R = np.array(rot).reshape(3, 3, n)  # body FRD -> NED, R = Rz(yaw) Ry(pitch) Rx(roll)
        v_air = x[3:6] if wind is None else x[3:6] - wind
        vb = np.einsum("ijn,in->jn", R, v_air)  # R^T v: air-relative body velocity (u, v, w)
        V = np.maximum(np.sqrt(np.einsum("in,in->n", vb, vb)), V_MIN)
        alpha = np.arctan2(vb[2], vb[0])
        inv2V = 0.5 / V
        feat = np.empty((8, n))
        feat[0] = 1.0
        feat[1] = alpha
        feat[2] = np.arcsin(np.clip(vb[1] * (2.0 * inv2V), -1.0, 1.0))  # beta
        feat[3] = x[10] * (P.c * inv2V)  # q c / 2V
        feat[4] = x[9] * (P.b * inv2V)  # p b / 2V
        feat[5:8] = u[1:4]
        # rows CL/m, CD/m, CY/m, b Cl, c Cm, b Cn
        C = np.einsum("ijn,jn->in", self._coef, feat) if self._batched else self._coef @ feat
        qS = self._half_rho_S * V * V
        ca, sa = np.cos(alpha), np.sin(alpha)
        F = np.empty((3, n))  # body specific force (aero + propeller), m/s^2
        F[0] = qS * (C[0] * sa - C[1] * ca) + self._k_prop_m * (u[0] * u[0])
        F[1] = qS * C[2]
        F[2] = -qS * (C[1] * sa + C[0] * ca)
        out = np.empty((12, n))
        out[0:3] = x[3:6]
        out[3:6] = np.einsum("ijn,jn->in", R, F)
        out[5] += P.g
        euler_rates(out, x, cr, sr, cp, sp)
        p, q, r = x[9], x[10], x[11]
        h = np.einsum("ijn,jn->in", self._inertia, x[9:12]) if self._batched else self._inertia @ x[9:12]
        M = qS * C[3:6]
        M[0] -= q * h[2] - r * h[1]  # minus w x I w
        M[1] -= r * h[0] - p * h[2]
        M[2] -= p * h[1] - q * h[0]
        out[9:12] = np.einsum("ijn,jn->in", self._inv_inertia, M) if self._batched else self._inv_inertia @ M
        return out

    def clip_control(self, control: np.ndarray) -> np.ndarray:
        return np.clip(control, self._lo, self._hi)

    def trim_elevator_alpha(self) -> tuple[float | np.ndarray, float | np.ndarray]:
        """(elevator, alpha) of wings-level flight at trim airspeed: lift = weight, Cm = 0
        (per vehicle if the parameters are)."""
        P = self.params
        cl_req = P.m * P.g / (self._half_rho_S * P.trim_airspeed**2)
        # [[CL_alpha, CL_de], [Cm_alpha, Cm_de]] (alpha, de) = (cl_req - CL0, -Cm0), by Cramer's rule
        det = P.CL_alpha * P.Cm_de - P.CL_de * P.Cm_alpha
        r1, r2 = cl_req - P.CL0, -P.Cm0
        alpha = (r1 * P.Cm_de - P.CL_de * r2) / det
        de = (P.CL_alpha * r2 - P.Cm_alpha * r1) / det
        if np.ndim(alpha):
            return de, alpha
        return float(de), float(alpha)

    def trim_control(self, n: int) -> np.ndarray:
        """Throttle 0.5 and the elevator that balances pitch at 20 m/s level (about -0.005 rad,
        the reference's cruise value); the thrust slightly exceeds drag, so it climbs gently."""
        out = np.zeros((n, 4))
        out[:, 0] = self.params.trim_throttle
        out[:, 2] = self.trim_elevator_alpha()[0]
        return out
