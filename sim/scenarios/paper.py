"""The paper's open-loop manoeuvre sets (the ``paper`` scenario family).

Each trajectory draws one condition uniformly at random, a randomised initial
state and a constant control held for the whole run, as the public reference
implementation does (14 quadcopter, 14 helicopter, 10 fixed-wing conditions;
the numbers below are its facts, the code is ours). Initial states are drawn in
the reference's frames and mapped into the canonical NED/FRD state:

- rotorcraft (z-up world, FLU body; z in [10, 100] is altitude): north = x,
  east = -y, down = -z, roll = phi, pitch = -theta, yaw = -psi, p, -q, -r.
  Controls are used unchanged (the airframe modules keep the reference's
  control meaning, see :mod:`sim.airframes.quadcopter`). Initial yaw is wrapped
  to [-pi, pi) like MAVLink's ATTITUDE.yaw (the physics does not depend on it).
- fixed-wing (state [u, v, w, p, q, r, phi, theta, psi, x, y, z], already NED):
  the body velocity is rotated into NED velocity with R(phi, theta, psi).

Some runs are not physical and are reproduced as they are: helicopter yaw runs
spin up to ~300 rad/s and some rotorcraft runs tumble. Rotorcraft ``hover`` runs
start exactly static (zero velocity, level) at hover control, so they stay
perfectly still.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..airframes import get_airframe
from ..airframes.base import Airframe
from ..airframes.kinematics import body_to_ned
from ..integrate import rollout_resolved
from ..trajectory import TrajectoryBatch

DEG = np.pi / 180.0

QUAD_CONDITIONS = (
    "hover", "climb", "descend", "yaw_left", "yaw_right",
    "roll_left", "y_negative", "roll_right", "y_positive",
    "pitch_forward", "x_positive", "pitch_back", "x_negative", "disturbed",
)
HELI_CONDITIONS = (
    "hover", "ascend", "descend", "cyclicPitch_forward", "x_positive",
    "cyclicPitch_backward", "x_negative", "cyclicRoll_left", "y_negative",
    "cyclicRoll_right", "y_positive", "yaw_left", "yaw_right", "disturbed",
)
FW_CONDITIONS = (
    "cruise", "climb", "descend", "yaw_left", "yaw_right",
    "roll_left", "roll_right", "pitch_up", "pitch_down", "disturbed",
)

QUAD_DELTA = 25.0  # rad/s manoeuvre step on the motor speeds
FW_DELTA_THROTTLE = 0.15
FW_MAX_A, FW_MAX_E, FW_MAX_R = 0.01, 0.01, 0.02  # surface ranges of the reference's final sampler

# reference z-up state index order: x y z vx vy vz phi theta psi p q r (same slots as NED)
_ZUP_TO_NED = np.array([1, -1, -1, 1, -1, -1, 1, -1, -1, 1, -1, -1], dtype=float)


def _rotor_base(rng: np.random.Generator) -> np.ndarray:
    """Reference rotorcraft start: random position (z-up altitude 10..100 m), small velocity."""
    s = np.zeros(12)
    s[0:2] = rng.uniform(-20, 20, 2)
    s[2] = rng.uniform(10, 100)
    s[3:6] = rng.uniform(-0.2, 0.2, 3)
    return s


def _quad_condition(cond: str, rng: np.random.Generator, hover: float) -> tuple[np.ndarray, np.ndarray]:
    """(z-up initial state, motor speeds) of one quadcopter condition."""
    d = QUAD_DELTA
    s = _rotor_base(rng)
    w = np.full(4, hover)
    hi, lo = hover + 0.5 * d, hover - 0.5 * d

    def tilt(angle_idx: int, rate_idx: int, sign: float) -> None:
        s[angle_idx] = sign * rng.uniform(5 * DEG, 10 * DEG)
        s[rate_idx] = sign * rng.uniform(0.1, 0.3)

    if cond == "hover":
        s[3:6] = 0.0
    elif cond == "climb":
        w[:] = hover + d
        s[3:5] = 0.0
        s[5] = rng.uniform(0.2, 0.5)
    elif cond == "descend":
        w[:] = hover - d
        s[3:5] = 0.0
        s[5] = -rng.uniform(0.2, 0.5)
    elif cond in ("yaw_left", "yaw_right"):
        sign = 1.0 if cond == "yaw_left" else -1.0
        w[:] = (hi, lo, hi, lo) if sign > 0 else (lo, hi, lo, hi)
        s[11] = sign * rng.uniform(0.1, 0.3)
        s[8] = rng.uniform(0, 2 * np.pi)
    elif cond == "roll_left":
        w[:] = (hi, lo, lo, hi)
        tilt(6, 9, 1.0)
    elif cond == "roll_right":
        w[:] = (lo, hi, hi, lo)
        tilt(6, 9, -1.0)
    elif cond in ("y_negative", "y_positive"):
        tilt(6, 9, 1.0 if cond == "y_negative" else -1.0)
    elif cond == "pitch_forward":
        w[:] = (lo, lo, hi, hi)
        tilt(7, 10, 1.0)
    elif cond == "pitch_back":
        w[:] = (hi, hi, lo, lo)
        tilt(7, 10, -1.0)
    elif cond in ("x_positive", "x_negative"):
        tilt(7, 10, 1.0 if cond == "x_positive" else -1.0)
    elif cond == "disturbed":
        w = rng.uniform(hover - d, hover + d, 4)
        s = rng.uniform(-0.5, 0.5, 12)
        s[0:2] = rng.uniform(-5, 5, 2)
        s[2] = rng.uniform(5, 30)
    else:  # pragma: no cover - the condition tuples are closed
        raise ValueError(cond)
    return s, w


def _heli_condition(cond: str, rng: np.random.Generator, m: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """(z-up initial state, [Tm, Tr, cyclic_roll, cyclic_pitch]) of one helicopter condition."""
    s = _rotor_base(rng)
    angle = rng.uniform(10, 20) * DEG
    force = rng.uniform(0.15, 0.25) * m * g
    hover = m * g
    tilted = hover / np.cos(angle)
    u = np.array([hover, 0.0, 0.0, 0.0])
    if cond == "hover":
        s[3:6] = 0.0
    elif cond == "ascend":
        u[0] = hover + force
        s[5] = rng.uniform(0.2, 0.5)
    elif cond == "descend":
        u[0] = hover - force
        s[5] = -rng.uniform(0.2, 0.5)
    elif cond in ("cyclicPitch_forward", "x_positive", "cyclicPitch_backward", "x_negative"):
        sign = 1.0 if cond in ("cyclicPitch_forward", "x_positive") else -1.0
        if cond.startswith("cyclic"):
            u[3] = sign * angle
        s[7] = sign * angle
        s[3] = sign * rng.uniform(0.2, 0.5)
        u[0] = tilted
    elif cond in ("cyclicRoll_left", "y_negative", "cyclicRoll_right", "y_positive"):
        sign = 1.0 if cond in ("cyclicRoll_left", "y_negative") else -1.0
        if cond.startswith("cyclic"):
            u[2] = sign * angle
        s[6] = sign * angle
        # the reference starts cyclicRoll_right drifting +y (like the left runs); kept as is
        s[4] = (-1.0 if cond == "y_positive" else 1.0) * rng.uniform(0.2, 0.5)
        u[0] = tilted
    elif cond in ("yaw_left", "yaw_right"):
        u[1] = (5.0 if cond == "yaw_left" else -5.0) * force
        u[3] = angle
        s[7] = angle
    elif cond == "disturbed":
        u[0] = hover + rng.uniform(-0.1, 0.1) * m * g
        u[1] = force * rng.uniform(-3, 3)
        u[2] = rng.uniform(-1, 1) * angle
        u[3] = rng.uniform(-1, 1) * angle
        s[0:2] = rng.uniform(-5, 5, 2)
        s[2] = rng.uniform(5, 30)
    else:  # pragma: no cover
        raise ValueError(cond)
    return s, u


def _fw_condition(cond: str, rng: np.random.Generator, base_throttle: float) -> tuple[np.ndarray, np.ndarray]:
    """(reference body-velocity state [u v w p q r phi theta psi x y z], controls) of one condition."""
    dthr, max_a, max_e, max_r = FW_DELTA_THROTTLE, FW_MAX_A, FW_MAX_E, FW_MAX_R
    thr, da, de, dr = base_throttle, 0.0, 0.0, 0.0
    s = np.zeros(12)
    s[0] = 20.0
    s[9:11] = rng.uniform(-10, 10, 2)
    s[11] = rng.uniform(-120, -100)
    if cond == "cruise":
        de = -0.005
    elif cond in ("climb", "descend"):
        sign = 1.0 if cond == "climb" else -1.0
        thr += sign * rng.uniform(0, dthr)
        de = -sign * rng.uniform(0, max_e) * 0.5
        s[2] = -sign * rng.uniform(0.5, 1.0)
        s[7] = sign * 20 * DEG
        s[4] = sign * rng.uniform(0.02, 0.08)
    elif cond in ("yaw_left", "yaw_right"):
        sign = 1.0 if cond == "yaw_left" else -1.0
        dr = sign * rng.uniform(0.01, max_r) * 0.5
        da, de = sign * 0.008, -0.008
        s[3], s[5], s[6] = sign * 2 * DEG, sign * 3 * DEG, sign * 15 * DEG
    elif cond in ("roll_left", "roll_right"):
        sign = 1.0 if cond == "roll_left" else -1.0
        da = sign * rng.uniform(0.001, max_a) * 0.5
        s[6] = sign * 15 * DEG
        s[3] = sign * rng.uniform(0.05, 0.1)
    elif cond in ("pitch_up", "pitch_down"):
        sign = 1.0 if cond == "pitch_up" else -1.0
        de = -sign * rng.uniform(0, max_e) * 0.5
        s[7] = sign * 6 * DEG
        s[4] = sign * rng.uniform(0.03, 0.08)
    elif cond == "disturbed":
        thr = base_throttle + rng.uniform(-dthr, dthr)
        da = rng.uniform(-max_a, max_a) * 0.5
        de = rng.uniform(-max_e, max_e) * 0.5
        dr = rng.uniform(-max_r, max_r) * 0.5
        s = np.zeros(12)
        s[0] = rng.uniform(15, 25)
        s[1:3] = rng.uniform(-0.5, 0.5, 2)
        s[3:6] = rng.uniform(-0.3, 0.3, 3)
        s[6:9] = rng.uniform(-0.2, 0.2, 3)
        s[11] = rng.uniform(-150, -50)
    else:  # pragma: no cover
        raise ValueError(cond)
    return s, np.array([np.clip(thr, 0.0, 1.0), da, de, dr])


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _rotor_to_ned(s: np.ndarray) -> np.ndarray:
    """Reference z-up/FLU state -> canonical NED/FRD state (yaw wrapped to [-pi, pi))."""
    x = s * _ZUP_TO_NED
    x[8] = _wrap(x[8])
    return x


def _fw_to_ned(s: np.ndarray) -> np.ndarray:
    """Reference fixed-wing state (body velocities first, position last) -> canonical state."""
    roll, pitch, yaw = s[6], s[7], s[8]
    r = body_to_ned(np.array(roll), np.array(pitch), np.array(yaw))
    rot = np.array(r[:9], dtype=float).reshape(3, 3)
    x = np.empty(12)
    x[0:3] = s[9:12]
    x[3:6] = rot @ s[0:3]
    x[6:9] = s[6:9]
    x[8] = _wrap(x[8])
    x[9:12] = s[3:6]
    return x


def sample_initial(airframe: Airframe, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Draw n paper scenarios: (x0 (n, 12) NED/FRD, constant controls (n, nc), condition names)."""
    P = airframe.params
    if airframe.name == "quadcopter":
        conds = QUAD_CONDITIONS
        hover = P.hover_omega

        def one(c: str) -> tuple[np.ndarray, np.ndarray]:
            s, w = _quad_condition(c, rng, hover)
            return _rotor_to_ned(s), np.clip(w, 0.1 * P.omega_max, P.omega_max)
    elif airframe.name == "helicopter":
        conds = HELI_CONDITIONS

        def one(c: str) -> tuple[np.ndarray, np.ndarray]:
            s, u = _heli_condition(c, rng, P.m, P.g)
            return _rotor_to_ned(s), u
    elif airframe.name == "fixed-wing":
        conds = FW_CONDITIONS

        def one(c: str) -> tuple[np.ndarray, np.ndarray]:
            s, u = _fw_condition(c, rng, P.trim_throttle)
            return _fw_to_ned(s), u
    else:
        raise ValueError(f"no paper scenarios for airframe {airframe.name!r}")
    sampler: Callable[[str], tuple[np.ndarray, np.ndarray]] = one
    names = [conds[i] for i in rng.integers(0, len(conds), n)]
    x0 = np.empty((n, 12))
    u = np.empty((n, airframe.n_controls))
    for i, c in enumerate(names):
        x0[i], u[i] = sampler(c)
    return x0, u, names


