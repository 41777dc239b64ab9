"""scripts/identifiability.py rests on one physics fact: a rotorcraft's body x/y specific force is pure drag.

If the simulator's frames, drag law or wind handling drift from DESIGN.md, the oracle row of
that script (and the limits it documents) would be wrong; these tests catch it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sim.airframes import get_airframe
from sim.scenarios.missions import fly_missions

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "identifiability.py"


def _script():
    spec = importlib.util.spec_from_file_location("identifiability", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("airframe", ["quadcopter", "helicopter"])
def test_body_xy_specific_force_is_drag_on_airspeed(airframe):
    ident = _script()
    p = get_airframe(airframe).params
    own = p.k_drag_linear / p.m
    other = {"quadcopter": "helicopter", "helicopter": "quadcopter"}[airframe]
    q = get_airframe(other).params
    fl = fly_missions(airframe, 12, 6.0, 25.0, np.random.default_rng(3), airframes="reference")
    st, de = fl.batch.states, fl.batch.derivatives
    right = ident.drag_residual(st, de, own, "true", fl.wind)
    wrong = ident.drag_residual(st, de, q.k_drag_linear / q.m, "true", fl.wind)
    flying = np.isfinite(right)
    assert flying.sum() >= 10
    assert np.all(right[flying] < 1e-6), right  # exact up to float error: the drag law with the true wind
    assert np.all(wrong[flying] > 1e-4)  # the other class's drag does not fit


def test_fitted_wind_never_fits_worse_than_calm():
    ident = _script()
    p = get_airframe("quadcopter").params
    fl = fly_missions("quadcopter", 8, 6.0, 25.0, np.random.default_rng(4), airframes="reference")
    st, de = fl.batch.states, fl.batch.derivatives
    k = p.k_drag_linear / p.m
    calm = ident.drag_residual(st, de, k, "zero", fl.wind)
    const = ident.drag_residual(st, de, k, "constant", fl.wind)
    cubic = ident.drag_residual(st, de, k, "poly3", fl.wind)
    ok = np.isfinite(calm)
    assert ok.any()
    assert np.all(const[ok] <= calm[ok] + 1e-9) and np.all(cubic[ok] <= const[ok] + 1e-9)  # nested fits


def test_twin_flights_share_plans_and_scale_the_wind():
    ident = _script()
    fl = ident.twin_flights(4, 12.0, 7, gusty=True, airframes="reference")
    q, h = fl["quadcopter"], fl["helicopter"]
    assert np.array_equal(q.plan.target, h.plan.target) and q.plan.kinds == h.plan.kinds
    assert np.abs(q.wind).max() > 0.1  # gusty
    np.testing.assert_allclose(h.wind, 3.0 * q.wind, rtol=1e-9, atol=1e-12)  # k_v/m differs by 3
    with pytest.raises(ValueError, match="cannot fly"):
        fly_missions("quadcopter", 2, 5.0, 25.0, np.random.default_rng(0), missions_of="fixed-wing")


def test_in_calm_air_reference_rotorcraft_fly_vertical_windows_alike_and_horizontal_ones_not():
    """The limit the paper's airframes run into: a take-off, climb or landing with no horizontal motion
    gives the same telemetry for a quadcopter and a helicopter; moving horizontally, never."""
    ident = _script()
    w = ident.twin_windows(ident.twin_flights(12, 36.0, 11, gusty=False, airframes="reference", dt=0.02), 10.0)
    inf = w["informative"]
    vertical = inf & (w["speed"] <= 0.1)
    moving = inf & (w["speed"] > 1.0)
    assert vertical.sum() >= 10 and moving.sum() >= 10
    assert w["twins"][vertical].mean() >= 0.7
    assert not w["twins"][moving].any()


def test_randomised_helicopter_with_its_tail_rotor_has_no_calm_air_twins():
    """With a tail rotor the helicopter hangs rolled in hover and its yaw loop fights collective
    changes: even its vertical flight no longer matches a quadcopter's."""
    ident = _script()
    w = ident.twin_windows(ident.twin_flights(12, 36.0, 11, gusty=False, airframes="random", dt=0.02), 10.0)
    inf = w["informative"]
    assert inf.sum() >= 20
    assert w["twins"][inf].mean() <= 0.05
