"""Time derivatives of resampled telemetry, estimated numerically (Savitzky-Golay, scipy).

The classifier compares predicted derivatives with observed ones, so the
observed ones must come from the telemetry alone (the simulator's analytic
derivatives are an oracle for tests only). A Savitzky-Golay filter fits a
local polynomial in a sliding window and differentiates it: it smooths the
float32 / millisecond quantisation and the resampling error while following
manoeuvres.

Parameters: a window of :data:`WINDOW_SECONDS` = 0.2 s and a cubic
(5 samples at 25 Hz, 21 at 100 Hz: the window length in samples follows the
grid rate, odd and at least ``polyorder + 2``, so every rate smooths over the
same time span). Chosen on 25 Hz telemetry of the simulator's mission and
paper flights against the analytic derivatives (tests/test_telemetry_derivatives.py):
0.2 s cubic beat 0.28 / 0.36 / 0.44 s and quadratic fits on every state for
every airframe (relative RMS error of linear accelerations 0.6-3 % on
missions, 2-4 % on paper fixed-wing flights; with 0.44 s it was 5-20 %). The
simulated telemetry carries no sensor noise beyond float32, so the shortest
cubic window wins; angular accelerations stay poor (40-70 % RMS error) because
much of their content lies above the 12.5 Hz Nyquist limit of 25 Hz
telemetry. Edges use scipy's ``mode="interp"`` (a polynomial fitted to the
edge window), so no sample is invented.

Noise trade-off (measured, missions, 25 Hz, with white noise of 1 cm on
position, 2 cm/s on velocity, 0.002 rad on angles, 0.01 rad/s on rates added
to every message): linear-acceleration relative RMS error is 30-100 % with
0.2 s, 8-27 % with 0.4 s, 7-21 % with 0.52 s; without noise 0.4 s costs
2.2-5 % instead of 1.2-2.7 %, and Euler-rate error grows from 4-6 % to
11-13 %. For noisy real logs pass ``savgol_seconds=0.4`` to the window
builder (the model must be trained with the same value).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

WINDOW_SECONDS = 0.2
POLYORDER = 3


def savgol_length(rate: float, window_seconds: float = WINDOW_SECONDS, polyorder: int = POLYORDER) -> int:
    """Odd window length in samples covering about ``window_seconds`` at ``rate`` Hz."""
    n = int(round(window_seconds * rate))
    if n % 2 == 0:
        n += 1
    return max(n, polyorder + 2 + (polyorder + 2 + 1) % 2)


def estimate_derivatives(
    values: np.ndarray,
    rate: float,
    window_seconds: float = WINDOW_SECONDS,
    polyorder: int = POLYORDER,
    axis: int = -2,
) -> np.ndarray:
    """d/dt of samples on a uniform grid of ``rate`` Hz along ``axis`` (time).

    Angles must already be unwrapped. Series shorter than the filter window
    get a shorter window, down to central differences (``np.gradient``).
    """
    x = np.asarray(values, dtype=np.float64)
    n = x.shape[axis]
    wl = savgol_length(rate, window_seconds, polyorder)
    if n < wl:
        wl = n if n % 2 else n - 1
    if wl <= polyorder:
        if n < 2:
            return np.zeros_like(x)
        return np.gradient(x, 1.0 / rate, axis=axis)
    return savgol_filter(x, wl, polyorder, deriv=1, delta=1.0 / rate, axis=axis, mode="interp")
