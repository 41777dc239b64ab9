"""WindowBatch: what the classifier sees, whatever the data came from (live, logs, simulator)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavclass.telemetry.motion import MANOEUVRE_SPREAD, horizontal_spread, motion_score


@dataclass
class WindowBatch:
    """W windows of S samples on a fixed grid of ``rate`` Hz.

    ``states`` are canonical 12-states (yaw unwrapped), ``derivatives`` their
    time derivatives (estimated from telemetry, or the simulator's analytic
    ones for the paper protocol). ``motion`` comes from :func:`motion_score`.
    """

    states: np.ndarray  # (W, S, 12)
    derivatives: np.ndarray  # (W, S, 12)
    rate: float  # Hz of the grid
    t_start: np.ndarray = field(default=None)  # (W,) seconds, start of each window on its source clock
    motion: np.ndarray = field(default=None)  # (W,) data-based motion score
    source: list[str] = field(default_factory=list)  # optional per-window origin (track key, file)

    def __post_init__(self) -> None:
        self.states = np.asarray(self.states, dtype=np.float64)
        self.derivatives = np.asarray(self.derivatives, dtype=np.float64)
        if self.states.ndim != 3 or self.states.shape[-1] != 12 or self.derivatives.shape != self.states.shape:
            raise ValueError(f"windows must be (W, S, 12) states and derivatives, got {self.states.shape} and {self.derivatives.shape}")
        n = self.states.shape[0]
        if self.t_start is None:
            self.t_start = np.zeros(n)
        if self.motion is None:
            self.motion = motion_score(self.states, self.derivatives) if n else np.zeros(0)

    def __len__(self) -> int:
        return self.states.shape[0]

    @property
    def seconds(self) -> float:
        return self.states.shape[1] / self.rate

    @property
    def spread(self) -> np.ndarray:
        """(W,) horizontal velocity spread of each window, m/s (:func:`mavclass.telemetry.motion.horizontal_spread`)."""
        return horizontal_spread(self.states) if len(self) else np.zeros(0)

    @property
    def manoeuvring(self) -> np.ndarray:
        """(W,) bool: the window carries a horizontal manoeuvre (what tells rotorcraft types apart)."""
        return self.spread >= MANOEUVRE_SPREAD

    def subset(self, index: np.ndarray) -> WindowBatch:
        """The windows selected by a boolean mask or index array."""
        idx = np.arange(len(self))[index]
        src = [self.source[i] for i in idx] if self.source else []
        return WindowBatch(self.states[idx], self.derivatives[idx], self.rate, self.t_start[idx], self.motion[idx], src)

    @staticmethod
    def concat(batches: list[WindowBatch]) -> WindowBatch:
        """Join batches of the same grid rate and window length."""
        if not batches:
            raise ValueError("nothing to concatenate")
        rate = batches[0].rate
        return WindowBatch(
            np.concatenate([b.states for b in batches]),
            np.concatenate([b.derivatives for b in batches]),
            rate,
            np.concatenate([b.t_start for b in batches]),
            np.concatenate([b.motion for b in batches]),
            sum((b.source for b in batches), []),
        )
