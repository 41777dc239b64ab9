"""Physics of the three airframes: hover, climb, fall, yaw sense, banked turns, frame mapping."""

from __future__ import annotations

import numpy as np
import pytest

from sim.airframes import CLASS_NAMES, MAV_TYPES, get_airframe
from sim.integrate import rollout
from sim.scenarios.paper import paper_batch

G = 9.81


def _zeros(n: int = 1) -> np.ndarray:
    return np.zeros((n, 12))


def _fw_trim_state(speed: float = 20.0) -> np.ndarray:
    fw = get_airframe("fixed-wing")
    _, alpha = fw.trim_elevator_alpha()
    x = _zeros()
    x[0, 2] = -100.0
    x[0, 7] = alpha  # pitch = alpha: level flight path
    x[0, 3] = speed
    return x


def test_registry_and_mav_types() -> None:
    assert CLASS_NAMES == ("quadcopter", "fixed-wing", "helicopter")
    assert MAV_TYPES == {"quadcopter": 2, "fixed-wing": 1, "helicopter": 4}
    for name in CLASS_NAMES:
        af = get_airframe(name)
        assert af.name == name and af.n_controls == 4
        assert af.trim_control(3).shape == (3, 4)
        assert all(isinstance(v, float) for v in af.params.as_dict().values())


@pytest.mark.parametrize("name", ["quadcopter", "helicopter"])
def test_rotorcraft_hover_holds(name: str) -> None:
    af = get_airframe(name)
    ro = rollout(af, _zeros(), af.trim_control(1), n_samples=1001)  # 10 s
    assert np.abs(ro.states[0, :, 0:3]).max() < 1e-3  # within a millimetre
    assert np.abs(ro.states[0, :, 3:]).max() < 1e-6


def test_quad_hover_speed_value() -> None:
    assert get_airframe("quadcopter").params.hover_omega == pytest.approx(202.2, abs=0.05)


def test_quad_minimum_motors_fall_near_g() -> None:
    af = get_airframe("quadcopter")
    u = af.clip_control(np.zeros((1, 4)))  # clipped up to 40 rad/s, the minimum
    assert np.all(u == 40.0)
    d = af.derivative(_zeros(), u)[0]
    assert 0.9 * G < d[5] < G  # +z NED is down; residual thrust is 4 kT 40^2 = 0.19 N
    assert np.abs(d[[3, 4, 9, 10, 11]]).max() < 1e-12
    ro = rollout(af, _zeros(), u, n_samples=101)
    # straight fall with linear drag: vz = a (1 - e^-kt) / k, z = a (t - (1 - e^-kt) / k) / k
    a, k, t = d[5], af.params.k_drag_linear / af.params.m, 1.0
    assert ro.states[0, -1, 5] == pytest.approx(a * (1 - np.exp(-k * t)) / k, rel=1e-8)
    assert ro.states[0, -1, 2] == pytest.approx(a * (t - (1 - np.exp(-k * t)) / k) / k, rel=1e-8)


@pytest.mark.parametrize("name,extra", [("quadcopter", np.array([25.0] * 4)),
                                        ("helicopter", np.array([3.0, 0, 0, 0]))])
def test_more_thrust_climbs(name: str, extra: np.ndarray) -> None:
    af = get_airframe(name)
    ro = rollout(af, _zeros(), af.trim_control(1) + extra, n_samples=201)
    assert ro.states[0, -1, 2] < -0.5 and ro.states[0, -1, 5] < 0  # altitude up = z down


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_positive_yaw_rate_turns_clockwise_from_above(name: str) -> None:
    af = get_airframe(name)
    x = _fw_trim_state() if name == "fixed-wing" else _zeros()
    x[0, 11] = 0.3
    # 0.1 s: the fixed-wing's weathercock stability (Cn_beta) soon swings its nose back
    ro = rollout(af, x, af.trim_control(1), n_samples=11)
    yaw = ro.states[0, :, 8]
    assert np.all(np.diff(yaw) > 0) and yaw[-1] > 0.02
    # the nose (body x in NED: cos(yaw) cos(pitch), sin(yaw) cos(pitch)) swings from north to east
    nose_east = np.sin(yaw[-1]) * np.cos(ro.states[0, -1, 7])
    assert nose_east > 0.02


