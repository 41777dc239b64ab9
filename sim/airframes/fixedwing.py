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
from .quadcopter import body_to_ned, euler_rates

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
        inertia = np.array([[P.Ixx, 0.0, -P.Ixz], [0.0, P.Iyy, 0.0], [-P.Ixz, 0.0, P.Izz]])
        inv = np.linalg.inv(inertia)
        self._i00, self._i02, self._i11, self._i22 = inv[0, 0], inv[0, 2], inv[1, 1], inv[2, 2]
        omega_max = P.prop_rpm_max * 2.0 * np.pi / 60.0
        self._k_prop = P.rho * P.prop_diameter**4 / (4.0 * np.pi**2) * omega_max**2 * P.Ct
        self._half_rho_S = 0.5 * P.rho * P.S
        self._lo = np.array([0.0, -P.aileron_max, -P.elevator_max, -P.rudder_max])
        self._hi = np.array([1.0, P.aileron_max, P.elevator_max, P.rudder_max])

    def rows_derivative(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """d(state)/dt in row layout: x (12, N), u (4, N), wind (3, N) or None -> (12, N)."""
        P = self.params
        R00, R01, R02, R10, R11, R12, R20, R21, R22, cr, sr, cp, sp = body_to_ned(x[6], x[7], x[8])
        vn, ve, vd = x[3], x[4], x[5]
        if wind is not None:
            vn, ve, vd = vn - wind[0], ve - wind[1], vd - wind[2]
        ub = R00 * vn + R10 * ve + R20 * vd
        vb = R01 * vn + R11 * ve + R21 * vd
        wb = R02 * vn + R12 * ve + R22 * vd
        V = np.maximum(np.sqrt(ub * ub + vb * vb + wb * wb), V_MIN)
        alpha = np.arctan2(wb, ub)
        beta = np.arcsin(np.clip(vb / V, -1.0, 1.0))
        qS = self._half_rho_S * V * V
        p, q, r = x[9], x[10], x[11]
        thr, da, de, dr = u[0], u[1], u[2], u[3]
        inv2V = 0.5 / V
        qn = q * (P.c * inv2V)
        pn = p * (P.b * inv2V)
        CL = P.CL0 + P.CL_alpha * alpha + P.CL_q * qn + P.CL_de * de
        CD = P.CD0 + P.CD_alpha * alpha + P.CD_q * qn + P.CD_de * de
        CY = P.CY0 + P.CY_beta * beta + P.CY_p * pn + P.CY_dr * dr
        Cl = P.Cl0 + P.Cl_beta * beta + P.Cl_p * pn + P.Cl_da * da
        Cm = P.Cm0 + P.Cm_alpha * alpha + P.Cm_q * qn + P.Cm_de * de
        Cn = P.Cn0 + P.Cn_beta * beta + P.Cn_p * pn + P.Cn_dr * dr
        ca, sa = np.cos(alpha), np.sin(alpha)
        # body-frame specific forces (aero + propeller) per unit mass
        k = qS * (1.0 / P.m)
        fx = k * (CL * sa - CD * ca) + (self._k_prop / P.m) * thr * thr
        fy = k * CY
        fz = -k * (CD * sa + CL * ca)
        out = np.empty((12, x.shape[1]))
        out[0:3] = x[3:6]
        out[3] = R00 * fx + R01 * fy + R02 * fz
        out[4] = R10 * fx + R11 * fy + R12 * fz
        out[5] = R20 * fx + R21 * fy + R22 * fz + P.g
        out[6], out[7], out[8] = euler_rates(p, q, r, cr, sr, cp, sp)
        # moments minus the gyroscopic term w x I w
        hx = P.Ixx * p - P.Ixz * r
        hy = P.Iyy * q
        hz = P.Izz * r - P.Ixz * p
        mx = qS * (P.b * Cl) - (q * hz - r * hy)
        my = qS * (P.c * Cm) - (r * hx - p * hz)
        mz = qS * (P.b * Cn) - (p * hy - q * hx)
        out[9] = self._i00 * mx + self._i02 * mz
        out[10] = self._i11 * my
        out[11] = self._i02 * mx + self._i22 * mz
        return out

    def derivative(self, state: np.ndarray, control: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        state = np.atleast_2d(np.asarray(state, dtype=float))
        control = np.atleast_2d(np.asarray(control, dtype=float))
        w = None if wind is None else np.atleast_2d(np.asarray(wind, dtype=float)).T
        return np.ascontiguousarray(self.rows_derivative(state.T, control.T, w).T)

    def clip_control(self, control: np.ndarray) -> np.ndarray:
        return np.clip(control, self._lo, self._hi)

    def trim_elevator_alpha(self) -> tuple[float, float]:
        """(elevator, alpha) of wings-level flight at trim airspeed: lift = weight, Cm = 0."""
        P = self.params
        cl_req = P.m * P.g / (self._half_rho_S * P.trim_airspeed**2)
        a = np.array([[P.CL_alpha, P.CL_de], [P.Cm_alpha, P.Cm_de]])
        alpha, de = np.linalg.solve(a, [cl_req - P.CL0, -P.Cm0])
        return float(de), float(alpha)

    def trim_control(self, n: int) -> np.ndarray:
        """Throttle 0.5 and the elevator that balances pitch at 20 m/s level (about -0.005 rad,
        the reference's cruise value); the thrust slightly exceeds drag, so it climbs gently."""
        out = np.zeros((n, 4))
        out[:, 0] = self.params.trim_throttle
        out[:, 2] = self.trim_elevator_alpha()[0]
        return out
