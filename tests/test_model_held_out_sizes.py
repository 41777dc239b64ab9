"""Held-out airframe sizes: the simulator's optional size band draws where asked, and only there."""

import numpy as np
import pytest

from mavclass.model.sources import simulate
from sim.airframes.ranges import RANGES, _size, draw_airframes, size_band

NAMES = ["quadcopter", "fixed-wing", "helicopter"]


@pytest.mark.parametrize("name", NAMES)
def test_outer_band_draws_only_the_ends_and_inner_only_the_middle(name):
    lo, hi = RANGES[name]["mass"]
    with size_band("outer"):
        outer = _size(draw_airframes(name, 300, np.random.default_rng(4)).limits["mass"], lo, hi)
    with size_band("inner"):
        inner = _size(draw_airframes(name, 300, np.random.default_rng(4)).limits["mass"], lo, hi)
    assert ((outer <= 1 / 6) | (outer >= 5 / 6)).all() and (outer < 0.5).any() and (outer > 0.5).any()
    assert ((inner >= 1 / 6) & (inner <= 5 / 6)).all()


@pytest.mark.parametrize("name", NAMES)
def test_without_a_band_the_draws_are_those_of_before(name):
    lo, hi = RANGES[name]["mass"]
    drawn = draw_airframes(name, 50, np.random.default_rng(9)).limits["mass"]
    # the mass is the first draw of every class, log-uniform over the whole range, as before the bands
    np.testing.assert_array_equal(drawn, np.exp(np.random.default_rng(9).uniform(np.log(lo), np.log(hi), 50)))
    with size_band(None):
        np.testing.assert_array_equal(draw_airframes(name, 50, np.random.default_rng(9)).limits["mass"], drawn)


def test_simulated_missions_flights_fly_the_banded_airframes():
    batches = simulate("missions", 2, 4.0, 100.0, 3, NAMES, sizes="outer")
    for b in batches:
        lo, hi = RANGES[b.airframe]["mass"]
        q = _size(np.asarray(b.airframe_params["ap_mass"]), lo, hi)
        assert len(q) == 2 and ((q <= 1 / 6) | (q >= 5 / 6)).all(), b.airframe


def test_unknown_band_is_refused():
    with pytest.raises(ValueError, match="size band"), size_band("huge"):
        pass
