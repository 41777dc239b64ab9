"""Randomised airframes (issue 13): drawn within the documented ranges, every one trims, the
helicopter hangs at its tail-rotor roll trim either way round, draws are seeded, and the paper
family keeps the paper's constants exactly."""

from __future__ import annotations

import numpy as np
import pytest

from sim.airframes import get_airframe
from sim.airframes.ranges import RANGES, draw_airframes
from sim.scenarios.missions import fly_missions
from sim.scenarios.paper import paper_batch

DEG = np.pi / 180.0
N = 400


def _draw(name: str, seed: int = 0, n: int = N):
    return draw_airframes(name, n, np.random.default_rng(seed))


def _within(a: np.ndarray, lo: float, hi: float, spread: float = 0.5) -> None:
    """All of ``a`` in [lo, hi], and the draws cover most of the range (not one corner)."""
    assert a.min() >= lo - 1e-9 and a.max() <= hi + 1e-9, (a.min(), a.max(), lo, hi)
    assert a.max() - a.min() >= spread * (hi - lo), (a.min(), a.max())


def test_multirotor_ranges() -> None:
    d = _draw("quadcopter")
    P, L, R = d.frame.params, d.limits, RANGES["quadcopter"]
    _within(P.m, *R["mass"])
    _within(4 * P.kT * P.omega_max**2 / (P.m * P.g), *R["thrust_weight"])
    _within(L["motor_tau"], *R["motor_tau"])
    _within(L["tilt_max"] / DEG, *R["tilt_max_deg"])
    _within(L["accel_rp_max"] / DEG, *R["accel_rp_deg"])
    ratio = L["accel_y_max"] / L["accel_rp_max"]
    assert 0.13 <= ratio.min() and ratio.max() <= 0.31  # yaw about a quarter of roll (270 vs 1100)
    _within(L["climb_max"], *R["climb_max"])
    assert L["speed_max"].max() > 14.0 and L["speed_max"].max() <= R["speed_max"][1]
    # bigger frames: more inertia, less drag per unit mass, gentler acceleration limits
    big, small = P.m > 5.0, P.m < 0.6
    assert P.Ixx[big].min() > P.Ixx[small].max()
    assert (P.k_drag_linear / P.m)[big].mean() < (P.k_drag_linear / P.m)[small].mean()
    assert L["accel_rp_max"][big].mean() < L["accel_rp_max"][small].mean()


def test_helicopter_ranges_and_both_rotor_directions() -> None:
    d = _draw("helicopter")
    P, L, R = d.frame.params, d.limits, RANGES["helicopter"]
    _within(P.m, *R["mass"])
    _within(np.abs(L["trim_roll"]) / DEG, *R["trim_roll_deg"])
    assert (L["trim_roll"] > 0).sum() > N // 4 and (L["trim_roll"] < 0).sum() > N // 4
    _within(L["flap_tau"], *R["flap_tau"])
    _within(L["col2yaw_lag"], *R["col2yaw_lag"])
    assert L["speed_max"].max() > 25.0 and L["speed_max"].max() <= R["speed_max"][1]
    assert (P.side_force == 1.0).all() and (P.torque_coeff != 0).all()


def test_fixed_wing_ranges() -> None:
    d = _draw("fixed-wing")
    P, L, R = d.frame.params, d.limits, RANGES["fixed-wing"]
    _within(P.m, *R["mass"])
    stall = np.sqrt(2 * P.m * 9.81 / (1.225 * P.S * np.where(L["flying_wing"] > 0, 0.9, 1.1)))
    np.testing.assert_allclose(stall, L["stall"])
    _within(L["stall"], *R["stall"])
    _within(L["cruise_lo"], R["cruise"][0], R["cruise"][1], spread=0.2)
    _within(L["cruise_hi"], *R["cruise"])
    assert (L["cruise_hi"] > L["cruise_lo"]).all()
    _within(L["bank_max"] / DEG, *R["bank_max_deg"])
    share = L["flying_wing"].mean()
    assert 0.2 < share < 0.4  # conventional tails and flying wings


def test_every_drawn_multirotor_hovers() -> None:
    af = _draw("quadcopter").frame
    u = af.trim_control(N)
    assert (u > af.params.omega_min[:, None]).all() and (u < af.params.omega_max[:, None]).all()
    np.testing.assert_allclose(af.derivative(np.zeros((N, 12)), u), 0.0, atol=1e-9)


def test_every_drawn_helicopter_hovers_at_its_roll_trim() -> None:
    d = _draw("helicopter")
    af = d.frame
    roll, u = af.hover_trim()
    np.testing.assert_allclose(roll, d.limits["trim_roll"], atol=1e-9)  # the drawn trim, sign included
    x = np.zeros((N, 12))
    x[:, 6] = roll
    np.testing.assert_allclose(af.derivative(x, u), 0.0, atol=1e-9)
    level = af.derivative(np.zeros((N, 12)), u)  # level with the same controls: the tail pushes it sideways
    assert (np.abs(level[:, 4]) > 0.1).all()


def test_paper_helicopter_has_no_tail_rotor_and_hovers_level() -> None:
    af = get_airframe("helicopter")
    roll, u = af.hover_trim()
    assert roll == 0.0 and u[1] == 0.0
    np.testing.assert_allclose(af.derivative(np.zeros((1, 12)), af.trim_control(1)), 0.0, atol=1e-12)