def sampling(seconds: float, rate: float, dt: float) -> tuple[int, int]:
    """(n_samples, sample_every) for a run of ``seconds`` sampled at ``rate`` Hz with step ``dt``."""
    if seconds <= 0 or rate <= 0 or dt <= 0:
        raise ValueError("seconds, rate and dt must be positive")
    every = round(1.0 / (rate * dt))
    if every < 1 or abs(every * rate * dt - 1.0) > 1e-9:
        raise ValueError(f"rate {rate} Hz must divide the integration rate {1 / dt:g} Hz")
    n_samples = int(round(seconds * rate))
    if n_samples < 1:
        raise ValueError("seconds * rate must give at least one sample")
    return n_samples, every


def paper_batch(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                dt: float = 0.01, out: tuple[np.ndarray, np.ndarray] | None = None) -> TrajectoryBatch:
    """n open-loop paper trajectories of ``airframe``, sampled at ``rate`` Hz for ``seconds``
    (samples at k / rate, k = 0 .. seconds * rate - 1, like the reference's arange(0, 10, 0.01)).
    ``out``: optional (states, derivatives) arrays (n, T, 12) filled in place."""
    af = get_airframe(airframe)
    n_samples, every = sampling(seconds, rate, dt)
    x0, u, names = sample_initial(af, n, rng)
    ro = rollout_resolved(af, x0, u, dt=dt, n_samples=n_samples, sample_every=every, out=out)
    return TrajectoryBatch(airframe=af.name, time=ro.time, states=ro.states, derivatives=ro.derivatives,
                           scenarios=names, controls=ro.controls, params=af.params.as_dict())
