"""Evidence over many windows: the paper's rule (argmin of the per-class loss) applied to all of them.

One window's label is argmin_c L_c with confidences softmax(-gamma L). Over a
log, or over everything a live vehicle has shown so far, the same rule on the
per-class losses averaged over the informative windows weighs each window by
how well it separates the classes: a hover, where a quadcopter and a
helicopter fit alike, moves the averages of both classes by the same amount.
``mavclass label`` (``--vote loss``) and the live "since seen" column use this.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

AMBIGUOUS = "ambiguous"


def loss_vote(losses: np.ndarray, use: np.ndarray, class_names: Sequence[str], gamma: float) -> tuple[str, float]:
    """(label, confidence) from the windows selected by ``use``: argmin of the mean loss, softmax(-gamma mean)."""
    losses = np.asarray(losses, dtype=float).reshape(-1, len(class_names))
    use = np.asarray(use, dtype=bool).reshape(len(losses)) & np.isfinite(losses).all(1)
    if not use.any():
        return AMBIGUOUS, math.nan
    return _vote(losses[use].mean(0), class_names, gamma)


def _vote(mean: np.ndarray, class_names: Sequence[str], gamma: float) -> tuple[str, float]:
    logits = -gamma * (mean - mean.min())
    p = np.exp(logits) / np.exp(logits).sum()
    best = int(np.argmin(mean))
    return class_names[best], float(p[best])


@dataclass
class Evidence:
    """Running sum of one vehicle's per-class window losses (bounded: C numbers and a count)."""

    n_classes: int
    sums: np.ndarray = field(init=False)
    windows: int = 0

    def __post_init__(self) -> None:
        self.sums = np.zeros(self.n_classes)

    def add(self, losses: np.ndarray) -> bool:
        """Count one informative window's losses (C,); a non-finite row is ignored. True when counted."""
        row = np.asarray(losses, dtype=float).reshape(self.n_classes)
        if not np.isfinite(row).all():
            return False
        self.sums += row
        self.windows += 1
        return True

    def vote(self, class_names: Sequence[str], gamma: float) -> tuple[str | None, float | None]:
        """(label, confidence) over every window counted so far; (None, None) before the first."""
        if not self.windows:
            return None, None
        return _vote(self.sums / self.windows, class_names, gamma)
