"""Invariant network inputs and targets built from canonical 12-states and their derivatives.

Physics does not depend on where a vehicle is or which way it points, so the
network never sees position or yaw. The model file names the feature set it
was trained with (``name`` + ``version``) so a classifier can never feed a
model the wrong layout.

``body``  (default): inputs are the velocity in the body frame (R^T v_ned),
sin/cos of roll and pitch, and the body rates p, q, r; targets are the
position derivative and the specific force (R^T (dv/dt - g)) in the body
frame, the Euler-angle rates and the angular accelerations. In the body frame
the unknown thrust of a rotorcraft acts along one axis only, so the other
force components are predictable from the state: that is where drag and mass
show, and what separates the classes.

(A heading-frame set was tried and not shipped: docs/experiments.md.)

The features are exactly invariant to any translation (positions are unused) and to
any yaw rotation (yaw only enters through R, and a yaw rotation of the world
rotates v and dv/dt the same way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavclass.telemetry.state import POSITION, RATES, VELOCITY

GRAVITY_NED = np.array([0.0, 0.0, 9.81])

TARGET_NAMES: tuple[str, ...] = (
    "dx", "dy", "dz", "ax", "ay", "az", "droll", "dpitch", "dyaw", "dp", "dq", "dr",
)
# Targets that are kinematic identities, the same for every class (position
# derivative = velocity, Euler rates = W(roll, pitch) * body rates).
KINEMATIC_TARGETS = (0, 1, 2, 6, 7, 8)
# Targets that carry the airframe's dynamics (forces and torques).
DYNAMIC_TARGETS = (3, 4, 5, 9, 10, 11)


@dataclass(frozen=True)
class FeatureSet:
    """A named, versioned definition of the network's inputs and targets."""

    name: str
    version: int
    input_names: tuple[str, ...]
    target_names: tuple[str, ...] = TARGET_NAMES

    @property
    def key(self) -> str:
        return f"{self.name}-v{self.version}"

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_targets(self) -> int:
        return len(self.target_names)


FEATURE_SETS: dict[str, FeatureSet] = {
    "body-v1": FeatureSet(
        "body", 1, ("u", "v", "w", "sin_roll", "cos_roll", "sin_pitch", "cos_pitch", "p", "q", "r")
    ),
}
DEFAULT_FEATURES = "body-v1"


def get_feature_set(key: str) -> FeatureSet:
    """The feature set called ``key`` (for example ``body-v1``)."""
    try:
        return FEATURE_SETS[key]
    except KeyError:
        raise ValueError(f"unknown feature set {key!r}; known: {', '.join(FEATURE_SETS)}") from None


def _rotation_body_to_ned(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """ZYX Euler rotation matrices R (..., 3, 3) taking body FRD vectors to NED."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    r = np.empty(roll.shape + (3, 3))
    r[..., 0, 0] = cy * cp
    r[..., 0, 1] = cy * sp * sr - sy * cr
    r[..., 0, 2] = cy * sp * cr + sy * sr
    r[..., 1, 0] = sy * cp
    r[..., 1, 1] = sy * sp * sr + cy * cr
    r[..., 1, 2] = sy * sp * cr - cy * sr
    r[..., 2, 0] = -sp
    r[..., 2, 1] = cp * sr
    r[..., 2, 2] = cp * cr
    return r


def _to_body(vec_ned: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """R^T v for stacked rotations."""
    return np.einsum("...ji,...j->...i", rot, vec_ned)


def make_inputs_targets(
    states: np.ndarray, derivatives: np.ndarray, feature_key: str = DEFAULT_FEATURES
) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs (..., F) and targets (..., 12) as float32, from states and derivatives (..., 12)."""
    fs = get_feature_set(feature_key)
    states = np.asarray(states, dtype=np.float64)
    deriv = np.asarray(derivatives, dtype=np.float64)
    if states.shape[-1] != 12 or deriv.shape != states.shape:
        raise ValueError(f"states and derivatives must be (..., 12) alike, got {states.shape}, {deriv.shape}")
    roll, pitch, yaw = states[..., 6], states[..., 7], states[..., 8]
    vel = states[..., VELOCITY]
    rates = states[..., RATES]
    targets = np.empty(states.shape, dtype=np.float64)
    targets[..., 6:12] = deriv[..., 6:12]
    if fs.name == "body":
        rot = _rotation_body_to_ned(roll, pitch, yaw)
        inputs = np.concatenate(
            [
                _to_body(vel, rot),
                np.stack([np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)], axis=-1),
                rates,
            ],
            axis=-1,
        )
        targets[..., POSITION] = _to_body(deriv[..., POSITION], rot)
        targets[..., VELOCITY] = _to_body(deriv[..., VELOCITY] - GRAVITY_NED, rot)
    else:  # pragma: no cover - registry and branches are kept together
        raise ValueError(f"feature set {fs.key} has no implementation")
    return inputs.astype(np.float32), targets.astype(np.float32)


def smoothing_length(rate: float, seconds: float) -> int:
    """Odd number of samples of a centred moving average of ``seconds`` at ``rate`` Hz (1 = none)."""
    n = int(round(seconds * rate))
    return n + 1 if n % 2 == 0 and n > 0 else max(1, n)


def smooth_windows(states: np.ndarray, derivatives: np.ndarray, rate: float, seconds: float,
                   index: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving average over time (axis 1 of (W, S, 12)) of states and derivatives.

    White sensor noise averages out while the slow dynamics the network reads
    stay; training and classification call this same function (the model
    file records ``seconds``). Only the samples at ``index`` are returned
    (all by default), so a classifier that reads 64 samples of a window
    averages 64 neighbourhoods, not the whole window. The window edges repeat
    their end samples. Roll and pitch are averaged as differences from the
    centre sample wrapped to [-pi, pi) (telemetry wraps them); yaw is
    averaged as given (unwrapped in every WindowBatch). ``seconds`` = 0
    returns the inputs at ``index``.
    """
    n = states.shape[1]
    index = np.arange(n) if index is None else np.asarray(index)
    k = smoothing_length(rate, seconds)
    if k <= 1 or n < 2:
        return states[:, index], derivatives[:, index]
    h = k // 2
    centre = np.take(states, index, axis=1).astype(np.float64, copy=False)
    acc_s = centre.copy()
    acc_d = np.take(derivatives, index, axis=1).astype(np.float64, copy=False)
    # Whole turns to take off each roll/pitch neighbour: the same as wrapping
    # the difference from the centre to [-pi, pi), in one cheap pass per offset.
    turns = np.zeros(centre[..., 6:8].shape)
    for off in range(-h, h + 1):
        if off == 0:
            continue
        j = np.clip(index + off, 0, n - 1)
        nb = np.take(states, j, axis=1)
        acc_s += nb
        turns += np.round((nb[..., 6:8] - centre[..., 6:8]) / (2 * np.pi))
        acc_d += np.take(derivatives, j, axis=1)
    acc_s[..., 6:8] -= 2 * np.pi * turns
    acc_s /= k
    acc_d /= k
    return acc_s, acc_d
