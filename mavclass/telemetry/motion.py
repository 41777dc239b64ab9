"""How much motion a window carries, judged from the data alone (never from the model).

A vehicle parked or hovering perfectly still produces the same telemetry
whatever it is, so no classifier can tell it apart; such windows must be
reported ``ambiguous``. The score is the largest of speed, angular rate,
acceleration and angular acceleration over the window, each divided by a
small reference scale: a score below 1 means the window is static.
"""

from __future__ import annotations

import warnings

import numpy as np

from mavclass.telemetry.state import RATES, VELOCITY

# Reference scales: well above float32 / millisecond quantisation noise of
# MAVLink telemetry, well below any real manoeuvre.
SPEED_SCALE = 0.05  # m/s
RATE_SCALE = 0.01  # rad/s
ACCEL_SCALE = 0.05  # m/s^2
ANG_ACCEL_SCALE = 0.05  # rad/s^2
STATIC_THRESHOLD = 1.0


def motion_score(states: np.ndarray, derivatives: np.ndarray) -> np.ndarray:
    """Score for windows shaped (..., T, 12): the max over time of the scaled motion magnitudes."""
    states = np.asarray(states, dtype=np.float64)
    derivatives = np.asarray(derivatives, dtype=np.float64)
    speed = np.linalg.norm(states[..., VELOCITY], axis=-1) / SPEED_SCALE
    rate = np.linalg.norm(states[..., RATES], axis=-1) / RATE_SCALE
    accel = np.linalg.norm(derivatives[..., VELOCITY], axis=-1) / ACCEL_SCALE
    ang_accel = np.linalg.norm(derivatives[..., RATES], axis=-1) / ANG_ACCEL_SCALE
    per_step = np.maximum.reduce([speed, rate, accel, ang_accel])
    return np.nanmax(per_step, axis=-1)


def is_informative(states: np.ndarray, derivatives: np.ndarray) -> np.ndarray:
    """True where a window carries motion a classifier can judge."""
    return motion_score(states, derivatives) >= STATIC_THRESHOLD


# Horizontal manoeuvre: in closed-loop flight the autopilot's thrust and rate loops hide every
# rotorcraft difference but the horizontal drag slope (k_v/m), and an unknown wind absorbs a
# constant horizontal velocity; what is left to tell a quadcopter from a helicopter is how much the
# horizontal velocity varies over the window (scripts/identifiability.py). 0.5 m/s was picked on
# evaluation seed 11 (never a reported seed) as the spread above which the shipped model is
# >= 98% right on gusty missions.
MANOEUVRE_SPREAD = 0.5  # m/s


def horizontal_spread(states: np.ndarray) -> np.ndarray:
    """Spread of the horizontal ground velocity over windows (..., T, 12): sqrt(var vn + var ve), m/s."""
    v = np.asarray(states, dtype=np.float64)[..., 3:5]
    return np.sqrt(np.nanvar(v[..., 0], axis=-1) + np.nanvar(v[..., 1], axis=-1))


# Horizontally still: a window whose horizontal ground speed never exceeds this is a take-off,
# climb, descent or landing, or a still hover. In calm air an autopilot-flown quadcopter and
# helicopter fly such windows alike to within the motion floor above
# (scripts/identifiability.py --twins), so they cannot be told apart from the data.
HORIZONTAL_STILL = 0.1  # m/s


def max_horizontal_speed(states: np.ndarray) -> np.ndarray:
    """Largest horizontal ground speed over windows (..., T, 12), m/s."""
    v = np.asarray(states, dtype=np.float64)[..., 3:5]
    with warnings.catch_warnings():  # a window without a finite sample gives NaN, quietly
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(np.hypot(v[..., 0], v[..., 1]), axis=-1)


# Wing-borne flight: a wing lifts at a positive angle of attack, so a fixed-wing's nose sits at or
# above its flight path (cruise +2 to +6 deg; a fast, lightly loaded wing with incidence about -1).
# A single-rotor helicopter or a multirotor at speed flies nose down, its thrust tilted forward
# against the drag (a helicopter about -5 deg at 10 m/s, -10 at 20). PITCH_ABOVE_PATH_FLOOR is
# where no wing can still carry the weight.
# A vehicle resting on its gear (the validity gate's "on the ground", and the bins the trim fit
# leaves out). Height: m above the lowest point seen; a parked vehicle's barometric height drifts
# by a metre or more over minutes (temperature, weather), and a GPS-derived height wanders more;
# 2 m allows for that. A still hover below it is not shown to be airborne.
GROUND_HEIGHT = 2.0  # m
GROUND_SPEED = 1.0  # m/s: horizontal speed of a vehicle carried or taxiing, not flying
GROUND_CLIMB = 0.3  # m/s: vertical speed of a vehicle that is not climbing
# deg: roll and pitch standard deviation of a vehicle resting on its gear (sensor and motor
# vibration only); a vehicle never seen on the ground must also be this quiet to be called so
GROUND_ATTITUDE_SD = 0.3

