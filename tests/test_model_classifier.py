"""Invariance to translation and yaw, static windows come out ambiguous, a tiny model beats chance."""

import numpy as np
import pytest
import torch

from mavclass.model.classifier import AMBIGUOUS, Classifier
from mavclass.model.features import FEATURE_SETS, make_inputs_targets
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.training.loop import Sequences, train_network
from mavclass.training.recipes import get_recipe
from mavclass.training.sources import analytic_windows, simulate

torch.set_num_threads(1)
NAMES = ["quadcopter", "fixed-wing", "helicopter"]


def tiny_model(seed: int = 0, per_class: int = 40):
    flights = simulate("paper", per_class, 4.0, 20.0, seed, NAMES)
    lw = analytic_windows(flights, NAMES)
    seqs = Sequences.from_states(lw.windows.states, lw.windows.derivatives, lw.labels, 20.0, "body-v1")
    recipe = get_recipe("default").with_(batch_samples=512, epochs=15, targets="dynamic", lr=5e-3)
    bundle, _ = train_network(seqs, None, recipe, NAMES, 4.0, seed, progress=False, threads=1)
    return bundle


@pytest.fixture(scope="module")
def classifier():
    return Classifier(tiny_model(), threads=1)


def _move(states, derivs, shift, yaw):
    """The same flights moved by ``shift`` (NED metres) and turned by ``yaw`` about the vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    st, de = states.copy(), derivs.copy()
    st[..., 0:3] = states[..., 0:3] @ rz.T + shift
    st[..., 3:6] = states[..., 3:6] @ rz.T
    st[..., 8] = states[..., 8] + yaw
    de[..., 0:3] = derivs[..., 0:3] @ rz.T
    de[..., 3:6] = derivs[..., 3:6] @ rz.T
    return st, de


@pytest.mark.parametrize("key", sorted(FEATURE_SETS))
def test_features_invariant(key):
    flights = simulate("paper", 4, 2.0, 20.0, 5, NAMES)
    lw = analytic_windows(flights, NAMES)
    rng = np.random.default_rng(3)
    x0, y0 = make_inputs_targets(lw.windows.states, lw.windows.derivatives, key)
    for yaw in rng.uniform(-np.pi, np.pi, 3):
        st, de = _move(lw.windows.states, lw.windows.derivatives, np.array([10e3, -10e3, -1e3]), yaw)
        x1, y1 = make_inputs_targets(st, de, key)
        np.testing.assert_allclose(x1, x0, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(y1, y0, rtol=1e-4, atol=1e-4)


def test_features_see_no_position_or_yaw():
    st = np.zeros((1, 3, 12))
    st[..., 3] = 5.0
    x0, _ = make_inputs_targets(st, np.zeros_like(st))
    st2 = st.copy()
    st2[..., 0:3] = [1e4, -2e3, 30]
    x1, _ = make_inputs_targets(st2, np.zeros_like(st))
    np.testing.assert_array_equal(x0, x1)
    st3 = st.copy()
    st3[..., 8] = 1.0  # turned, but still flying north: the body-frame velocity changes
    x3, _ = make_inputs_targets(st3, np.zeros_like(st))
    assert not np.allclose(x0, x3)


def test_invariant_losses_and_labels(classifier):
    flights = simulate("paper", 10, 4.0, 20.0, 11, NAMES)
    wb = analytic_windows(flights, NAMES).windows
    base = classifier.classify(wb)
    rng = np.random.default_rng(7)
    for yaw in rng.uniform(-np.pi, np.pi, 2):
        st, de = _move(wb.states, wb.derivatives, np.array([10e3, -10e3, -1e3]), yaw)
        moved = classifier.classify(WindowBatch(st, de, wb.rate))
        np.testing.assert_allclose(moved.losses, base.losses, rtol=1e-3, atol=1e-5)
        assert moved.labels == base.labels
        assert moved.paper_labels == base.paper_labels


def test_static_windows_are_ambiguous(classifier):
    states = np.zeros((4, 80, 12))
    states[:, :, 0:3] = [100.0, -50.0, -30.0]
    states[1, :, 8] = 1.2  # pointing somewhere else, still parked
    states[2, :, 3] = 0.01  # creeping well below the motion threshold
    derivs = np.zeros_like(states)
    derivs[2, :, 0] = 0.01
    res = classifier.classify(WindowBatch(states, derivs, 20.0))
    assert res.labels == [AMBIGUOUS] * 4
    assert not res.informative.any()
    np.testing.assert_allclose(res.probabilities, 1 / 3)
    assert all("no dynamics" in r for r in res.reasons)
    assert all(p in NAMES for p in res.paper_labels)  # the paper-style label is still argmin
    assert res.losses.shape == (4, 3) and np.isfinite(res.losses).all()


def test_window_of_nans_is_ambiguous(classifier):
    states = np.full((1, 20, 12), np.nan)
    res = classifier.classify(WindowBatch(states, states.copy(), 20.0, motion=np.array([5.0])))
    assert res.labels == [AMBIGUOUS] and "no valid samples" in res.reasons[0]


def test_tiny_training_beats_chance(classifier):
    flights = simulate("paper", 20, 4.0, 20.0, 99, NAMES)
    lw = analytic_windows(flights, NAMES)
    res = classifier.classify(lw.windows)
    truth = np.array(NAMES)[lw.labels]
    inf = res.informative
    acc = np.mean(np.array(res.labels)[inf] == truth[inf])
    assert acc > 0.75, acc  # chance is 1/3
    assert res.probabilities.shape == (60, 3)
    np.testing.assert_allclose(res.probabilities.sum(1), 1.0)


def test_gamma_sharpens(classifier):
    flights = simulate("paper", 3, 4.0, 20.0, 21, NAMES)
    wb = analytic_windows(flights, NAMES).windows
    soft = classifier.classify(wb).probabilities.max(1)
    old = classifier.gamma
    try:
        classifier.gamma = 100.0
        sharp = classifier.classify(wb).probabilities.max(1)
    finally:
        classifier.gamma = old
    inf = classifier.classify(wb).informative
    assert (sharp[inf] >= soft[inf] - 1e-9).all()


def test_smoothing_averages_noise_and_respects_angle_wraps():
    from mavclass.model.features import smooth_windows, smoothing_length

    assert smoothing_length(100, 0.1) == 11 and smoothing_length(25, 0.1) == 3 and smoothing_length(4, 0.1) == 1
    rng = np.random.default_rng(0)
    t = np.arange(200) / 100.0
    st = np.zeros((1, 200, 12))
    st[0, :, 3] = 2.0 * t + rng.normal(0, 0.1, 200)  # ramp plus white noise
    roll = np.pi - 0.2 + 0.4 * t / t[-1]  # crosses +pi...
    st[0, :, 6] = np.angle(np.exp(1j * roll))  # ...wrapped to -pi
    sm, _ = smooth_windows(st, np.zeros_like(st), 100.0, 0.1)
    inner = slice(10, 190)
    assert np.std(sm[0, inner, 3] - 2.0 * t[inner]) < 0.5 * 0.1
    np.testing.assert_allclose(np.sin(sm[0, inner, 6]), np.sin(roll[inner]), atol=1e-3)
    same, _ = smooth_windows(st, st, 100.0, 0.0)
    np.testing.assert_array_equal(same, st)
    # the classifier asks for a few samples only: same values as smoothing everything
    idx = np.array([0, 5, 77, 199])
    part, _ = smooth_windows(st, st, 100.0, 0.1, idx)
    np.testing.assert_allclose(part, sm[:, idx])


def test_near_ties_can_be_ambiguous(classifier):
    flights = simulate("paper", 6, 4.0, 20.0, 31, NAMES)
    wb = analytic_windows(flights, NAMES).windows
    base = classifier.classify(wb)
    srt = np.sort(base.losses, 1)
    gaps = srt[:, 1] - srt[:, 0]
    old = classifier.bundle.min_loss_gap
    try:
        classifier.bundle.min_loss_gap = float(np.median(gaps[base.informative]))
        res = classifier.classify(wb)
    finally:
        classifier.bundle.min_loss_gap = old
    tie = base.informative & (gaps < np.median(gaps[base.informative]))
    assert tie.any()
    assert all(res.labels[i] == AMBIGUOUS and "fit almost equally" in res.reasons[i] for i in np.flatnonzero(tie))
    assert all(res.labels[i] == base.labels[i] for i in np.flatnonzero(~tie))
    assert res.paper_labels == base.paper_labels
