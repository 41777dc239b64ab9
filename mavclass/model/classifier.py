"""Classify windows: predict the derivatives once per class, keep the class whose dynamics fit.

Each window is first smoothed with the model's moving average (if any),
then for each class i, L_i = mean over the window's samples of the
weighted mean squared error between predicted and observed standardised
targets; p_i = softmax(-gamma * L_i); the label is argmin L_i.

A window whose data carry no motion (:func:`mavclass.telemetry.motion.is_informative`
false: parked, or hovering perfectly still) is labelled ``ambiguous`` with the
reason, and its probabilities are reported as uniform (1/C each) since the
data cannot favour any class; its losses are still given. An informative
window whose two best losses differ by less than the model's
``ambiguity_margin`` (relative gap) or ``min_loss_gap`` (absolute gap, in
standardised squared error) is ambiguous too; both are 0 (off) in the
shipped models, whose probabilities already show such near-ties (~0.5/0.5). ``paper_labels`` always
holds argmin L_i, the label the paper would give every window.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch

from mavclass.model.features import make_inputs_targets, smooth_windows
from mavclass.model.modelfile import ModelBundle, ModelFileError, load_model
from mavclass.model.network import AllClassInference
from mavclass.telemetry.motion import STATIC_THRESHOLD
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.verdicts.calibration import Calibration
from mavclass.verdicts.evidence import (
    AMBIGUOUS as AMBIGUOUS,  # one name for "no class", re-exported
)

DEFAULT_MODEL_NAME = "default.pt"
ROWS_PER_PASS = 1024  # samples per forward pass (times the classes); 2048 and 4096 measured within noise of it (2026-12)


@dataclass
class Classification:
    """Per-window results, aligned with the input WindowBatch."""

    class_names: list[str]
    losses: np.ndarray  # (W, C) mean standardised squared error per class
    probabilities: np.ndarray  # (W, C) softmax(-gamma L); uniform where not informative
    labels: list[str]  # class name or "ambiguous"
    informative: np.ndarray  # (W,) bool, from the data alone
    reasons: list[str]  # why a window is ambiguous ("" when labelled)
    paper_labels: list[str]  # argmin of the losses for every window

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, index: np.ndarray) -> Classification:
        """The results of the selected windows (an index array), aligned with ``WindowBatch.subset``."""
        idx = np.asarray(index, dtype=int)
        return Classification(self.class_names, self.losses[idx], self.probabilities[idx],
                              [self.labels[i] for i in idx], self.informative[idx],
                              [self.reasons[i] for i in idx], [self.paper_labels[i] for i in idx])


def default_model_candidates() -> list[Path]:
    """Where ``Classifier.load()`` looks, in order: $MAVCLASS_MODEL, the model shipped in the package
    (``mavclass/models/``, installed with it), ./models/."""
    out = []
    env = os.environ.get("MAVCLASS_MODEL")
    if env:
        out.append(Path(env))
    out.append(Path(__file__).resolve().parents[1] / "models" / DEFAULT_MODEL_NAME)
    out.append(Path.cwd() / "models" / DEFAULT_MODEL_NAME)
    return out


def resolve_model_path(path: str | os.PathLike | None) -> Path:
    """The model file to load: ``path`` if given, else the first default candidate that exists."""
    if path is not None:
        return Path(path)
    candidates = default_model_candidates()
    for cand in candidates:
        if cand.is_file():
            return cand
    raise ModelFileError(candidates[0], "no default model found (looked in " + ", ".join(map(str, candidates)) + ")")


def sample_indices(n_samples: int, max_points: int) -> np.ndarray:
    """Evenly spaced sample indices of a window (all of them when max_points is 0 or enough)."""
    if max_points <= 0 or n_samples <= max_points:
        return np.arange(n_samples)
    return np.unique(np.round(np.linspace(0, n_samples - 1, max_points)).astype(int))


_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}  # (pid, workers): a forked child makes its own


def _single_thread_pass(fn: Callable[[int], None], lo: int) -> None:
    """Run one pass with one intra-op thread (see :func:`_run_passes`)."""
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    fn(lo)


def _run_passes(fn: Callable[[int], None], starts: range, workers: int) -> None:
    """Run the passes on ``workers`` threads, each with one intra-op torch thread.

    Whole passes need no synchronisation between threads, whereas torch's own
    multi-threaded ops meet at a barrier after every layer: on a shared,
    loaded machine one descheduled thread stalls the other there (batches
    measured 5-10x slower, a single window ~70 ms instead of ~1 ms). torch's
    thread count is process-wide, so the caller's setting is put back after
    the passes. With one worker (or one pass) everything runs in the calling
    thread, single-threaded too (a single window took ~300 ms with two torch
    threads on a loaded machine, ~18 ms with one).
    """
    workers = min(workers, len(starts))
    saved = torch.get_num_threads()
    try:
        if workers <= 1:
            for lo in starts:
                _single_thread_pass(fn, lo)
            return
        key = (os.getpid(), workers)
        pool = _POOLS.get(key)
        if pool is None:
            pool = _POOLS[key] = ThreadPoolExecutor(workers, thread_name_prefix="mavclass-pass")
        for _ in pool.map(partial(_single_thread_pass, fn), starts):
            pass
    finally:
        if torch.get_num_threads() != saved:
            torch.set_num_threads(saved)


class Classifier:
    """A loaded PIRNN model that labels WindowBatches (fit elsewhere, predict here)."""

    def __init__(self, bundle: ModelBundle, path: Path | None = None, threads: int | None = None):
        self.bundle = bundle
        self.path = path
        self.network = bundle.network.eval()
        if threads is None:
            threads = min(2, os.cpu_count() or 1)
        if torch.get_num_threads() > threads:
            torch.set_num_threads(threads)
        self.threads = threads  # worker threads for batched passes (each runs torch single-threaded)
        self._norm = bundle.normaliser
        w = bundle.target_weights.clone()
        self._weights = w / w.sum()

    @classmethod
    def load(cls, path: str | os.PathLike | None = None, threads: int | None = None) -> Classifier:
        """Load a model file (default: the shipped mavclass/models/default.pt); raises ModelFileError naming the file."""
        resolved = resolve_model_path(path)
        return cls(load_model(resolved), resolved, threads)

    @property
    def class_names(self) -> list[str]:
        return list(self.bundle.class_names)

    @property
    def window_seconds(self) -> float:
        return self.bundle.window_seconds

    @property
    def rate(self) -> float:
        return self.bundle.rate

    @property
    def gamma(self) -> float:
        return self.bundle.gamma

    @property
    def calibration(self) -> Calibration:
        """How far this model's losses can be trusted (fitted on held-out simulated flights)."""
        return self.bundle.calibration

    @gamma.setter
    def gamma(self, value: float) -> None:
        self.bundle.gamma = float(value)

    def window_losses(self, states: np.ndarray, derivatives: np.ndarray, max_points: int | None = None,
                      rate: float | None = None) -> np.ndarray:
        """Per-class losses (W, C) for windows of states and derivatives (W, S, 12) on a ``rate`` Hz grid.

        The windows go through in cache-sized passes, each one smoothed,
        featurised and run through the network on its own, so the passes can
        share the cores (:func:`_run_passes`).
        """
        states = np.asarray(states)
        derivatives = np.asarray(derivatives)
        n_win, n_samp = states.shape[:2]
        n_cls = len(self.bundle.class_names)
        if n_win == 0:
            return np.zeros((0, n_cls))
        idx = sample_indices(n_samp, self.bundle.max_points if max_points is None else max_points)
        rate = rate or self.rate
        out = np.empty((n_win, n_cls))
        win_per_pass = max(1, ROWS_PER_PASS // len(idx))
        infer = self._inference()

        def one_pass(lo: int) -> None:
            sl = slice(lo, lo + win_per_pass)
            out[sl] = self._pass_losses(states[sl], derivatives[sl], idx, rate, infer)

        _run_passes(one_pass, range(0, n_win, win_per_pass), self.threads)
        return out

    def _inference(self) -> AllClassInference:
        """The network's folded inference weights (:class:`AllClassInference`), rebuilt if the weights changed."""
        key = tuple((id(p), p._version) for p in self.network.parameters())
        cached = getattr(self, "_infer_cache", None)
        if cached is None or cached[0] != key:
            weighted = torch.nonzero(self._weights).flatten().tolist()
            cached = self._infer_cache = (key, AllClassInference(self.network, weighted))
        return cached[1]

    def _pass_losses(self, states: np.ndarray, derivatives: np.ndarray, idx: np.ndarray, rate: float,
                     infer: AllClassInference | None = None) -> np.ndarray:
        """Losses (w, C) of a few windows, read at samples ``idx``: all classes in one forward pass."""
        infer = infer or self._inference()
        st, de = smooth_windows(states, derivatives, rate, self.bundle.smoothing_seconds, idx)
        x, y = make_inputs_targets(st, de, self.bundle.feature_key)  # float32, ours to change
        valid = np.isfinite(x).all(-1) & np.isfinite(y).all(-1)  # (w, P)
        if not valid.all():
            x[~valid] = 0.0
            y[~valid] = 0.0
        n_win, n_pts = valid.shape
        with torch.inference_mode():
            xb = self._norm.inputs(torch.from_numpy(x).view(n_win * n_pts, -1))
            yb = self._norm.targets(torch.from_numpy(y))[..., infer.outputs]
            res = infer(xb).view(n_win, n_pts, -1, len(infer.outputs)).sub_(yb.unsqueeze(-2))  # (w, P, C, K)
            per_point = (res.square_() @ self._weights[infer.outputs]).numpy().astype(np.float64)  # (w, P, C)
        if valid.all():
            return per_point.mean(1)
        counts = valid.sum(1)
        total = (per_point * valid[..., None]).sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(counts[:, None] > 0, total / np.maximum(counts, 1)[:, None], np.nan)

    def predict_proba(self, windows: WindowBatch) -> np.ndarray:
        """Calibrated class probabilities (W, C), columns in ``class_names`` order (scikit-learn style)."""
        from mavclass.verdicts.calibration import window_probabilities

        losses = self.window_losses(windows.states, windows.derivatives, rate=windows.rate)
        return window_probabilities(losses, self.gamma, self.calibration, self.class_names)

    def predict(self, windows: WindowBatch) -> list[str]:
        """One verdict per window (a class, rotorcraft, ambiguous, invalid, unfamiliar): the windows'
        own data pass the validity gate (no track: no status or raw-rate checks)."""
        from mavclass.verdicts.validity import gate_windows
        from mavclass.verdicts.verdict import judge_windows

        cls = self.classify(windows)
        from mavclass.telemetry.motion import not_wing_borne

        return judge_windows(cls.losses, cls.informative, gate_windows(windows), self.class_names, self.gamma,
                             self.calibration, wing_reasons=not_wing_borne(windows.states)).labels

    def classify(self, windows: WindowBatch, max_points: int | None = None) -> Classification:
        """Label every window of ``windows`` (batched: all classes in one forward pass)."""
        names = self.class_names
        n_cls = len(names)
        losses = self.window_losses(windows.states, windows.derivatives, max_points, windows.rate)
        motion = np.asarray(windows.motion, dtype=np.float64)
        informative = motion >= STATIC_THRESHOLD
        finite = np.isfinite(losses).all(1)
        safe = np.where(finite[:, None], losses, 0.0)
        logits = -self.gamma * safe
        logits -= logits.max(1, keepdims=True)
        probs = np.exp(logits)
        probs /= probs.sum(1, keepdims=True)
        order = np.argsort(safe, axis=1)
        best = order[:, 0]
        paper_labels = [names[i] if f else AMBIGUOUS for i, f in zip(best, finite, strict=True)]
        labels: list[str] = []
        reasons: list[str] = []
        margin = self.bundle.ambiguity_margin
        min_gap = self.bundle.min_loss_gap
        for w in range(len(windows)):
            if not finite[w]:
                labels.append(AMBIGUOUS)
                reasons.append("no valid samples in the window")
                probs[w] = 1.0 / n_cls
            elif not informative[w]:
                labels.append(AMBIGUOUS)
                reasons.append(
                    f"no dynamics to judge: motion score {motion[w]:.2g} < {STATIC_THRESHOLD:g} "
                    "(parked or perfectly still; every class fits)"
                )
                probs[w] = 1.0 / n_cls
            elif n_cls > 1 and (margin > 0 or min_gap > 0):
                l1, l2 = safe[w, order[w, 0]], safe[w, order[w, 1]]
                gap = (l2 - l1) / max(l2, 1e-12)
                if gap < margin or l2 - l1 < min_gap:
                    labels.append(AMBIGUOUS)
                    reasons.append(
                        f"{names[order[w, 0]]} and {names[order[w, 1]]} fit almost equally "
                        f"(loss gap {l2 - l1:.4f}, relative {gap:.3f})"
                    )
                else:
                    labels.append(names[best[w]])
                    reasons.append("")
            else:
                labels.append(names[best[w]])
                reasons.append("")
        return Classification(names, losses, probs, labels, informative, reasons, paper_labels)
