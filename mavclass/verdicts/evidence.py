"""Evidence over many windows: per-class loss sums and the informative data they cover.

Over a log, or over everything a live vehicle has shown so far, the losses of
the informative windows are summed per class and the data they cover is
counted in window lengths (overlapping windows count their samples once). The
verdict layer (:mod:`mavclass.verdicts.verdict`, ``VehicleEvidence``) decides from
these; nothing here labels.
"""

from __future__ import annotations

import math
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


@dataclass
class Evidence:
    """One live vehicle's evidence: per-class loss sums, a count, and the data covered (bounded)."""

    n_classes: int
    sums: np.ndarray = field(init=False)
    windows: int = 0
    manoeuvring: int = 0  # of those windows, how many had a horizontal manoeuvre (mavclass.telemetry.motion)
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
