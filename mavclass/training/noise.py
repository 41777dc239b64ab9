"""The paper's robustness test: Gaussian noise on standardised states and derivatives.

Noise of ``sx`` (states) and ``sd`` (derivatives) times the per-component
standard deviation is added to the canonical 12-state and its 12 derivatives,
which is the same as noise of sx, sd on the standardised data. The standard
deviations are those of the evaluation windows themselves, except yaw: its
spread is taken on the wrapped angle, because an unwrapped yaw of a spinning
helicopter has a standard deviation of hundreds of radians (noise of that
size would randomise the heading rather than perturb it).
"""

from __future__ import annotations

import numpy as np

from mavclass.telemetry.state import ATTITUDE
from mavclass.telemetry.windowbatch import WindowBatch

PAPER_LEVELS: tuple[tuple[float, float], ...] = ((0.03, 0.05), (0.05, 0.10), (0.10, 0.15), (0.15, 0.20))


def component_std(windows: WindowBatch) -> tuple[np.ndarray, np.ndarray]:
    """Per-component standard deviations (12,) of states and derivatives over all samples."""
    s = windows.states.reshape(-1, 12)
    d = windows.derivatives.reshape(-1, 12)
    s_std = np.nanstd(s, axis=0)
    wrapped = np.angle(np.exp(1j * s[:, ATTITUDE]))
    s_std[ATTITUDE] = np.nanstd(wrapped, axis=0)
    return s_std, np.nanstd(d, axis=0)


def add_paper_noise(windows: WindowBatch, sx: float | np.ndarray, sd: float | np.ndarray,
                    rng: np.random.Generator, stds: tuple[np.ndarray, np.ndarray] | None = None) -> WindowBatch:
    """A copy of ``windows`` with Gaussian noise; the motion score is recomputed from the noisy data.

    ``sx`` and ``sd`` are fractions of the standard deviations, scalars or one per window.
    """
    s_std, d_std = stds if stds is not None else component_std(windows)
    sx = np.broadcast_to(np.asarray(sx, dtype=float), (len(windows),))[:, None, None]
    sd = np.broadcast_to(np.asarray(sd, dtype=float), (len(windows),))[:, None, None]
    states = windows.states + rng.standard_normal(windows.states.shape) * (sx * s_std)
    derivs = windows.derivatives + rng.standard_normal(windows.derivatives.shape) * (sd * d_std)
    return WindowBatch(states, derivs, windows.rate, windows.t_start.copy(), None, list(windows.source))