def test_moving_vehicle_velocity_heading_follows_positive_yaw_rate() -> None:
    """A fixed-wing in a coordinated right turn (r = g tan(roll) / V > 0): yaw and the
    direction of the velocity both increase together, clockwise seen from above."""
    fw = get_airframe("fixed-wing")
    x = _fw_trim_state()
    roll = np.radians(20.0)
    x[0, 6] = roll
    x[0, 11] = G * np.tan(roll) / 20.0 * np.cos(roll)  # body yaw rate of the turn
    x[0, 10] = G * np.tan(roll) / 20.0 * np.sin(roll)
    ro = rollout(fw, x, fw.trim_control(1), n_samples=301)
    course = np.unwrap(np.arctan2(ro.states[0, :, 4], ro.states[0, :, 3]))
    yaw = ro.states[0, :, 8]
    assert yaw[-1] > 0.3 and course[-1] > 0.3
    assert np.abs(course - yaw).max() < 0.15


def test_fixed_wing_keeps_flying_near_trim() -> None:
    fw = get_airframe("fixed-wing")
    ro = rollout(fw, _fw_trim_state(), fw.trim_control(1), n_samples=1001)
    speed = np.linalg.norm(ro.states[0, :, 3:6], axis=1)
    assert np.abs(speed - 20.0).max() < 3.0
    assert np.abs(ro.states[0, :, 6:8]).max() < 0.2  # stays near wings level
    assert abs(ro.states[0, -1, 2] - ro.states[0, 0, 2]) < 30.0
    assert ro.states[0, -1, 0] > 180.0  # flew ~200 m north


def test_fixed_wing_bank_right_turns_right() -> None:
    fw = get_airframe("fixed-wing")
    x = _fw_trim_state()
    x[0, 6] = np.radians(20.0)  # right wing down
    ro = rollout(fw, x, fw.trim_control(1), n_samples=501)
    course = np.arctan2(ro.states[0, :, 4], ro.states[0, :, 3])
    assert course[-1] > 0.3 and ro.states[0, -1, 8] > 0.3  # heading and yaw increase: right turn
    x[0, 6] = -np.radians(20.0)
    ro = rollout(fw, x, fw.trim_control(1), n_samples=501)
    assert np.arctan2(ro.states[0, -1, 4], ro.states[0, -1, 3]) < -0.3


# --- the NED/FRD equations against the paper's z-up equations, written independently here ----

def _zup_rotorcraft(state: np.ndarray, wrench: np.ndarray, m: float, inertia: np.ndarray,
                    kv: float, kw: float) -> np.ndarray:
    """Paper rotorcraft equations, z-up world, FLU body, one vehicle."""
    v = state[3:6]
    phi, theta, psi = state[6:9]
    w = state[9:12]
    c, s = np.cos, np.sin
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    rot = rz @ ry @ rx
    acc = (rot @ np.array([0, 0, wrench[0]]) - kv * v) / m + np.array([0, 0, -G])
    wdot = np.linalg.solve(inertia, wrench[1:] - kw * w - np.cross(w, inertia @ w))
    W = np.array([[1, s(phi) * np.tan(theta), c(phi) * np.tan(theta)],
                  [0, c(phi), -s(phi)], [0, s(phi) / c(theta), c(phi) / c(theta)]])
    return np.concatenate([v, acc, W @ w, wdot])


S12 = np.array([1, -1, -1, 1, -1, -1, 1, -1, -1, 1, -1, -1], dtype=float)


@pytest.mark.parametrize("name", ["quadcopter", "helicopter"])
def test_rotorcraft_ned_is_conjugate_of_paper_zup(name: str) -> None:
    af = get_airframe(name)
    P = af.params
    rng = np.random.default_rng(5)
    inertia = np.diag([P.Ixx, P.Iyy, P.Izz])
    for _ in range(20):
        zup = rng.normal(size=12)
        zup[6:8] = rng.uniform(-1.2, 1.2, 2)
        if name == "quadcopter":
            u = rng.uniform(100, 300, 4)
            T, tau = P.kT * u**2, P.kD * u**2
            wrench = np.array([T.sum(), P.l * (T[3] - T[1]), P.l * (T[0] - T[2]),
                               tau[0] - tau[1] + tau[2] - tau[3]])
        else:
            u = np.array([rng.uniform(5, 25), rng.uniform(-10, 10), *rng.uniform(-0.3, 0.3, 2)])
            wrench = np.array([u[0], u[0] * P.l * np.sin(u[2]), u[0] * P.l * np.sin(u[3]), u[1] * P.d])
        ref = _zup_rotorcraft(zup, wrench, P.m, inertia, P.k_drag_linear, P.k_drag_angular)
        ours = af.derivative((zup * S12)[None], u[None])[0]
        np.testing.assert_allclose(ours, ref * S12, rtol=1e-10, atol=1e-10)


