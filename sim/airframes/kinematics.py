"""Rigid-body kinematics shared by every airframe: body-to-NED rotation and Euler rates.

Arrays use the "row" layout of the airframes: one row per state component,
one column per vehicle, so each numpy operation runs on a contiguous vector.
"""

from __future__ import annotations

import numpy as np

COS_PITCH_MIN = 1e-6  # clamp on |cos(pitch)| in the Euler-rate matrix (see module docstring)


def body_to_ned(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, ...]:
    """Entries R00..R22 (row-major) of R = Rz(yaw) Ry(pitch) Rx(roll), body FRD -> NED,
    plus the sines and cosines (cr, sr, cp, sp) that callers reuse."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    spcr = sp * cr
    spsr = sp * sr
    return (
        cy * cp, cy * spsr - sy * cr, cy * spcr + sy * sr,
        sy * cp, sy * spsr + cy * cr, sy * spcr - cy * sr,
        -sp, cp * sr, cp * cr,
        cr, sr, cp, sp,
    )


def euler_rates(out: np.ndarray, x: np.ndarray, cr: np.ndarray, sr: np.ndarray,
                cp: np.ndarray, sp: np.ndarray) -> None:
    """Write d(roll, pitch, yaw)/dt = W(roll, pitch) (p, q, r) into rows 6..8 of ``out``.

    W holds 1/cos(pitch); |cos(pitch)| is clamped to COS_PITCH_MIN (sign kept) so
    tumbling open-loop runs give huge but finite rates, never NaN/Inf.
    """
    p, q, r = x[9], x[10], x[11]
    inv_c = 1.0 / np.copysign(np.maximum(np.abs(cp), COS_PITCH_MIN), cp)
    t = q * sr + r * cr
    out[6] = p + t * sp * inv_c
    out[7] = q * cr - r * sr
    out[8] = t * inv_c
