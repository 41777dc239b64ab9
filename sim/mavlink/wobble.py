"""Attitude motion the simulated dynamics do not have: a real airframe's 0.5-5 Hz wobble.

The residual study (docs/experiments.md, "Where real flights' excess loss comes from") found that
real multirotor windows carry about 9x the simulated angular-acceleration residual, nearly all of
it between 0.5 and 5 Hz, and that no part of the telemetry (estimator, baro, AHRS noise, rates,
held samples) explains it. What does is motion: rate-loop tracking error under motor and
propeller vibration, turbulence torques on the rotors, flexible arms, a loop tuned near its
margin. The simulated vehicles fly with ideal actuators in smooth air, so they never show it.

:func:`add_wobble` adds such motion to a trajectory *consistently*: a band-limited rotation
``delta`` of the airframe (roll and pitch at ``amplitude`` deg sd, yaw at half), the body rates
that rotation implies, and the change of the world acceleration when the thrust (fixed in the
body) turns with it, so the body-frame specific force is unchanged, as it is on a real airframe
that wobbles. Nothing of it can be predicted from the state: it is what a real flight's
derivatives carry beyond any airframe model, and what the residual limits have to allow for.
"""

from __future__ import annotations

import numpy as np

from sim.airframes.kinematics import body_to_ned
from sim.state import ATT, POS, RATES, VEL

GRAVITY = 9.80665
WOBBLE_BAND_HZ = (0.5, 5.0)  # where the real excess is (residual study)
# Angle amplitude spectrum ~ f^-SLOPE inside the band. The dev set's real multirotor windows, pooled,
# carry about as much angular-acceleration residual in 0.5-2 Hz as in 2-5 Hz (0.106 and 0.097): an
# angular-acceleration power density ~ f^-0.7, i.e. angle amplitude ~ f^-(2 + 0.35).
SLOPE = 1.6
YAW_SHARE = 0.5  # yaw wobbles less: no thrust-vector torque, only differential drag


def band_limited(n: int, dt: float, band: tuple[float, float], rng: np.random.Generator,
                 columns: int = 3, slope: float = 0.0) -> np.ndarray:
    """(n, columns) zero-mean noise of unit sd per column with its power between ``band`` Hz.

    White noise filtered in the frequency domain with cosine-tapered edges (a quarter of the
    band's lower edge, and of its upper edge, wide), so the process has no steps and no drift;
    inside the band its amplitude spectrum goes as ``(f / band[0]) ** -slope``."""
    if n < 4:
        return np.zeros((n, columns))
    spec = np.fft.rfft(rng.standard_normal((n, columns)), axis=0)
    f = np.fft.rfftfreq(n, dt)
    lo, hi = band
    gain = np.clip((f - 0.75 * lo) / (0.5 * lo), 0.0, 1.0) * np.clip((1.25 * hi - f) / (0.5 * hi), 0.0, 1.0)
    gain = np.sin(0.5 * np.pi * gain) ** 2 * (np.maximum(f, 0.75 * lo) / lo) ** -slope
    x = np.fft.irfft(spec * gain[:, None], n=n, axis=0)
    sd = x.std(axis=0)
    return x / np.where(sd > 0, sd, 1.0)


def _euler_matrix(att: np.ndarray) -> np.ndarray:
    """(T, 3, 3) NED-from-FRD rotation matrices of (roll, pitch, yaw) rows (the airframes' own)."""
    r = body_to_ned(att[:, 0], att[:, 1], att[:, 2])[:9]
    return np.stack(r, axis=-1).reshape(-1, 3, 3)


def _body_rates(att: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    """(T, 3) body FRD rates of Euler-angle rates at attitudes ``att`` (the inverse of W)."""
    cr, sr = np.cos(att[:, 0]), np.sin(att[:, 0])
    cp, sp = np.cos(att[:, 1]), np.sin(att[:, 1])
    dr, dp, dy = euler_dot.T
    return np.stack([dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy], axis=1)


def _detrended_integral(x: np.ndarray, dt: float) -> np.ndarray:
    """Cumulative (trapezoid) integral of (T, k) ``x`` with its straight-line trend removed (no drift)."""
    y = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(0.5 * (x[1:] + x[:-1]), axis=0) * dt])
    t = np.arange(x.shape[0], dtype=np.float64)
    a = np.polyfit(t, y, 1) if x.shape[0] > 1 else np.zeros((2, x.shape[1]))
    return y - (np.outer(t, a[0]) + a[1])


def add_wobble(time: np.ndarray, states: np.ndarray, amplitude_deg: float, rng: np.random.Generator,
               band: tuple[float, float] = WOBBLE_BAND_HZ) -> np.ndarray:
    """``states`` (T, 12) on the uniform grid ``time`` with the airframe wobbling by ``amplitude_deg``
    (sd of roll and pitch; yaw :data:`YAW_SHARE` of it) in ``band``; a copy, the input untouched."""
    out = np.array(states, dtype=np.float64)
    n = out.shape[0]
    if amplitude_deg <= 0 or n < 4:
        return out
    dt = float(time[1] - time[0])
    delta = band_limited(n, dt, band, rng, slope=SLOPE) * np.deg2rad(amplitude_deg) * np.array([1.0, 1.0, YAW_SHARE])
    att = out[:, ATT]
    new_att = att + delta
    accel = np.gradient(out[:, VEL], dt, axis=0)
    force = accel - np.array([0.0, 0.0, GRAVITY])  # world specific force, carried by the thrust
    r_old, r_new = _euler_matrix(att), _euler_matrix(new_att)
    body_force = np.einsum("tji,tj->ti", r_old, force)  # R^T f: unchanged as the airframe turns
    d_accel = np.einsum("tij,tj->ti", r_new, body_force) - force
    d_vel = _detrended_integral(d_accel, dt)
    out[:, VEL] += d_vel
    out[:, POS] += _detrended_integral(d_vel, dt)
    out[:, ATT] = new_att
    out[:, RATES] += _body_rates(new_att, np.gradient(delta, dt, axis=0))
    return out
