"""Numerics of the batched RK4 integrator: agreement with solve_ivp, order, batching, contract.

Tolerances. The reference solution is scipy's DOP853 with rtol = atol = 1e-9.
Our fixed-step RK4 at dt = 0.01 s must agree within 2e-3 absolute on every
state component over 5 s of paper scenarios (measured worst case ~5e-4, on
fixed-wing rolls; rotorcraft ~1e-6). Helicopter runs spinning at 200-330 rad/s
go through ``rollout_resolved`` (refined steps); for them we require body rates
within 2e-3 rad/s, the roll/pitch envelope within 1e-2 rad and positions within
10 m over 5 s (the phase of the fast wobble drifts; the reference
implementation's own solve_ivp(rtol=1e-3) data are off by tens of metres there).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.airframes import CLASS_NAMES, get_airframe
from sim.integrate import rollout, rollout_resolved
from sim.scenarios.paper import paper_batch, sample_initial

T5 = 501  # 5 s at 100 Hz


def _reference(af, x0: np.ndarray, u: np.ndarray, n: int = T5, tol: float = 1e-9) -> np.ndarray:
    sol = solve_ivp(lambda t, y: af.derivative(y[None], u[None])[0], (0.0, (n - 1) * 0.01), x0,
                    t_eval=np.arange(n) * 0.01, method="DOP853", rtol=tol, atol=tol)
    assert sol.success
    return sol.y.T


def _reference_together(af, x0: np.ndarray, u: np.ndarray, n: int = T5, tol: float = 1e-9) -> np.ndarray:
    """(k, n, 12): like :func:`_reference`, the k runs integrated as one system (one Python call of the
    derivative per solver stage for all of them). The solver's error norm is an RMS over all 12k
    components, so ``tol / sqrt(k)`` keeps each run's own error within what ``tol`` allowed alone."""
    k = len(x0)

    def f(t, y):
        return af.derivative(y.reshape(k, 12), u).ravel()

    tol = tol / np.sqrt(k)
    sol = solve_ivp(f, (0.0, (n - 1) * 0.01), x0.ravel(), t_eval=np.arange(n) * 0.01, method="DOP853",
                    rtol=tol, atol=tol)
    assert sol.success
    return sol.y.T.reshape(n, k, 12).transpose(1, 0, 2)