def test_fixed_wing_matches_body_velocity_equations() -> None:
    """dv_ned/dt = R (dv_b/dt + w x v_b) with the reference's body-axis force equations."""
    fw = get_airframe("fixed-wing")
    P = fw.params
    rng = np.random.default_rng(9)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-0.8, 0.8, 3)
        c, s = np.cos, np.sin
        rot = (np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
               @ np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
               @ np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]]))
        vb = np.array([rng.uniform(12, 28), *rng.uniform(-2, 2, 2)])
        w = rng.uniform(-0.5, 0.5, 3)
        u = np.array([rng.uniform(0, 1), *rng.uniform(-0.2, 0.2, 3)])
        V = np.linalg.norm(vb)
        alpha, beta = np.arctan2(vb[2], vb[0]), np.arcsin(vb[1] / V)
        qS = 0.5 * P.rho * V**2 * P.S
        qn, pn = w[1] * P.c / (2 * V), w[0] * P.b / (2 * V)
        CL = P.CL0 + P.CL_alpha * alpha + P.CL_q * qn + P.CL_de * u[2]
        CD = P.CD0 + P.CD_alpha * alpha + P.CD_q * qn + P.CD_de * u[2]
        CY = P.CY0 + P.CY_beta * beta + P.CY_p * pn + P.CY_dr * u[3]
        Cl = P.Cl0 + P.Cl_beta * beta + P.Cl_p * pn + P.Cl_da * u[1]
        Cm = P.Cm0 + P.Cm_alpha * alpha + P.Cm_q * qn + P.Cm_de * u[2]
        Cn = P.Cn0 + P.Cn_beta * beta + P.Cn_p * pn + P.Cn_dr * u[3]
        omega = u[0] * P.prop_rpm_max * 2 * np.pi / 60
        thrust = P.rho * P.prop_diameter**4 / (4 * np.pi**2) * omega**2 * P.Ct
        F = np.array([qS * (-CD * c(alpha) + CL * s(alpha)) + thrust, qS * CY,
                      qS * (-CD * s(alpha) - CL * c(alpha))]) + P.m * rot.T @ np.array([0, 0, G])
        vb_dot = F / P.m - np.cross(w, vb)
        inertia = np.array([[P.Ixx, 0, -P.Ixz], [0, P.Iyy, 0], [-P.Ixz, 0, P.Izz]])
        tau = qS * np.array([P.b * Cl, P.c * Cm, P.b * Cn])
        w_dot = np.linalg.solve(inertia, tau - np.cross(w, inertia @ w))
        x = np.concatenate([[1.0, 2.0, -100.0], rot @ vb, [roll, pitch, yaw], w])
        d = fw.derivative(x[None], u[None])[0]
        np.testing.assert_allclose(d[0:3], rot @ vb, rtol=1e-12)
        np.testing.assert_allclose(d[3:6], rot @ (vb_dot + np.cross(w, vb)), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d[9:12], w_dot, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_wind_acts_on_air_relative_velocity_only(name: str) -> None:
    """Flying at v_air in wind w gives the same accelerations as v_air in still air."""
    af = get_airframe(name)
    x = _fw_trim_state() if name == "fixed-wing" else _zeros()
    x[0, 9:12] = [0.1, -0.05, 0.2]
    wind = np.array([[3.0, -4.0, 0.5]])
    still = af.derivative(x, af.trim_control(1))
    moved = x.copy()
    moved[0, 3:6] += wind[0]
    windy = af.derivative(moved, af.trim_control(1), wind)
    np.testing.assert_allclose(windy[0, 3:], still[0, 3:], rtol=1e-12, atol=1e-12)
    assert np.abs(windy - af.derivative(moved, af.trim_control(1))).max() > 1e-3


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_pitch_singularity_stays_finite(name: str) -> None:
    af = get_airframe(name)
    x = _fw_trim_state() if name == "fixed-wing" else _zeros()
    x = np.repeat(x, 3, axis=0)
    x[:, 7] = [np.pi / 2, -np.pi / 2, np.pi / 2 + 1e-12]
    x[:, 9:12] = 0.4
    assert np.isfinite(af.derivative(x, af.trim_control(3))).all()


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_paper_runs_finite(name: str) -> None:
    b = paper_batch(name, 120, 10.0, 100.0, np.random.default_rng(11))
    assert np.isfinite(b.states).all() and np.isfinite(b.derivatives).all()
