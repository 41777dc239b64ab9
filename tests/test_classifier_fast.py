"""The fast classifier path (sampled-neighbourhood smoothing, passes on worker threads) changes no result.

The reference here is the plain computation: smooth every sample of the
window (edge-padded centred mean, roll/pitch wrapped around each centre with
complex exponentials), then pick the used samples, then run the network once
per class outside inference mode (the plain, not the in-place, trunk).
"""

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest
import torch

from mavclass.model.classifier import AMBIGUOUS, ROWS_PER_PASS, Classifier, sample_indices
from mavclass.model.features import make_inputs_targets, smoothing_length
from mavclass.telemetry.motion import STATIC_THRESHOLD
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.training.sources import analytic_windows, simulate

MODELS = Path(__file__).resolve().parents[1] / "models"


def reference_smooth(states: np.ndarray, derivs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving average of k samples at every sample, ends repeated, roll/pitch wrapped per centre."""
    if k <= 1:
        return states.copy(), derivs.copy()
    h = k // 2
    n = states.shape[1]
    ps = np.pad(states, ((0, 0), (h, h), (0, 0)), mode="edge")
    pd = np.pad(derivs, ((0, 0), (h, h), (0, 0)), mode="edge")
    out_s, out_d = np.empty_like(states), np.empty_like(derivs)
    for i in range(n):
        nb = ps[:, i : i + k].copy()
        centre = states[:, i, None, 6:8]
        nb[..., 6:8] = centre + np.angle(np.exp(1j * (nb[..., 6:8] - centre)))
        out_s[:, i] = nb.mean(1)
        out_d[:, i] = pd[:, i : i + k].mean(1)
    return out_s, out_d


def reference_losses(clf: Classifier, wb: WindowBatch) -> np.ndarray:
    """(W, C) losses computed the slow, obvious way."""
    b = clf.bundle
    k = smoothing_length(wb.rate, b.smoothing_seconds)
    st, de = reference_smooth(wb.states, wb.derivatives, k)
    idx = sample_indices(wb.states.shape[1], b.max_points)
    x, y = make_inputs_targets(st[:, idx], de[:, idx], b.feature_key)
    valid = np.isfinite(x).all(-1) & np.isfinite(y).all(-1)
    xn = b.normaliser.inputs(torch.from_numpy(np.where(valid[..., None], x, 0.0).astype(np.float32)))
    yn = b.normaliser.targets(torch.from_numpy(np.where(valid[..., None], y, 0.0).astype(np.float32)))
    w = (b.target_weights / b.target_weights.sum()).double()
    out = np.full((len(wb), len(b.class_names)), np.nan)
    with torch.no_grad():
        for c in range(len(b.class_names)):
            pred = b.network(xn, torch.full(xn.shape[:-1], c))
            err = (((pred - yn).double() ** 2) * w).sum(-1).numpy()  # (W, P)
            for i in range(len(wb)):
                if valid[i].any():
                    out[i, c] = err[i][valid[i]].mean()
    return out


SIM_RATE = 100.0  # the paper model's rate; the 25 Hz model reads every 4th sample of the same flights


@functools.cache
def _flights() -> tuple[list, list]:
    """Paper and missions flights simulated once for both model files (the simulation is most of the cost)."""
    names = ["quadcopter", "fixed-wing", "helicopter"]
    return (simulate("paper", 4, 10.0, SIM_RATE, 4243, names), simulate("missions", 2, 10.0, SIM_RATE, 4244, names))


def _at_rate(batches: list, rate: float) -> list:
    """The flights as sampled at ``rate`` (a divisor of the simulation rate)."""
    step = int(round(SIM_RATE / rate))
    assert step * rate == SIM_RATE
    return [dataclasses.replace(b, time=b.time[::step], states=b.states[:, ::step], derivatives=b.derivatives[:, ::step],
                                controls=None if b.controls is None else b.controls[:, ::step]) for b in batches]


def windows_for(clf: Classifier) -> WindowBatch:
    """Paper and missions flights (over one pass of windows), plus a parked, a wrapped-roll and a broken window."""
    assert clf.class_names == ["quadcopter", "fixed-wing", "helicopter"]
    parts = [analytic_windows(_at_rate(b, clf.rate), clf.class_names, clf.window_seconds).windows for b in _flights()]
    wb = WindowBatch.concat(parts)
    st, de = wb.states.copy(), wb.derivatives.copy()
    st[0, :, 3:] = 0.0  # parked: no motion, labelled ambiguous
    de[0] = 0.0
    st[1, :, 6] = np.angle(np.exp(1j * (np.pi + 0.05 * np.sin(np.arange(st.shape[1]) / 7.0))))  # inverted, roll wraps
    st[2, :, 3] = np.nan  # no valid sample
    return WindowBatch(st, de, wb.rate)


@pytest.mark.filterwarnings("ignore:All-NaN slice")
@pytest.mark.parametrize("name", ["paper.pt", "default.pt"])
def test_fast_path_matches_reference(name):
    clf = Classifier.load(MODELS / name, threads=2)
    wb = windows_for(clf)
    n_cls = len(clf.class_names)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        small = WindowBatch.concat([wb] * 3)  # > one pass of windows: several passes on two workers
        assert len(small) > 2 * max(1, ROWS_PER_PASS // clf.bundle.max_points)
        res = clf.classify(small)
        single = clf.classify(wb.subset(np.arange(5, 6)))
        assert torch.get_num_threads() == 2  # the workers' single-thread setting does not leak out
    finally:
        torch.set_num_threads(threads)
    ref = np.tile(reference_losses(clf, wb), (3, 1))
    np.testing.assert_allclose(res.losses, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(single.losses, ref[5:6], rtol=1e-5, atol=1e-6)

    finite = np.isfinite(ref).all(1)
    informative = np.asarray(small.motion) >= STATIC_THRESHOLD
    best = np.array(clf.class_names)[np.argmin(np.where(finite[:, None], ref, 0.0), 1)]
    assert res.paper_labels == [b if f else AMBIGUOUS for b, f in zip(best, finite, strict=True)]
    labelled = finite & informative  # the shipped models have no near-tie rule
    assert res.labels == [b if ok else AMBIGUOUS for b, ok in zip(best, labelled, strict=True)]
    assert [r == "" for r in res.reasons] == list(labelled)
    assert res.reasons[0].startswith("no dynamics to judge") and res.reasons[2] == "no valid samples in the window"
    logits = -clf.gamma * np.where(finite[:, None], ref, 0.0)
    probs = np.exp(logits - logits.max(1, keepdims=True))
    probs = np.where(labelled[:, None], probs / probs.sum(1, keepdims=True), 1.0 / n_cls)
    np.testing.assert_allclose(res.probabilities, probs, rtol=1e-4, atol=1e-6)
    assert labelled.sum() >= len(labelled) - 3 * 3  # the three doctored windows, thrice
