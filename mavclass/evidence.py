"""Evidence over many windows: the paper's rule (argmin of the per-class loss) applied to all of them.

One window's label is argmin_c L_c with confidences softmax(-gamma L). Over a
log, or over everything a live vehicle has shown so far, the label is the
argmin of the per-class losses averaged over the informative windows: a hover,
where a quadcopter and a helicopter fit alike, moves both averages by the same
amount, so the windows that separate the classes decide. The confidence treats
each window's worth of data as one independent piece of evidence, as the
per-window softmax does for one window: softmax(-gamma * n * mean L), n = the
informative data covered, in window lengths (overlapping windows count their
samples once). Measured on fresh 60-s missions flights it is under- rather
than over-confident (models/README.md). ``mavclass label`` (``--vote loss``)
and the live "since seen" column use this.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

AMBIGUOUS = "ambiguous"


def covered_windows(t_start: np.ndarray, seconds: float) -> float:
    """Time covered by windows starting at ``t_start`` (each ``seconds`` long), in window lengths.

    Overlaps count once: windows every half window over 60 s cover 6, not 11.
    """
    starts = np.sort(np.asarray(t_start, dtype=float))
    if not len(starts) or seconds <= 0:
        return 0.0
    ends = starts + seconds
    covered, lo, hi = 0.0, starts[0], ends[0]
    for s, e in zip(starts[1:], ends[1:], strict=True):
        if s > hi:
            covered += hi - lo
            lo, hi = s, e
        else:
            hi = max(hi, e)
    return (covered + hi - lo) / seconds


def loss_vote(losses: np.ndarray, use: np.ndarray, class_names: Sequence[str], gamma: float,
              evidence: float = 1.0) -> tuple[str, float, dict[str, float]]:
    """(label, confidence, probabilities) from the windows selected by ``use``: argmin of the mean
    loss, softmax(-gamma * evidence * mean loss), ``evidence`` = the data covered in window lengths."""
    losses = np.asarray(losses, dtype=float).reshape(-1, len(class_names))
    use = np.asarray(use, dtype=bool).reshape(len(losses)) & np.isfinite(losses).all(1)
    if not use.any():
        return AMBIGUOUS, math.nan, {}
    return _vote(losses[use].mean(0), class_names, gamma * max(evidence, 1.0))


def _vote(mean: np.ndarray, class_names: Sequence[str], gamma: float) -> tuple[str, float, dict[str, float]]:
    logits = -gamma * (mean - mean.min())
    p = np.exp(logits) / np.exp(logits).sum()
    best = int(np.argmin(mean))
    return class_names[best], float(p[best]), {c: float(v) for c, v in zip(class_names, p, strict=True)}


@dataclass
class Evidence:
    """One live vehicle's evidence: per-class loss sums, a count, and the data covered (bounded)."""

    n_classes: int
    sums: np.ndarray = field(init=False)
    windows: int = 0
    manoeuvring: int = 0  # of those windows, how many had a horizontal manoeuvre (mavclass.motion)
    covered: float = 0.0  # informative data seen, in window lengths (overlaps counted once)
    _last_end: float | None = field(default=None, repr=False)  # the previous window's last sample time

    def __post_init__(self) -> None:
        self.sums = np.zeros(self.n_classes)

    def add(self, losses: np.ndarray, t_end: float | None = None, seconds: float | None = None,
            manoeuvring: bool = False) -> bool:
        """Count one informative window's losses (C,); a non-finite row is ignored. True when counted.

        ``t_end`` / ``seconds`` (the window's last sample time and length) add the new data it
        covers since the previous window; without them each window counts as one.
        """
        row = np.asarray(losses, dtype=float).reshape(self.n_classes)
        if not np.isfinite(row).all():
            return False
        self.sums += row
        self.windows += 1
        self.manoeuvring += bool(manoeuvring)
        if t_end is None or not seconds or not math.isfinite(t_end):
            self.covered += 1.0
        else:
            new = seconds if self._last_end is None else min(max(t_end - self._last_end, 0.0), seconds)
            self.covered += new / seconds
            self._last_end = t_end  # a reboot's clock step back counts nothing, then goes on from there
        return True

    def vote(self, class_names: Sequence[str], gamma: float) -> tuple[str | None, float | None, dict[str, float]]:
        """(label, confidence, probabilities) over every window counted so far; (None, None, {}) before the first."""
        if not self.windows:
            return None, None, {}
        return _vote(self.sums / self.windows, class_names, gamma * max(self.covered, 1.0))
