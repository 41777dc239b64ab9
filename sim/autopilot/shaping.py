"""Small numeric helpers shared by the autopilots: cheap clipping, angle wrapping and a smooth
(rate- and acceleration-limited) command follower."""

from __future__ import annotations

import numpy as np


def clip(a: np.ndarray, lo: float | np.ndarray, hi: float | np.ndarray) -> np.ndarray:
    """np.clip without its per-call overhead (the autopilots call it ~50 times per step)."""
    return np.minimum(np.maximum(a, lo), hi)


def wrap(a: np.ndarray) -> np.ndarray:
    """Angle into [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def follow(ref: np.ndarray, rate: np.ndarray, target: np.ndarray, k: float,
           rate_max: float | np.ndarray, acc_max: float | np.ndarray,
           step: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of a reference approaching ``target`` at rate ``k * error``, with that rate limited
    to ``rate_max`` and its change to ``acc_max``: commands without steps, so the loops it feeds
    never ask for an actuator jump when a mission target switches. Returns (ref, rate)."""
    want = clip(k * (target - ref), -rate_max, rate_max)
    rate = rate + clip(want - rate, -acc_max * step, acc_max * step)
    return ref + rate * step, rate
