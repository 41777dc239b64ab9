"""Evidence over many windows (mavclass.verdicts.evidence): per-class loss sums and the data covered, bounded."""

import numpy as np
import pytest

from mavclass.verdicts.evidence import Evidence, covered_windows


def test_running_evidence_sums_the_finite_windows_and_stays_bounded():
    rng = np.random.default_rng(3)
    losses = rng.uniform(0.0, 1.0, (500, 3))
    ev = Evidence(3)
    for row in losses:
        assert ev.add(row)
    assert not ev.add(np.array([np.inf, 0.0, 0.0])) and ev.windows == 500
    assert ev.sums.shape == (3,)  # a few numbers per vehicle, however long it flies
    np.testing.assert_allclose(ev.sums, losses.sum(0))
    assert ev.covered == 500  # without times each window counts as one


def test_covered_windows_counts_overlapping_data_once():
    assert covered_windows(np.arange(0.0, 51.0, 5.0), 10.0) == pytest.approx(6.0)  # 60 s, half-overlapping
    assert covered_windows(np.array([0.0, 20.0, 25.0]), 10.0) == pytest.approx(2.5)  # a gap, then an overlap
    assert covered_windows(np.zeros(0), 10.0) == 0.0


def test_live_evidence_adds_only_the_new_data_of_each_window():
    ev = Evidence(3)
    for t_end in (10.0, 10.5, 11.0, 11.0, 31.0):  # refreshes every half second, a repeat, then a jump
        ev.add(np.array([0.1, 0.5, 0.2]), t_end, 10.0)
    assert ev.windows == 5 and ev.covered == pytest.approx(1.0 + 0.05 + 0.05 + 0.0 + 1.0)
    ev.add(np.array([0.1, 0.5, 0.2]), 5.0, 10.0)  # a reboot: the clock steps back, nothing new counted
    assert ev.covered == pytest.approx(2.1)


def test_evidence_counts_the_windows_that_manoeuvre():
    ev = Evidence(3)
    for manoeuvring in (False, True, False, True, True):
        ev.add(np.array([0.1, 0.5, 0.2]), manoeuvring=manoeuvring)
    assert ev.add(np.array([np.nan, 0.5, 0.2]), manoeuvring=True) is False  # not counted at all
    assert ev.windows == 5 and ev.manoeuvring == 3
