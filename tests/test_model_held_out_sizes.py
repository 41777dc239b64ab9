"""Held-out airframe sizes: the simulator's optional size band draws where asked, and only there."""

import numpy as np
import pytest

from mavclass.training.sources import simulate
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


def test_held_out_sizes_scores_both_bands_beside_each_other():
    from mavclass.model.classifier import Classifier
    from mavclass.training import eval_run, eval_text

    clf = Classifier.load(threads=1)
    s = eval_run.EvalSettings("missions", 1, 3, "estimated", 2.0, "gusty")  # 2-s windows of 4-s flights: quick
    ho = eval_run.held_out_sizes(clf, s)
    assert set(ho["bands"]) == {"inner", "outer"} and ho["trained_on"] == "all" and ho["held_out"] is False
    for band in ho["bands"].values():
        assert band["informative_windows"] <= 3 and 0.0 <= band["accuracy_coarse"] <= 1.0
    diff = ho["bands"]["outer"]["accuracy_coarse"] - ho["bands"]["inner"]["accuracy_coarse"]
    assert ho["difference_points"]["accuracy_coarse"] == 100 * diff
    text = eval_text.held_out_report(ho)
    assert "outer - inner (points)" in text and "not held out" in text  # the shipped model saw every size