def _pick(name: str, wanted: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    af = get_airframe(name)
    x0, u, names = sample_initial(af, 200, np.random.default_rng(7))
    idx = [names.index(w) for w in wanted]
    return x0[idx], u[idx], [names[i] for i in idx]


CASES = {
    "quadcopter": ("pitch_forward", "disturbed", "yaw_left", "climb"),
    "fixed-wing": ("roll_right", "disturbed", "climb", "yaw_left"),
    "helicopter": ("cyclicRoll_left", "x_positive", "ascend"),
}


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_rk4_matches_solve_ivp_on_paper_scenarios(name: str) -> None:
    af = get_airframe(name)
    x0, u, _ = _pick(name, CASES[name])
    ro = rollout(af, x0, u, dt=0.01, n_samples=T5)
    refs = _reference_together(af, x0, u)
    for i in range(len(x0)):
        ref = refs[i]
        np.testing.assert_allclose(ro.states[i], ref, rtol=0, atol=2e-3)
        # and the sampled derivatives are the analytic f(x_k, u) at our samples
        np.testing.assert_allclose(ro.derivatives[i], af.derivative(ro.states[i], np.repeat(u[i:i + 1], T5, 0)),
                                   rtol=1e-12, atol=1e-12)


def test_rk4_is_fourth_order() -> None:
    """Halving dt divides the error by ~16 on a tumbling quadcopter and a rolling fixed-wing."""
    for name, cond in (("quadcopter", "pitch_forward"), ("fixed-wing", "roll_right")):
        af = get_airframe(name)
        x0, u, _ = _pick(name, (cond,))
        ref = _reference(af, x0[0], u[0], n=301, tol=1e-13)
        errs = [np.abs(rollout(af, x0, u, dt=0.01 / k, n_samples=301, sample_every=k).states[0] - ref).max()
                for k in (1, 2)]
        assert 10.0 < errs[0] / errs[1] < 24.0, errs


def test_resolved_spinning_helicopter_tracks_reference() -> None:
    af = get_airframe("helicopter")
    x0, u, _ = _pick("helicopter", ("yaw_left", "yaw_right"))
    ro = rollout_resolved(af, x0, u, dt=0.01, n_samples=T5)
    coarse = rollout(af, x0, u, dt=0.01, n_samples=T5)
    coarse_att_err = []
    refs = _reference_together(af, x0, u)
    for i in range(2):
        ref = refs[i]
        assert np.abs(ref[:, 11]).max() > 150.0  # it really spins
        ours = ro.states[i]
        assert np.abs(ours[:, 9:12] - ref[:, 9:12]).max() < 2e-3
        assert abs(np.abs(ours[:, 6:8]).max() - np.abs(ref[:, 6:8]).max()) < 1e-2
        pos_err = np.abs(ours[:, 0:3] - ref[:, 0:3]).max()
        assert pos_err < 10.0
        assert pos_err < np.abs(coarse.states[i, :, 0:3] - ref[:, 0:3]).max()
        coarse_att_err.append(np.abs(coarse.states[i, :, 6:8] - ref[:, 6:8]).max())
    # what the refinement guards against: at the plain 0.01 s step the Euler angles blow up
    assert max(coarse_att_err) > 5.0


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_batch_equals_single_runs(name: str) -> None:
    af = get_airframe(name)
    x0, u, _ = sample_initial(af, 6, np.random.default_rng(3))
    wind = np.random.default_rng(4).normal(size=(6, 3))
    batch = rollout(af, x0, u, n_samples=200, wind=wind)
    for i in range(6):
        one = rollout(af, x0[i:i + 1], u[i:i + 1], n_samples=200, wind=wind[i:i + 1])
        np.testing.assert_allclose(batch.states[i], one.states[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(batch.derivatives[i], one.derivatives[0], rtol=1e-12, atol=1e-12)


def test_rollout_contract_time_grid_and_zero_order_hold() -> None:
    af = get_airframe("quadcopter")
    x0 = np.zeros((2, 12))
    calls: list[float] = []

    def controller(t: float, state: np.ndarray) -> np.ndarray:
        calls.append(t)
        assert state.shape == (2, 12)
        return np.full((2, 4), 1000.0 if t < 0.5 else 0.0)  # clipped to 400 then 40

    ro = rollout(af, x0, controller, dt=0.01, n_samples=11, sample_every=10)
    np.testing.assert_allclose(ro.time, np.arange(11) * 0.1)
    assert ro.states.shape == (2, 11, 12) and ro.controls.shape == (2, 11, 4)
    np.testing.assert_array_equal(ro.states[:, 0], x0)
    assert len(calls) == 101 and calls == sorted(calls)  # once per step plus the final sample
    assert np.all(ro.controls[:, :5] == 400.0) and np.all(ro.controls[:, 5:] == 40.0)
    np.testing.assert_allclose(ro.derivatives[:, 3], af.derivative(ro.states[:, 3], ro.controls[:, 3]))
    # a constant array and a constant callable give identical results
    u = af.trim_control(2) + 5.0
    a = rollout(af, x0, u, n_samples=50)
    b = rollout(af, x0, lambda t, s: u, n_samples=50)
    np.testing.assert_array_equal(a.states, b.states)


def test_callable_wind_is_held_per_step() -> None:
    af = get_airframe("helicopter")
    x0 = np.zeros((1, 12))
    const = rollout(af, x0, af.trim_control(1), n_samples=100, wind=np.array([[2.0, 0.0, 0.0]]))
    func = rollout(af, x0, af.trim_control(1), n_samples=100, wind=lambda t: np.array([[2.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(const.states, func.states)
    assert const.states[0, -1, 3] > 0.5  # blown downwind (north)


def test_rollout_fills_out_arrays() -> None:
    af = get_airframe("fixed-wing")
    x0, u, _ = sample_initial(af, 4, np.random.default_rng(2))
    out = (np.zeros((4, 30, 12)), np.zeros((4, 30, 12)))
    ro = rollout(af, x0, u, n_samples=30, out=out)
    ref = rollout(af, x0, u, n_samples=30)
    assert ro.states is out[0]
    np.testing.assert_array_equal(out[0], ref.states)
    np.testing.assert_array_equal(out[1], ref.derivatives)


def test_paper_batch_seeded_and_sampled_like_reference() -> None:
    a = paper_batch("quadcopter", 30, 10.0, 100.0, np.random.default_rng(1))
    b = paper_batch("quadcopter", 30, 10.0, 100.0, np.random.default_rng(1))
    np.testing.assert_array_equal(a.states, b.states)
    assert a.scenarios == b.scenarios
    assert a.time.shape == (1000,) and a.time[-1] == pytest.approx(9.99)
    c = paper_batch("quadcopter", 30, 2.0, 20.0, np.random.default_rng(1))
    assert c.time.shape == (40,) and c.time[1] == pytest.approx(0.05)
    with pytest.raises(ValueError):
        paper_batch("quadcopter", 3, 1.0, 30.0, np.random.default_rng(1))  # 30 Hz does not divide 100 Hz
