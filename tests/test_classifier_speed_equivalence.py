"""The fast loss path (folded all-class inference, see mavclass.model.network.AllClassInference)
gives the losses of a straightforward float64 computation to float32 rounding.

The reference smooths every sample with an explicit loop, builds the body-frame
features with its own rotation matrices, and runs a float64 copy of the network
once per class through the plain ``forward``: nothing of the fast path is shared.
"""

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from mavclass.model.classifier import Classifier, sample_indices
from mavclass.model.features import smoothing_length
from mavclass.model.modelfile import Normaliser
from mavclass.model.network import PIRNN, AllClassInference

MODELS = Path(__file__).resolve().parents[1] / "mavclass" / "models"
G = np.array([0.0, 0.0, 9.81])


def _rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def reference_losses(bundle, states, derivs, rate) -> np.ndarray:
    """(W, C) losses, one window, one sample and one class at a time, in float64."""
    net = copy.deepcopy(bundle.network).double()
    norm = bundle.normaliser
    w = (bundle.target_weights / bundle.target_weights.sum()).double()
    k = smoothing_length(rate, bundle.smoothing_seconds)
    h = k // 2
    n_win, n_samp = states.shape[:2]
    idx = sample_indices(n_samp, bundle.max_points)
    out = np.full((n_win, len(bundle.class_names)), np.nan)
    for i in range(n_win):
        xs, ys = [], []
        for j in idx:
            nb = [min(max(j + o, 0), n_samp - 1) for o in range(-h, h + 1)]
            s = states[i, nb].copy()
            s[:, 6:8] = states[i, j, 6:8] + np.angle(np.exp(1j * (s[:, 6:8] - states[i, j, 6:8])))
            s = s.mean(0)
            d = derivs[i, nb].mean(0)
            r = _rot(*s[6:9])
            x = np.concatenate([r.T @ s[3:6], [np.sin(s[6]), np.cos(s[6]), np.sin(s[7]), np.cos(s[7])], s[9:12]])
            y = np.concatenate([r.T @ d[0:3], r.T @ (d[3:6] - G), d[6:12]])
            if np.isfinite(x).all() and np.isfinite(y).all():
                xs.append(x)
                ys.append(y)
        if not xs:
            continue
        xn = norm.inputs(torch.tensor(np.array(xs)))
        yn = norm.targets(torch.tensor(np.array(ys)))
        with torch.no_grad():
            for c in range(len(bundle.class_names)):
                res = net(xn, torch.full((len(xs),), c)) - yn
                out[i, c] = float(((res**2) * w).sum(-1).mean())
    return out


def random_windows(n: int, n_samp: int, seed: int) -> np.ndarray:
    """States and derivatives (n, S, 12): random smooth motion, rolls that wrap, a NaN sample, a dead window."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samp)[None, :, None] / 25.0
    freq = rng.uniform(0.05, 1.0, (n, 1, 12))
    amp = rng.uniform(0.1, 3.0, (n, 1, 12)) * np.array([50, 50, 20, 8, 8, 3, 0.5, 0.4, 3, 1, 1, 1])
    phase = rng.uniform(0, 2 * np.pi, (n, 1, 12))
    states = amp * np.sin(2 * np.pi * freq * t + phase)
    states[..., 8] += np.cumsum(rng.normal(0, 0.02, (n, n_samp)), 1)  # yaw unwrapped
    derivs = rng.normal(0, 1, (n, n_samp, 12)) * np.array([5, 5, 2, 3, 3, 12, 1, 1, 1, 5, 5, 5])
    states[1, :, 6] = np.angle(np.exp(1j * (np.pi + 0.3 * np.sin(t[0, :, 0]))))  # inverted: roll wraps at +-pi
    states[2, 40, 4] = np.nan  # one bad sample
    states[3, :, 0] = np.nan  # position NaN: not used by the features, still fine
    derivs[4, :, 3] = np.inf  # no valid sample at all
    return states, derivs


def random_bundle(skip: str, seed: int):
    """The shipped model's settings with a random network (or skip reading), weights and normaliser."""
    bundle = copy.deepcopy(Classifier.load(MODELS / "default.pt").bundle)
    torch.manual_seed(seed)
    net = PIRNN(10, 3, 12, skip=skip)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(2.0)  # a livelier network than the default init: losses vary between classes
    bundle.network = net.eval()
    g = torch.Generator().manual_seed(seed)
    bundle.normaliser = Normaliser(torch.randn(10, generator=g), torch.rand(10, generator=g) + 0.5,
                                   torch.randn(12, generator=g), torch.rand(12, generator=g) + 0.5)
    bundle.target_weights = torch.tensor([0.0, 0.5, 0, 1, 2, 1, 0, 0, 0.3, 1, 1, 0.5])
    return bundle


CASES = [("shipped", None), ("outside", "outside"), ("inside", "inside")]


@pytest.mark.parametrize("name,skip", CASES, ids=[c[0] for c in CASES])
def test_fast_losses_match_float64_reference(name, skip):
    if skip is None:
        clf = Classifier.load(MODELS / "default.pt", threads=2)
    else:
        clf = Classifier(random_bundle(skip, 7), threads=2)
    states, derivs = random_windows(40, 250, 3)
    fast = clf.window_losses(states, derivs, rate=25.0)  # 40 windows: three passes on two workers
    ref = reference_losses(clf.bundle, states, derivs, 25.0)
    assert np.isnan(ref[4]).all() and np.isnan(fast[4]).all()
    ok = np.isfinite(ref).all(1)
    assert ok.sum() == 39
    np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-5, atol=1e-7 * np.abs(ref[ok]).max())
    # the classes really differ, so a class mix-up would show
    assert np.median(np.abs(ref[ok, 0] - ref[ok, 1]) / ref[ok].mean(1)) > 1e-3
    # one window alone (one pass in the calling thread) gives the same
    np.testing.assert_allclose(clf.window_losses(states[5:6], derivs[5:6], rate=25.0), fast[5:6], rtol=1e-6)


def test_inference_equals_forward_all_classes_and_follows_new_weights():
    torch.manual_seed(0)
    net = PIRNN(10, 3, 12).eval()
    x = torch.randn(50, 10) * 2
    infer = AllClassInference(net, [3, 4, 11])
    with torch.inference_mode():
        torch.testing.assert_close(infer(x), net.forward_all_classes(x)[..., [3, 4, 11]], rtol=1e-5, atol=1e-5)
    clf = Classifier(random_bundle("outside", 1), threads=1)
    states, derivs = random_windows(6, 250, 5)
    before = clf.window_losses(states, derivs, rate=25.0)
    with torch.no_grad():
        clf.network.out.bias.add_(0.5)  # the weights change after the first call: the folded copy follows
    after = clf.window_losses(states, derivs, rate=25.0)
    ok = np.isfinite(before).all(1)
    assert not np.allclose(before[ok], after[ok], rtol=1e-3)
    np.testing.assert_allclose(after[ok], reference_losses(clf.bundle, states, derivs, 25.0)[ok], rtol=1e-5)