def test_every_drawn_fixed_wing_trims() -> None:
    """At its trim airspeed and trim angle of attack, with the trim elevator, lift carries the weight
    and the pitching moment is zero (throttle off: no thrust component)."""
    af = _draw("fixed-wing").frame
    de, alpha = af.trim_elevator_alpha()
    x = np.zeros((N, 12))
    x[:, 2] = -100.0
    x[:, 3] = af.params.trim_airspeed
    x[:, 7] = alpha
    u = np.zeros((N, 4))
    u[:, 2] = de
    assert (np.abs(de) < af.params.elevator_max).all() and (np.abs(alpha) < 0.2).all()
    d = af.derivative(x, u)
    np.testing.assert_allclose(d[:, 5], 0.0, atol=1e-9)  # vertical: lift = weight
    np.testing.assert_allclose(d[:, 10], 0.0, atol=1e-9)  # no pitching moment


@pytest.mark.parametrize("name", ["quadcopter", "helicopter", "fixed-wing"])
def test_draws_are_seeded(name: str) -> None:
    a, b, c = _draw(name, 5, 50), _draw(name, 5, 50), _draw(name, 6, 50)
    for k, v in a.record().items():
        np.testing.assert_array_equal(v, b.record()[k])
    assert not np.array_equal(a.record()["m"], c.record()["m"])


@pytest.mark.parametrize("name", ["quadcopter", "helicopter", "fixed-wing"])
def test_missions_fly_their_own_vehicles_and_record_them(name: str) -> None:
    # dt = 0.02 s: this is about which vehicles fly and what is recorded, not integration accuracy
    f1 = fly_missions(name, 6, 2.0, 25.0, np.random.default_rng(9), dt=0.02)
    f2 = fly_missions(name, 6, 2.0, 25.0, np.random.default_rng(9), dt=0.02)
    ref = fly_missions(name, 6, 2.0, 25.0, np.random.default_rng(9), dt=0.02, airframes="reference")
    np.testing.assert_array_equal(f1.batch.states, f2.batch.states)
    ap = f1.batch.airframe_params
    assert ap is not None and len(np.unique(ap["m"])) == 6
    assert ref.batch.airframe_params is None and ref.batch.params == get_airframe(name).params.as_dict()
    assert f1.batch.params["m_min"] == ap["m"].min() and f1.batch.params["m_max"] == ap["m"].max()
    with pytest.raises(ValueError, match="airframes"):
        fly_missions(name, 2, 1.0, 25.0, np.random.default_rng(0), airframes="paper")


def test_helicopter_autopilot_hovers_at_the_roll_trim_in_calm_air() -> None:
    """ATC_HOVR_ROL_TRM: hovering in calm air, each drawn helicopter hangs at its own trim roll
    (either sign), where a quadcopter hangs level (median over near-still samples: the navigation
    estimate's wander keeps them moving a little)."""
    # dt = 0.02 s: a hover is an equilibrium of the dynamics (RK4 keeps it at any step); the same
    # vehicles qualify and the worst roll errors move by < 0.03 deg against dt = 0.01 s (measured)
    heli = fly_missions("helicopter", 40, 20.0, 25.0, np.random.default_rng(3), wind=False, dt=0.02)
    quad = fly_missions("quadcopter", 40, 20.0, 25.0, np.random.default_rng(3), wind=False, dt=0.02)
    for f, want in ((heli, heli.drawn.limits["trim_roll"]), (quad, np.zeros(40))):
        s = f.batch.states
        still = ((np.linalg.norm(s[..., 3:6], axis=-1) < 0.3) & (np.abs(s[..., 9:12]).max(-1) < 0.05)
                 & (s[..., 2] < -1.0))  # airborne, nearly at rest
        # ... for a whole second around the sample: a hover, not a slow moment of a leg or a sway
        still = np.lib.stride_tricks.sliding_window_view(still, 25, axis=1).all(-1)
        s = s[:, 12:12 + still.shape[1]]
        rows = np.flatnonzero(still.sum(1) >= 25)
        assert len(rows) >= 5
        roll = np.array([np.median(s[i, still[i], 6]) for i in rows])
        np.testing.assert_allclose(roll, want[rows], atol=0.6 * DEG)


def test_paper_family_keeps_the_paper_constants() -> None:
    """Figures of the paper family computed with the code before randomised airframes existed
    (seed 123, 20 flights per class): the reproduction targets stand on exactly these data."""
    golden = {
        "quadcopter": (-891.6334778205141, 35.31667701037751, 1737233.3250001855),
        "fixed-wing": (1674.4070005514047, 352.63686338419404, 5095811.770011593),
        "helicopter": (2662.0911650687667, 367.6583324169578, 10966577.368962072),
    }
    for name, (last, mid, total) in golden.items():
        b = paper_batch(name, 20, 10.0, 100.0, np.random.default_rng(123))
        assert b.params == get_airframe(name).params.as_dict() and b.airframe_params is None
        assert float(b.states[:, -1].sum()) == pytest.approx(last, rel=1e-9, abs=1e-9)
        assert float(b.derivatives[:, 500].sum()) == pytest.approx(mid, rel=1e-9)
        assert float(np.abs(b.states).sum()) == pytest.approx(total, rel=1e-9)
