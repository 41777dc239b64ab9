"""Training data as the network sees it: inputs and targets per window, the split, the normaliser, the weights."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mavclass.model.features import DYNAMIC_TARGETS, make_inputs_targets, smooth_windows
from mavclass.model.modelfile import Normaliser


@dataclass
class Sequences:
    """Trajectories or windows as network inputs/targets: x (M, T, F), y (M, T, 12), labels (M,)."""

    x: np.ndarray
    y: np.ndarray
    labels: np.ndarray
    rate: float

    @classmethod
    def from_states(cls, states: np.ndarray, derivatives: np.ndarray, labels: np.ndarray, rate: float,
                    feature_key: str, smoothing_seconds: float = 0.0) -> Sequences:
        """Smoothed as the classifier smooths, then featurised."""
        states, derivatives = smooth_windows(states, derivatives, rate, smoothing_seconds)
        x, y = make_inputs_targets(states, derivatives, feature_key)
        return cls(x, y, np.asarray(labels, dtype=np.int64), float(rate))

    def __len__(self) -> int:
        return self.x.shape[0]

    def subset(self, idx: np.ndarray) -> Sequences:
        return Sequences(self.x[idx], self.y[idx], self.labels[idx], self.rate)

    @staticmethod
    def concat(parts: list[Sequences]) -> Sequences:
        return Sequences(np.concatenate([p.x for p in parts]), np.concatenate([p.y for p in parts]),
                         np.concatenate([p.labels for p in parts]), parts[0].rate)


def split_indices(labels: np.ndarray, fractions: tuple[float, float, float], rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Train/val/test indices split by trajectory, stratified by class."""
    parts: list[list[np.ndarray]] = [[], [], []]
    for c in np.unique(labels):
        idx = rng.permutation(np.flatnonzero(labels == c))
        n_tr = int(round(fractions[0] * len(idx)))
        n_va = int(round(fractions[1] * len(idx)))
        parts[0].append(idx[:n_tr])
        parts[1].append(idx[n_tr : n_tr + n_va])
        parts[2].append(idx[n_tr + n_va :])
    return tuple(np.sort(np.concatenate(p)) if p else np.zeros(0, int) for p in parts)  # type: ignore[return-value]


def fit_normaliser(seqs: Sequences) -> Normaliser:
    """Per-feature mean and standard deviation over every finite training sample (see :class:`Normaliser`)."""
    def stats(a: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        flat = a.reshape(-1, a.shape[-1]).astype(np.float64)
        ok = np.isfinite(flat).all(1)
        flat = flat[ok]
        if len(flat) > 2_000_000:
            flat = flat[np.random.default_rng(0).choice(len(flat), 2_000_000, replace=False)]
        centre, scale = flat.mean(0), flat.std(0)
        scale = np.where(scale > 1e-6, scale, 1.0)
        return torch.tensor(centre, dtype=torch.float32), torch.tensor(scale, dtype=torch.float32)

    im, isd = stats(seqs.x)
    tm, tsd = stats(seqs.y)
    return Normaliser(im, isd, tm, tsd)


def target_weights(kind: str) -> torch.Tensor:
    """Weights of the 12 targets in losses: 'all' ones, or 'dynamic' (kinematic identities dropped)."""
    w = torch.ones(12)
    if kind == "dynamic":
        w = torch.zeros(12)
        w[list(DYNAMIC_TARGETS)] = 1.0
    elif kind != "all":
        raise ValueError(f"targets must be 'all' or 'dynamic', got {kind!r}")
    return w
