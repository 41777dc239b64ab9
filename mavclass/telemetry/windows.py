"""The window builder: Track -> WindowBatch on a fixed grid, the one builder for live, files and training.

Steps, for each segment (reboot-free stretch) of a Track:

1. split each stream at gaps longer than ``max_gap`` seconds and intersect
   the two streams' runs: a window only covers time where both streams are
   present;
2. resample both streams onto one grid of ``rate`` Hz starting at the
   common span's start, with a cubic spline through the samples
   (scipy ``CubicSpline``; roll and yaw unwrapped first so a crossing of
   +-180 deg is not a jump). Packet loss only widens the spline's spacing;
   a spline through irregular, jittered samples is far more accurate than
   nearest or linear resampling for the derivative estimate that follows;
3. estimate derivatives of all 12 states on the grid
   (:mod:`mavclass.telemetry.derivatives`, Savitzky-Golay) over the span
   (long spans in blocks of about 10 min with 2 s of context on each side,
   so memory stays bounded), then cut windows of ``seconds`` every ``hop`` s.

States in a window: yaw unwrapped (continuous; shifted by whole turns so the
window's first sample lies in [-pi, pi)), roll wrapped to [-pi, pi),
everything else as sent. ``t_start`` is the window start in
seconds on the vehicle's ``time_boot_ms`` clock.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from mavclass.telemetry.derivatives import estimate_derivatives
from mavclass.telemetry.track import Track
from mavclass.telemetry.windowbatch import WindowBatch

_ROLL, _YAW = 0, 2  # columns of the attitude stream to unwrap
_BLOCK_S = 600  # long spans are resampled in blocks of about this many seconds (bounded memory)
_CONTEXT_S = 2.0  # grid seconds kept on each side of a block so its windows see no edge effects


def _runs(t_ms: np.ndarray, max_gap_ms: float) -> list[tuple[int, int]]:
    """Index ranges [a, b) of samples without a gap longer than max_gap_ms."""
    if t_ms.shape[0] == 0:
        return []
    cut = np.flatnonzero(np.diff(t_ms) > max_gap_ms) + 1
    edges = np.concatenate(([0], cut, [t_ms.shape[0]]))
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b - a >= 2]


def _segment_rows(stream, seg: int) -> tuple[int, int]:
    """Rows [a, b) of one segment: segments are stored in order, so a binary search finds them."""
    segs = stream.segment
    return int(np.searchsorted(segs, seg, side="left")), int(np.searchsorted(segs, seg, side="right"))


def common_spans(track: Track, max_gap: float = 1.0) -> list[tuple[int, float, float]]:
    """(segment, start ms, end ms) of every stretch where both streams run without long gaps."""
    out = []
    for seg in track.segments():
        pa, pb = _segment_rows(track.position, seg)
        aa, ab = _segment_rows(track.attitude, seg)
        pt, at = track.position.time_ms[pa:pb], track.attitude.time_ms[aa:ab]
        pr = [(pt[a], pt[b - 1]) for a, b in _runs(pt, max_gap * 1000.0)]
        ar = [(at[a], at[b - 1]) for a, b in _runs(at, max_gap * 1000.0)]
        i = j = 0
        while i < len(pr) and j < len(ar):
            lo, hi = max(pr[i][0], ar[j][0]), min(pr[i][1], ar[j][1])
            if hi > lo:
                out.append((seg, float(lo), float(hi)))
            if pr[i][1] < ar[j][1]:
                i += 1
            else:
                j += 1
    return out


def _spline_at(stream, seg: int, grid_ms: np.ndarray, unwrap: tuple[int, ...] = ()) -> np.ndarray:
    """Cubic spline through the stream's samples around the grid (same segment), evaluated on it."""
    sa, sb = _segment_rows(stream, seg)
    t_all = stream.time_ms[sa:sb]
    a = sa + max(int(np.searchsorted(t_all, grid_ms[0], side="right")) - 3, 0)
    b = sa + min(int(np.searchsorted(t_all, grid_ms[-1], side="left")) + 3, sb - sa)
    t = stream.time_ms[a:b]
    x = stream.values[a:b].astype(np.float64)
    for c in unwrap:
        x[:, c] = np.unwrap(x[:, c])
    if t.shape[0] < 4:  # too few points for a cubic: linear
        return np.stack([np.interp(grid_ms, t, x[:, c]) for c in range(x.shape[1])], axis=1)
    return CubicSpline((t - t[0]) / 1000.0, x, axis=0)((grid_ms - t[0]) / 1000.0)


def resample_grid(track: Track, segment: int, grid_ms: np.ndarray) -> np.ndarray:
    """(n, 12) states of one segment on the given grid times (ms, inside a common span)."""
    states = np.empty((grid_ms.shape[0], 12))
    states[:, :6] = _spline_at(track.position, segment, grid_ms)
    states[:, 6:] = _spline_at(track.attitude, segment, grid_ms, unwrap=(_ROLL, _YAW))
    return states


