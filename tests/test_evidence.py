"""Evidence over many windows (mavclass.evidence): the paper's argmin rule on averaged losses, bounded."""

import math

import numpy as np
import pytest

from mavclass.evidence import AMBIGUOUS, Evidence, covered_windows, loss_vote

NAMES = ["quadcopter", "fixed-wing", "helicopter"]


def test_loss_vote_is_the_argmin_of_the_mean_loss_with_softmax_confidence():
    losses = np.array([[0.10, 0.90, 0.12], [0.11, 0.95, 0.13], [0.40, 0.90, 0.05], [np.nan, 0.1, 0.1]])
    use = np.array([True, True, True, True])  # the non-finite row is left out whatever ``use`` says
    label, conf, probs = loss_vote(losses, use, NAMES, gamma=10.0)
    mean = losses[:3].mean(0)
    p = np.exp(-10 * mean) / np.exp(-10 * mean).sum()
    assert label == "helicopter" and conf == pytest.approx(p[2])
    assert [probs[c] for c in NAMES] == pytest.approx(list(p))
    assert loss_vote(losses, np.array([True, True, False, False]), NAMES, 10.0)[0] == "quadcopter"
    label, conf, probs = loss_vote(losses, np.zeros(4, bool), NAMES, 10.0)
    assert label == AMBIGUOUS and math.isnan(conf) and probs == {}


def test_running_evidence_equals_the_vote_over_the_same_windows_and_stays_bounded():
    rng = np.random.default_rng(3)
    losses = rng.uniform(0.0, 1.0, (500, 3))
    ev = Evidence(3)
    assert ev.vote(NAMES, 10.0) == (None, None, {})
    for row in losses:
        assert ev.add(row)
    assert not ev.add(np.array([np.inf, 0.0, 0.0])) and ev.windows == 500
    assert ev.sums.shape == (3,)  # a few numbers per vehicle, however long it flies
    label, conf, _ = ev.vote(NAMES, 10.0)
    want = loss_vote(losses, np.ones(500, bool), NAMES, 10.0, evidence=ev.covered)
    assert ev.covered == 500 and label == want[0] and conf == pytest.approx(want[1])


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
    more = Evidence(3)
    more.sums, more.windows, more.covered = ev.sums.copy(), ev.windows, 10.0
    assert more.vote(NAMES, 10.0)[1] > ev.vote(NAMES, 10.0)[1]  # the same fit over more data: surer


def test_evidence_counts_the_windows_that_manoeuvre():
    ev = Evidence(3)
    for manoeuvring in (False, True, False, True, True):
        ev.add(np.array([0.1, 0.5, 0.2]), manoeuvring=manoeuvring)
    assert ev.add(np.array([np.nan, 0.5, 0.2]), manoeuvring=True) is False  # not counted at all
    assert ev.windows == 5 and ev.manoeuvring == 3
