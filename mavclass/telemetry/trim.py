"""Heading-trim statistics: what a window says about a lean that is fixed in the body frame.

A helicopter's tail rotor pushes it sideways, and it hangs rolled by its hover
trim (ArduPilot's ATC_HOVR_ROL_TRM, about 3 deg) to hold position; a
multirotor has no such force. In one window the two look alike, because a side
wind leans a multirotor the same way. But the wind is fixed in the world and
the trim in the body: over a flight whose heading changes, a lean that turns
with the vehicle is the tail rotor, one that stays put in the world is wind.

The model, for steady 1-s bins of a window (small accelerations, slow rates):
the thrust direction's horizontal lean in the yaw-aligned frame,
u = -tan(pitch) forward and w = tan(roll) / cos(pitch) right, is

    [u, w] = R(yaw)^T a / g + diag(K_x, K_y) R(yaw)^T (v - wind(h)) + [u0, w0]

with ``a`` and ``v`` the horizontal acceleration and ground velocity (NED), a
linear drag against the air with its own slope forward and sideways (a
fuselage drags more sideways), the wind fixed in the world but growing with
height, wind(h) = W0 + W1 h (the surface layer: a real wind near the ground
grows with height, roughly logarithmically, and ArduPilot SITL scales its wind
by sqrt(h / 60 m) below 60 m; a constant wind fitted to a flight that climbed
through that gradient reads its change as a body-fixed lean and biased the
trim by up to 2 deg in 6-8 m/s of SITL wind), and ``[u0, w0]`` a body-fixed
offset: the hover trim (w0) plus any level error of the attitude estimate. It
is linear in (w0, u0, K_x, K_y and the eight products of the slopes with the
wind's and its gradient's components), so a window
contributes its normal-equation sums and a flight adds them up, bounded, live
or from a log (:mod:`mavclass.verdicts.trim_evidence` solves and judges them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavclass.telemetry.motion import GROUND_ATTITUDE_SD, GROUND_CLIMB, GROUND_HEIGHT, GROUND_SPEED
from mavclass.telemetry.state import PITCH, POSITION, RATES, ROLL, VELOCITY, YAW

G = 9.80665
N_PARAMS = 12  # w0, u0, forward wind lean (N, E), side wind lean (N, E), K_x, K_y, and the wind gradient's
#                forward (N, E) and side (N, E) leans per HEIGHT_SCALE of height
GRADIENT = slice(8, 12)
HEIGHT_SCALE = 10.0  # m: the gradient terms per 10 m of height, so the normal equations stay well scaled
BIN_SECONDS = 1.0  # bins about as long as the autopilot's attitude loop settles: residuals close to independent
MAX_TILT_DEG = 35.0  # beyond it the small-lean model and the drag law stop holding
MAX_ACCEL = 3.0  # m/s^2, horizontal: steady enough that the lean is trim, wind and drag
MAX_SPEED = 8.0  # m/s: slow flight, where a linear drag law holds for rotorcraft
MAX_RATE = 0.5  # rad/s, roll and pitch rates: not in a manoeuvre
HEADING_BINS = 36  # 10-deg sectors: how much of the compass the steady flight covered
# Bins within GROUND_HEIGHT of the lowest point seen may stand on the gear, level whatever the trim
# and the wind (a helicopter on its skids does not hang at its trim), and feel ground effect: not
# used. When the vehicle was never seen on the ground (a listener that joined it in flight), its
# lowest point may be a hover: only bins there that rest as a vehicle on its gear does are left out
# (the validity gate's "on the ground" limits, mavclass.telemetry.motion).


@dataclass
class TrimRows:
    """Per-window normal-equation sums: ``xtx`` (W, 12, 12), ``xty`` (W, 12), ``yty`` (W,), ``rows`` (W,)
    (two rows per steady bin), and the headings of the steady bins as (W, HEADING_BINS) counts."""

    xtx: np.ndarray
    xty: np.ndarray
    yty: np.ndarray
    rows: np.ndarray
    headings: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)


def empty_rows(n: int) -> TrimRows:
    return TrimRows(np.zeros((n, N_PARAMS, N_PARAMS)), np.zeros((n, N_PARAMS)), np.zeros(n), np.zeros(n),
                    np.zeros((n, HEADING_BINS)))


def _bins(x: np.ndarray, per_bin: int) -> np.ndarray:
    """(W, S, ...) -> (W, B, ...) bin means over whole bins of ``per_bin`` samples."""
    w, s = x.shape[:2]
    b = s // per_bin
    return x[:, : b * per_bin].reshape(w, b, per_bin, *x.shape[2:]).mean(axis=2)


def trim_rows(states: np.ndarray, derivatives: np.ndarray, rate: float,
              ground_down: float | np.ndarray | None = None, ground_seen: bool = True) -> TrimRows:
    """The regression sums of every window of (W, S, 12) states and derivatives on a ``rate`` Hz grid.
    ``ground_down``: the lowest point seen (NED down, m; one, or one per window): bins within
    ``GROUND_HEIGHT`` of it are left out (None: none is); with ``ground_seen`` False (the vehicle
    was never seen on the ground, so that point may be a hover) only those that rest there."""
    states = np.asarray(states, dtype=np.float64)
    derivatives = np.asarray(derivatives, dtype=np.float64)
    n = states.shape[0]
    per_bin = max(int(round(BIN_SECONDS * rate)), 1)
    if n == 0 or states.shape[1] < per_bin:
        return empty_rows(n)
    roll, pitch, yaw = (_bins(states[..., k], per_bin) for k in (ROLL, PITCH, YAW))
    vel = _bins(states[..., VELOCITY], per_bin)
    down = _bins(states[..., POSITION][..., 2], per_bin)
    h = -down / HEIGHT_SCALE  # height in the track's own frame
    acc = _bins(derivatives[..., VELOCITY], per_bin)
    rates = np.abs(states[..., RATES][..., :2])
    w, s = rates.shape[:2]
    b = s // per_bin
    rate_max = rates[:, : b * per_bin].reshape(w, b, per_bin, 2).max(axis=(2, 3))
    with np.errstate(invalid="ignore"):
        tilt = np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1.0, 1.0)))
        steady = ((tilt < MAX_TILT_DEG) & (np.hypot(acc[..., 0], acc[..., 1]) < MAX_ACCEL)
                  & (np.hypot(vel[..., 0], vel[..., 1]) < MAX_SPEED) & (rate_max < MAX_RATE))
    steady &= (np.isfinite(roll) & np.isfinite(pitch) & np.isfinite(yaw) & np.isfinite(vel).all(-1)
               & np.isfinite(acc).all(-1) & np.isfinite(h))
    if ground_down is not None:
        ground = np.broadcast_to(np.asarray(ground_down, dtype=np.float64), (n,))[:, None]
        with np.errstate(invalid="ignore"):
            low = down > ground - GROUND_HEIGHT  # an unknown ground (NaN) leaves nothing out
        if not ground_seen:
            low &= _resting(states, per_bin)
        steady &= ~low
    c, s_ = np.cos(yaw), np.sin(yaw)
    vn, ve, an, ae = vel[..., 0], vel[..., 1], acc[..., 0] / G, acc[..., 1] / G
    u = -np.tan(pitch) - (c * an + s_ * ae)
    wv = np.tan(roll) / np.cos(pitch) - (-s_ * an + c * ae)
    zero, one = np.zeros_like(c), np.ones_like(c)
    # body-axis drag, forward and sideways apart: K_x (R^T (v - wind))_x and K_y (...)_y; the wind
    # terms (K_x wind, K_y wind) are four unknown constants beside the two slopes and the offsets, and
    # the gradient's (K_x W1, K_y W1) four more, each times the height
    h = np.where(steady, h, 0.0)
    x_u = np.stack([zero, one, c, s_, zero, zero, c * vn + s_ * ve, zero, c * h, s_ * h, zero, zero], axis=-1)
    x_w = np.stack([one, zero, zero, zero, -s_, c, zero, -s_ * vn + c * ve, zero, zero, -s_ * h, c * h], axis=-1)
    m = steady[..., None]
    x_u, x_w = np.where(m, x_u, 0.0), np.where(m, x_w, 0.0)
    u, wv = np.where(steady, u, 0.0), np.where(steady, wv, 0.0)
    xtx = np.einsum("wbi,wbj->wij", x_u, x_u) + np.einsum("wbi,wbj->wij", x_w, x_w)
    xty = np.einsum("wbi,wb->wi", x_u, u) + np.einsum("wbi,wb->wi", x_w, wv)
    yty = (u**2 + wv**2).sum(1)
    sector = (np.floor(np.mod(np.where(steady, yaw, 0.0), 2 * np.pi) / (2 * np.pi) * HEADING_BINS)).astype(int)
    sector = np.clip(sector, 0, HEADING_BINS - 1)
    headings = np.zeros((n, HEADING_BINS))
    rows_i, _ = np.nonzero(steady)
    np.add.at(headings, (rows_i, sector[steady]), 1.0)
    return TrimRows(xtx, xty, yty, 2.0 * steady.sum(1), headings)


def _resting(states: np.ndarray, per_bin: int) -> np.ndarray:
    """(W, B) bins that rest as a vehicle on its gear does: slow, not climbing, attitude still."""
    w, s = states.shape[:2]
    b = s // per_bin

    def per(x: np.ndarray) -> np.ndarray:
        return x[:, : b * per_bin].reshape(w, b, per_bin)

    sd = np.radians(GROUND_ATTITUDE_SD)
    with np.errstate(invalid="ignore"):
        slow = per(np.hypot(states[..., VELOCITY][..., 0], states[..., VELOCITY][..., 1])).max(axis=2) < GROUND_SPEED
        level = np.abs(per(states[..., VELOCITY][..., 2])).max(axis=2) < GROUND_CLIMB
        still = (per(states[..., ROLL]).std(axis=2) < sd) & (per(states[..., PITCH]).std(axis=2) < sd)
    return slow & level & still


def heading_spread_deg(headings: np.ndarray) -> float:
    """Degrees of the compass covered: 360 less the widest run of empty sectors (circular)."""
    occupied = np.asarray(headings) > 0
    if not occupied.any():
        return 0.0
    ring = np.concatenate([occupied, occupied])
    gap = run = 0
    for o in ring:
        run = 0 if o else run + 1
        gap = max(gap, run)
    gap = min(gap, len(occupied))
    return float(360.0 * (len(occupied) - gap) / len(occupied))
