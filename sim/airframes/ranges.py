"""Randomised airframes: every simulated flight of the ``missions`` family draws its own vehicle.

One set of constants per class taught the classifier an envelope, not a kind of
aircraft. Here each of N vehicles gets its own mass, size, inertia, drag, power and
actuator lags, and the autopilot settings a real vehicle of that size would fly with
(tilt and bank limits, acceleration limits, speeds), as per-vehicle arrays (N,) that
the batched dynamics and autopilots broadcast: no Python loop over vehicles.

The ranges and their public sources are in docs/airframes.md; :data:`RANGES` holds
the numbers the tests check. Sizes are drawn log-uniformly and the other quantities
scale with size (inertia ~ m L^2, drag per unit mass ~ m^-1/3, smaller vehicles
are more agile), with a random spread around each scaling law.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np

from .base import Airframe
from .fixedwing import FixedWing, FixedWingParams
from .helicopter import Helicopter, HelicopterParams, torque_coeff_for_trim
from .quadcopter import Quadcopter, QuadcopterParams

G = 9.81
RHO = 1.225
DEG = np.pi / 180.0

# (low, high) of each drawn quantity, per class (units: kg, m/s, deg, deg/s^2, s, -)
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "quadcopter": {
        "mass": (0.25, 25.0), "thrust_weight": (1.5, 4.0), "motor_tau": (0.02, 0.08),
        "tilt_max_deg": (20.0, 45.0), "accel_rp_deg": (460.0, 3400.0), "speed_max": (5.0, 20.0),
        "climb_max": (1.0, 5.0), "drag_per_mass": (0.05, 0.8),
    },
    "helicopter": {
        "mass": (0.8, 15.0), "trim_roll_deg": (1.0, 6.0), "flap_tau": (0.03, 0.12),
        "col2yaw_lag": (0.05, 0.4), "yaw_rate_deg": (180.0, 360.0), "speed_max": (5.0, 30.0),
        "climb_max": (1.0, 5.0), "tilt_max_deg": (20.0, 40.0), "drag_per_mass": (0.04, 0.45),
    },
    "fixed-wing": {
        "mass": (0.5, 15.0), "stall": (7.0, 15.0), "cruise": (12.0, 30.0), "bank_max_deg": (35.0, 55.0),
        "thrust_weight": (0.6, 1.2),
    },
}
FLYING_WING_SHARE = 0.3

# Optional size bands (fractions 0..1 of each class's log-mass range) for the held-out-sizes check:
# "inner" leaves out the smallest and largest sixth, "outer" is only those. None (the default) draws
# the whole range with exactly the random numbers and values it always did.
SIZE_BANDS: dict[str, tuple[tuple[float, float], ...]] = {
    "inner": ((1 / 6, 5 / 6),),
    "outer": ((0.0, 1 / 6), (5 / 6, 1.0)),
}
_SIZE_BAND: ContextVar[str | None] = ContextVar("sim_size_band", default=None)


@contextmanager
def size_band(name: str | None) -> Iterator[None]:
    """Draw masses only from the band ``name`` of :data:`SIZE_BANDS` inside the block (None: all sizes)."""
    if name is not None and name not in SIZE_BANDS:
        raise ValueError(f"unknown size band {name!r}; known: {', '.join(SIZE_BANDS)}")
    token = _SIZE_BAND.set(name)
    try:
        yield
    finally:
        _SIZE_BAND.reset(token)


@dataclass
class DrawnAirframes:
    """N vehicles of one class: the airframe (per-vehicle parameters) and the autopilot settings
    and mission envelope drawn with it, each an (N,) array."""

    frame: Airframe
    limits: dict[str, np.ndarray]

    @property
    def size(self) -> int:
        """How many vehicles."""
        return len(next(iter(self.limits.values())))

    def record(self) -> dict[str, np.ndarray]:
        """Per-flight parameters and limits, for the trajectory batch."""
        n = len(next(iter(self.limits.values())))
        return {**self.frame.params.arrays(n), **{f"ap_{k}": np.asarray(v, float) for k, v in self.limits.items()}}


def _logu(rng: np.random.Generator, lo: float, hi: float, n: int) -> np.ndarray:
    return np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def _mass(rng: np.random.Generator, lo: float, hi: float, n: int) -> np.ndarray:
    """Masses log-uniform over (lo, hi), or over the current size band's part of it (one draw each)."""
    band = _SIZE_BAND.get()
    if band is None:
        return _logu(rng, lo, hi, n)
    parts = np.array(SIZE_BANDS[band])
    widths = parts[:, 1] - parts[:, 0]
    u = rng.uniform(0.0, widths.sum(), n)  # a point on the bands laid end to end
    ends = np.cumsum(widths)
    k = np.minimum(np.searchsorted(ends, u, side="right"), len(parts) - 1)
    frac = parts[k, 0] + u - (ends[k] - widths[k])
    return np.exp(np.log(lo) + frac * (np.log(hi) - np.log(lo)))


