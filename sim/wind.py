"""Wind for simulated flights: a constant mean wind per vehicle plus a smooth gust process.

Gusts are white noise through two cascaded first-order lags (a Dryden-like,
band-limited process, smoother than a single lag), generated once on a coarse
time grid (0.1 s; the first lag updated exactly, the second by its discrete
step) and linearly interpolated, so the integrator can ask for any ``t`` and a
given seed always gives the same wind. The gust level is per vehicle; the
mean wind is horizontal and constant over a flight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class WindField:
    """Wind of N vehicles as a function of time: ``wind(t) -> (N, 3)`` NED m/s.

    ``t_offset`` shifts the clock, so a warm-up rollout and the recorded
    rollout that follows it (each starting at its own t = 0) see one continuous wind.
    """

    mean: np.ndarray  # (N, 3) steady wind, NED m/s (what an autopilot's wind estimate converges to)
    gusts: np.ndarray  # (N, K, 3) gust samples on the grid t = k * grid_dt
    grid_dt: float
    t_offset: float = 0.0

    def __call__(self, t: float) -> np.ndarray:
        s = (t + self.t_offset) / self.grid_dt
        k_max = self.gusts.shape[1] - 1
        s = min(max(s, 0.0), float(k_max))
        k = min(int(s), k_max - 1) if k_max > 0 else 0
        f = s - k
        if k_max == 0:
            return self.mean + self.gusts[:, 0]
        return self.mean + (1.0 - f) * self.gusts[:, k] + f * self.gusts[:, k + 1]

    def scaled(self, factor: float) -> WindField:
        """The same wind, mean and gusts, ``factor`` times as strong (twin flights)."""
        return WindField(self.mean * factor, self.gusts * factor, self.grid_dt, self.t_offset)

    def turned(self, angle: np.ndarray) -> WindField:
        """The same air seen from frames turned by ``angle`` (N,) rad about the vertical: a vector
        (north, east) of vehicle i becomes R(-angle_i) (north, east), so a flight set up in a frame
        turned by ``angle`` feels the wind fixed where it was."""
        c, s = np.cos(angle), np.sin(angle)

        def turn(v: np.ndarray) -> np.ndarray:
            cc, ss = (c, s) if v.ndim == 2 else (c[:, None], s[:, None])
            out = v.copy()
            out[..., 0] = cc * v[..., 0] + ss * v[..., 1]
            out[..., 1] = -ss * v[..., 0] + cc * v[..., 1]
            return out

        return WindField(turn(self.mean), turn(self.gusts), self.grid_dt, self.t_offset)

    def shifted(self, t_offset: float) -> WindField:
        """The same wind seen from a clock that starts ``t_offset`` seconds later."""
        return WindField(self.mean, self.gusts, self.grid_dt, self.t_offset + t_offset)


def calm(n: int, seconds: float) -> WindField:
    """No wind at all (wind=False), with the same interface as a gusty field."""
    return WindField(np.zeros((n, 3)), np.zeros((n, 2, 3)), max(seconds, 1.0))


def random_wind(
    n: int,
    seconds: float,
    rng: np.random.Generator,
    max_mean: float = 6.0,
    gust_sigma: float = 1.0,
    calm_fraction: float = 0.15,
    grid_dt: float = 0.1,
) -> WindField:
    """Seeded wind for N vehicles over ``seconds``.

    Mean: horizontal, uniform direction, speed uniform in [0, max_mean], with
    ``calm_fraction`` of vehicles in still air. Gusts: per-axis standard
    deviation up to ``gust_sigma`` (vertical half of it), correlation time 1-4 s.
    """
    speed = rng.uniform(0.0, max_mean, n)
    speed[rng.random(n) < calm_fraction] = 0.0
    heading = rng.uniform(-np.pi, np.pi, n)
    mean = np.stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(n)], axis=1)

    sigma = rng.uniform(0.3, 1.0, n) * gust_sigma
    sigma[speed == 0.0] *= 0.2  # calm air is also smooth air
    scale = sigma[:, None] * np.array([1.0, 1.0, 0.5])  # (N, 3)
    tau = rng.uniform(1.0, 4.0, n)[:, None]  # (N, 1) correlation time, s

    return WindField(mean, gust_process(n, seconds, rng, scale, tau, grid_dt), grid_dt)


def gust_process(n: int, seconds: float, rng: np.random.Generator, scale: np.ndarray, tau: np.ndarray,
                 grid_dt: float = 0.1) -> np.ndarray:
    """(N, K, 3) samples on the grid t = k * grid_dt of a zero-mean smooth process with per-axis
    standard deviation ``scale`` (N, 3) and correlation time ``tau`` (N, 1) s (two cascaded lags)."""
    burn = int(np.ceil(12.0 / grid_dt))  # settle the second stage into its stationary state
    k_total = int(np.ceil(max(seconds, 0.0) / grid_dt)) + 2
    a = np.exp(-grid_dt / tau)  # exact discrete first-order lag
    b = np.sqrt(1.0 - a * a)
    # Stage 1 is an Ornstein-Uhlenbeck process of unit variance; stage 2 (the same lag
    # applied to stage 1) has variance 1/2, hence the sqrt(2) below.
    x1 = rng.standard_normal((n, 3))
    x2 = x1.copy()
    noise = rng.standard_normal((burn + k_total, n, 3))
    out = np.empty((n, k_total, 3))
    for k in range(burn + k_total):
        x1 = a * x1 + b * noise[k]
        x2 = a * x2 + (1.0 - a) * x1
        if k >= burn:
            out[:, k - burn] = x2
    return out * (np.sqrt(2.0) * scale[:, None, :])


def navigation_error(n: int, seconds: float, rng: np.random.Generator, position_sigma: np.ndarray,
                     velocity_sigma: np.ndarray) -> WindField:
    """Smooth errors of an autopilot's position (m) and velocity (m/s) estimate (GPS/EKF wander)
    as one zero-mean field ``f(t) -> (N, 6)`` (position error, then velocity error; vertical half
    the horizontal). A vehicle holding its estimated position then wanders like a real one in
    LOITER instead of standing perfectly still."""
    parts = []
    for sigma in (position_sigma, velocity_sigma):
        scale = np.asarray(sigma, float)[:, None] * np.array([1.0, 1.0, 0.5])
        tau = rng.uniform(1.0, 5.0, n)[:, None]
        parts.append(gust_process(n, seconds, rng, scale, tau))
    return WindField(np.zeros((n, 6)), np.concatenate(parts, axis=2), 0.1)