WING_SPEED = 6.0  # m/s: samples slower than this say nothing of wing-borne flight
PITCH_ABOVE_PATH_FLOOR = -5.0  # deg
PITCH_ABOVE_PATH_CEILING = 25.0  # deg: beyond any wing's stall angle, no level flight on a wing


def pitch_above_path_deg(states: np.ndarray) -> np.ndarray:
    """Mean of pitch minus the flight-path angle (deg) over the samples of windows (..., T, 12) flown
    faster than WING_SPEED; NaN where none is. A proxy of the angle of attack (ground velocities)."""
    s = np.asarray(states, dtype=np.float64)
    vh = np.hypot(s[..., 3], s[..., 4])
    path = np.arctan2(-s[..., 5], vh)
    diff = np.where(vh > WING_SPEED, np.degrees(s[..., 7] - path), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(diff, axis=-1)


# Slow over the ground, a wing still flies at its airspeed (at least WING_SPEED, the wind making up
# the rest), so its air path climbs at most asin(climb / WING_SPEED); its nose sits that plus its
# angle of attack above the horizon, and no wing holds an angle of attack beyond stall (12-16 deg
# for the airfoils of small aircraft; 2 deg more for the attitude estimate's level error). A
# multirotor holding station tail to a strong wind hangs 20-40 deg nose up (ArduPilot SITL, 8-10 m/s).
SLOW_PITCH_CEILING = 18.0  # deg


def slow_nose_up_deg(states: np.ndarray) -> np.ndarray:
    """Mean of pitch minus the steepest air path a wing could climb (deg) over the samples of windows
    (..., T, 12) flown no faster than WING_SPEED over the ground; NaN where none is."""
    s = np.asarray(states, dtype=np.float64)
    vh = np.hypot(s[..., 3], s[..., 4])
    climb = np.clip(-s[..., 5] / WING_SPEED, 0.0, 1.0)
    diff = np.where(vh <= WING_SPEED, np.degrees(s[..., 7] - np.arcsin(climb)), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(diff, axis=-1)


def not_wing_borne(states: np.ndarray) -> list[str]:
    """Why each window (..., W, T, 12) cannot be wing-borne flight ("" when it can, or there is
    nothing to say): a wing flies nose first (a crab in a crosswind stays well under 90 deg, and
    no wind blows a flying plane backwards at WING_SPEED), nose at or above its path, below
    stall; and, flown mostly slower than WING_SPEED, below stall against the steepest air path it
    could climb (SLOW_PITCH_CEILING)."""
    s = np.asarray(states, dtype=np.float64).reshape(-1, *np.shape(states)[-2:])
    nose = pitch_above_path_deg(s)
    slow_nose = slow_nose_up_deg(s)
    vh = np.hypot(s[..., 3], s[..., 4])
    fast = vh > WING_SPEED
    along = np.cos(s[..., 8]) * s[..., 3] + np.sin(s[..., 8]) * s[..., 4]  # ground velocity along the nose
    out = []
    for w in range(len(s)):
        why = ""
        if not fast[w].any():
            pass
        elif np.mean(along[w][fast[w]] < 0.0) > 0.5:
            why = "flies tail first at speed"
        elif nose[w] < PITCH_ABOVE_PATH_FLOOR:
            why = f"flies {-nose[w]:.0f} deg nose down below its flight path"
        elif nose[w] > PITCH_ABOVE_PATH_CEILING:
            why = f"flies {nose[w]:.0f} deg nose up above its flight path (beyond any wing's stall)"
        if not why and np.mean(fast[w]) < 0.5 and slow_nose[w] > SLOW_PITCH_CEILING:
            why = f"hangs {slow_nose[w]:.0f} deg nose up while slow over the ground (beyond any wing's stall)"
        out.append(why)
    return out