def _size(m: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Size fraction 0 (smallest of the class) .. 1 (largest), on a log scale of mass."""
    return np.log(m / lo) / np.log(hi / lo)


def _multirotor(n: int, rng: np.random.Generator) -> DrawnAirframes:
    R = RANGES["quadcopter"]
    m = _mass(rng, *R["mass"], n)
    q = _size(m, *R["mass"])
    u = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    arm = 0.125 * (m / 0.25) ** (1 / 3) * u(0.85, 1.15)
    ixx = u(0.2, 0.35) * m * arm**2
    izz = ixx * u(1.6, 2.0)
    kv_m = np.clip(0.5 * (m / 0.25) ** (-1 / 3) * u(0.6, 1.5), *R["drag_per_mass"])
    tw = u(R["thrust_weight"][0], R["thrust_weight"][1] - 1.5 * q)
    omega_max = 700.0 * (m / 0.25) ** (-0.3) * u(0.85, 1.15)
    kT = tw * m * G / (4.0 * omega_max**2)
    params = QuadcopterParams(m=m, l=arm, kT=kT, kD=kT * arm * u(0.12, 0.2), k_drag_linear=kv_m * m,
                              k_drag_angular=ixx * u(2.0, 6.0), Ixx=ixx, Iyy=ixx * u(0.9, 1.1), Izz=izz,
                              omega_min=0.12 * omega_max, omega_max=omega_max)
    tau = u(0.02 + 0.03 * q, 0.045 + 0.035 * q)
    acc_rp = np.clip(3400.0 * (m / 0.25) ** (-0.434) * u(0.8, 1.25), *R["accel_rp_deg"]) * DEG
    tilt = u(*R["tilt_max_deg"]) * DEG
    k_rate = np.clip(0.8 / tau, 6.0, 20.0)
    limits = _rotor_limits(m, kv_m, tilt, acc_rp, acc_rp * u(0.14, 0.3), k_rate, u(0.8, 3.0), q, rng,
                           speed_hi=np.where(rng.random(n) < 0.15, u(15.0, 20.0), u(5.0, 15.0)))
    limits["motor_tau"] = tau
    return DrawnAirframes(Quadcopter(params), limits)


def _helicopter(n: int, rng: np.random.Generator) -> DrawnAirframes:
    R = RANGES["helicopter"]
    m = _mass(rng, *R["mass"], n)
    q = _size(m, *R["mass"])
    u = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    radius = 0.36 * (m / 0.8) ** 0.38 * u(0.9, 1.1)
    d = 1.15 * radius * u(0.9, 1.1)
    ixx = u(0.07, 0.13) * m * radius**2
    kv_m = np.clip(0.3 * (m / 0.8) ** (-1 / 3) * u(0.6, 1.4), *R["drag_per_mass"])
    trim = u(*R["trim_roll_deg"]) * DEG * rng.choice([-1.0, 1.0], n)  # sign: main rotor direction
    params = HelicopterParams(m=m, l=0.6 * radius * u(0.7, 1.3), d=d, Ixx=ixx, Iyy=ixx * u(1.2, 1.6),
                              Izz=ixx * u(1.4, 2.0), k_drag_linear=kv_m * m, k_drag_angular=ixx * u(1.5, 4.0),
                              torque_coeff=torque_coeff_for_trim(m, G, d, trim), side_force=np.ones(n))
    acc_rp = u(600.0, 2500.0) * DEG * (1.0 - 0.4 * q)
    tilt = u(*R["tilt_max_deg"]) * DEG
    limits = _rotor_limits(m, kv_m, tilt, acc_rp, u(300.0, 1500.0) * DEG, u(8.0, 16.0),
                           u(*R["yaw_rate_deg"]) * DEG / 3.0, q, rng, speed_hi=u(*R["speed_max"]))
    limits.update(trim_roll=trim, flap_tau=u(*R["flap_tau"]), col2yaw=u(0.6, 1.0),
                  col2yaw_lag=u(*R["col2yaw_lag"]))
    return DrawnAirframes(Helicopter(params), limits)


def _rotor_limits(m: np.ndarray, kv_m: np.ndarray, tilt: np.ndarray, acc_rp: np.ndarray, acc_y: np.ndarray,
                  k_rate: np.ndarray, yaw_rate: np.ndarray, q: np.ndarray, rng: np.random.Generator,
                  speed_hi: np.ndarray) -> dict[str, np.ndarray]:
    """Autopilot settings shared by multirotors and helicopters (WPNAV/ATC-like), per vehicle."""
    n = len(m)
    air_max = 0.75 * G * np.tan(tilt) / kv_m  # fastest airspeed the tilt limit can hold against drag
    return {
        "mass": m, "tilt_max": tilt, "accel_rp_max": acc_rp, "accel_y_max": acc_y, "k_rate": k_rate,
        "k_att": np.clip(k_rate / 4.0, 2.5, 5.0), "yaw_rate_max": yaw_rate,
        "speed_max": np.minimum(speed_hi, 0.9 * air_max),
        "climb_max": rng.uniform(1.0, 5.0, n), "descent_max": rng.uniform(1.0, 3.0, n),
        "wp_accel": rng.uniform(1.0, 5.0, n), "jerk_max": rng.uniform(3.0, 10.0, n),
        # mean wind and gusts scaled with size (public wind ratings of camera multirotors: about
        # 10.7 m/s for the 250 g class, 12-15 m/s for 1-9 kg ones), and never more than 0.6 of
        # the airspeed the vehicle can hold its position against
        "wind_max": np.minimum(5.0 + 7.0 * q, 0.6 * air_max), "gust_max": 0.6 + 0.6 * q,
    }


def _fixed_wing(n: int, rng: np.random.Generator) -> DrawnAirframes:
    R = RANGES["fixed-wing"]
    m = _mass(rng, *R["mass"], n)
    q = _size(m, *R["mass"])
    u = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    wing = rng.random(n) < FLYING_WING_SHARE  # flying wing (elevons, no tail) else conventional
    stall = u(7.0, 11.0) + 4.0 * q
    cl_max = np.where(wing, 0.9, 1.1)
    S = 2.0 * m * G / (RHO * cl_max * stall**2)
    ar = np.where(wing, u(3.5, 7.0), u(6.0, 12.0))
    b = np.sqrt(ar * S)
    c = S / b
    ixx = u(0.01, 0.018) * m * b**2
    iyy = np.where(wing, u(0.004, 0.01), u(0.012, 0.025)) * m * b**2
    cruise_lo = np.maximum(1.3 * stall, R["cruise"][0])
    cruise_hi = np.clip(cruise_lo * u(1.5, 2.1), R["cruise"][0] + 2.0, R["cruise"][1])
    tw = u(*R["thrust_weight"])
    diameter = 0.25 * m ** (1 / 3) * u(0.8, 1.2)
    ct = 0.1
    omega = np.sqrt(tw * m * G * 4.0 * np.pi**2 / (RHO * diameter**4 * ct))
    w = lambda a, b_: np.where(wing, a, b_)  # noqa: E731  (flying wing value, conventional value)
    params = FixedWingParams(
        m=m, Ixx=ixx, Iyy=iyy, Izz=(ixx + iyy) * u(0.9, 1.1), Ixz=u(0.0, 0.3) * ixx, S=S, b=b, c=c,
        CD0=u(0.02, 0.045), CL0=w(u(0.0, 0.1), u(0.05, 0.3)), CL_alpha=2 * np.pi * ar / (ar + 2) * u(0.9, 1.05),
        Cm_alpha=w(u(-0.5, -0.25), u(-1.2, -0.5)), CY_beta=u(-0.2, -0.05), Cl_beta=u(-0.15, -0.05),
        Cn_beta=w(u(0.03, 0.06), u(0.06, 0.14)), Cm_q=w(u(-1.0, -0.5), u(-3.0, -1.5)), Cl_p=u(-0.6, -0.4),
        CL_de=w(u(0.2, 0.35), u(0.35, 0.65)), Cm_de=w(u(-0.6, -0.3), u(-1.4, -0.7)),
        CY_dr=w(0.0 * m, u(0.06, 0.14)), Cl_da=w(u(0.25, 0.45), u(0.2, 0.4)),
        Cn_dr=w(u(-0.04, -0.025), u(-0.14, -0.07)),
        prop_rpm_max=omega * 60.0 / (2 * np.pi), prop_diameter=diameter, Ct=ct,
        trim_airspeed=0.5 * (cruise_lo + cruise_hi), trim_throttle=0.5 + 0.0 * m,
    )
    limits = {"mass": m, "flying_wing": wing.astype(float), "stall": stall, "cruise_lo": cruise_lo,
              "cruise_hi": cruise_hi, "bank_max": u(*R["bank_max_deg"]) * DEG,
              "wind_max": np.minimum(0.5 * cruise_lo, 10.0), "gust_max": 0.6 + 0.4 * q}  # half the slowest cruise
    return DrawnAirframes(FixedWing(params), limits)


_DRAW = {"quadcopter": _multirotor, "helicopter": _helicopter, "fixed-wing": _fixed_wing}


def draw_airframes(name: str, n: int, rng: np.random.Generator) -> DrawnAirframes:
    """N randomised vehicles of class ``name``, deterministic for a given ``rng`` state."""
    try:
        return _DRAW[name](n, rng)
    except KeyError:
        raise ValueError(f"no randomised airframes for {name!r}; known: {', '.join(_DRAW)}") from None