def resample_span(track: Track, segment: int, lo_ms: float, hi_ms: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid times (ms) and (n, 12) states of one common span on a ``rate`` Hz grid from ``lo_ms``."""
    n = int(np.floor((hi_ms - lo_ms) / 1000.0 * rate + 1e-9)) + 1
    grid = lo_ms + np.arange(n) * (1000.0 / rate)
    return grid, resample_grid(track, segment, grid)


def _finish(states: np.ndarray, rate: float, savgol_seconds: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of a resampled span, and the states with roll wrapped back."""
    deriv = estimate_derivatives(states, rate) if savgol_seconds is None else \
        estimate_derivatives(states, rate, savgol_seconds)
    out = states.copy()
    out[..., 6] = (out[..., 6] + np.pi) % (2.0 * np.pi) - np.pi
    return out, deriv


def _label(track: Track) -> str:
    key = f"{track.key[0]}:{track.key[1]}"
    return f"{track.source}#{key}" if track.source else key


def build_windows(
    track: Track,
    seconds: float = 10.0,
    rate: float = 25.0,
    hop: float | None = None,
    max_gap: float = 1.0,
    savgol_seconds: float | None = None,
) -> WindowBatch:
    """All windows of ``seconds`` s on a ``rate`` Hz grid, every ``hop`` s (default: back to back).

    Windows never cross a reboot or a gap longer than ``max_gap`` s; spans
    shorter than one window give none. Returns an empty WindowBatch if none fit.
    ``savgol_seconds`` overrides the derivative filter's window (default
    :data:`mavclass.telemetry.derivatives.WINDOW_SECONDS`); training and
    classification must use the same value.
    """
    if not (seconds > 0 and rate > 0):
        raise ValueError("window seconds and rate must be positive")
    size = int(round(seconds * rate))
    step = size if hop is None else max(1, int(round(hop * rate)))
    batches = []
    per_block = max(1, (_BLOCK_S * rate - size) // step)  # windows resampled together
    for seg, lo, hi in common_spans(track, max_gap):
        n = span_points(lo, hi, rate)
        first = list(range(0, n - size + 1, step))
        for k in range(0, len(first), int(per_block)):
            batches.append(span_windows(track, seg, lo, n, first[k:k + int(per_block)], size, rate, savgol_seconds))
    if not batches:
        return WindowBatch(np.zeros((0, size, 12)), np.zeros((0, size, 12)), rate, np.zeros(0), np.zeros(0), [])
    return batches[0] if len(batches) == 1 else WindowBatch.concat(batches)


def span_points(lo_ms: float, hi_ms: float, rate: float) -> int:
    """Grid points of a common span from ``lo_ms`` to ``hi_ms`` at ``rate`` Hz."""
    return int(np.floor((hi_ms - lo_ms) / 1000.0 * rate + 1e-9)) + 1


def span_windows(track: Track, segment: int, lo_ms: float, n: int, first: list[int], size: int, rate: float,
                 savgol_seconds: float | None = None) -> WindowBatch:
    """The windows of ``size`` grid points starting at grid indices ``first`` (sorted) of the common span
    that starts at ``lo_ms`` and has ``n`` points: the one cut of :func:`build_windows`, also used by the
    live monitor for its evidence windows (the same windows as ``label``, whatever the refresh pace).

    Resampled with ``_CONTEXT_S`` of context on each side (or the span's edge), as in build_windows.
    """
    ctx = int(np.ceil(_CONTEXT_S * rate))
    i0, i1 = max(first[0] - ctx, 0), min(first[-1] + size + ctx, n)
    grid = lo_ms + np.arange(i0, i1) * (1000.0 / rate)
    x, dx = _finish(resample_grid(track, segment, grid), rate, savgol_seconds)
    states = np.stack([x[a - i0:a - i0 + size] for a in first])
    derivs = np.stack([dx[a - i0:a - i0 + size] for a in first])
    starts = np.array([grid[a - i0] / 1000.0 for a in first])
    return WindowBatch(_yaw_from_pi(states), derivs, rate, starts, None, [_label(track)] * len(first))


def _yaw_from_pi(states: np.ndarray) -> np.ndarray:
    """Shift each window's unwrapped yaw by whole turns so its first sample lies in [-pi, pi)."""
    y0 = states[:, :1, 8]
    states[..., 8] -= 2.0 * np.pi * np.floor((y0 + np.pi) / (2.0 * np.pi))
    return states


def latest_window(
    track: Track, seconds: float = 10.0, rate: float = 25.0, max_gap: float = 1.0, context: float = 1.0,
    savgol_seconds: float | None = None,
) -> WindowBatch:
    """The most recent window of the latest span (live), or an empty batch if the span is too short.

    The grid ends at the span's end; derivatives are estimated over up to
    ``context`` extra seconds before the window so its first samples are not
    edge estimates.
    """
    size = int(round(seconds * rate))
    spans = common_spans(track, max_gap)
    if spans:
        seg, lo, hi = spans[-1]
        n_ctx = int(round(context * rate))
        avail = int(np.floor((hi - lo) / 1000.0 * rate + 1e-9)) + 1
        if avail >= size:
            n = min(avail, size + n_ctx)
            start = hi - (n - 1) * 1000.0 / rate
            grid, x = resample_span(track, seg, start, hi, rate)
            x, dx = _finish(x, rate, savgol_seconds)
            return WindowBatch(_yaw_from_pi(x[None, -size:].copy()), dx[None, -size:], rate,
                               np.array([grid[-size] / 1000.0]), None, [_label(track)])
    return WindowBatch(np.zeros((0, size, 12)), np.zeros((0, size, 12)), rate, np.zeros(0), np.zeros(0), [])
