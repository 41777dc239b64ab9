"""Batched fixed-step RK4: advances N vehicles of one airframe at once.

Contract (relied on by scenarios, missions and autopilots):

- ``x0`` is (N, 12) canonical NED/FRD state (:mod:`sim.state`).
- ``controller`` is either a constant control array (N, nc) (or (nc,), broadcast)
  or a callable ``controller(t: float, state: ndarray (N, 12)) -> (N, nc)``. The
  callable is evaluated once per integration step, at the step's start time t
  with the state at t, and its output is held over the step (zero-order hold).
  It may keep internal state (integrators of a PID, mission progress): it is
  called exactly once per step, in time order, plus once at the final sample
  time. Every control is passed through ``airframe.clip_control`` before use.
  The state it receives may be a non-contiguous view: copy it to keep it.
- ``wind`` is None, an (N, 3) NED wind in m/s, or a callable ``wind(t) -> (N, 3)``;
  a callable is evaluated once per step at the step's start (held like the
  controls) and wind only affects air-relative forces.
- Output sample k is at time k * dt * sample_every, k = 0 .. n_samples-1 (t = 0
  included: the first sample is x0). ``derivatives[:, k]`` is the analytic
  f(x_k, u_k, wind_k) with the control held from that instant, and
  ``controls[:, k]`` that (clipped) control.
- ``ground``, if given, is a contact hook ``ground(t, state (N, 12)) -> (N,) bool``
  called once per step before the controller (and at the final sample). It may
  write a resting pose into rows of the state it receives (a touchdown); the
  vehicles it returns True for are held: recorded with zero derivatives and not
  integrated over the step (their state stays exactly as it is). Missions use
  it for rotorcraft standing on the ground; None (the default) costs nothing.
- Returned arrays are float64; ``states``, ``derivatives`` and ``controls`` may be
  non-contiguous (transposed) views, which numpy handles transparently.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .airframes.base import Airframe

Controller = np.ndarray | Callable[[float, np.ndarray], np.ndarray]
Wind = np.ndarray | Callable[[float], np.ndarray] | None
Ground = Callable[[float, np.ndarray], np.ndarray] | None


@dataclass
class Rollout:
    """Sampled output of :func:`rollout`."""

    time: np.ndarray  # (T,)
    states: np.ndarray  # (N, T, 12)
    derivatives: np.ndarray  # (N, T, 12)
    controls: np.ndarray  # (N, T, nc)


def _rows_f(airframe: Airframe) -> Callable[[np.ndarray, np.ndarray, np.ndarray | None], np.ndarray]:
    """The airframe's row-layout derivative if it has one, else a wrapper around ``derivative``."""
    f = getattr(airframe, "rows_derivative", None)
    if f is not None:
        return f

    def wrapped(x: np.ndarray, u: np.ndarray, w: np.ndarray | None) -> np.ndarray:
        return airframe.derivative(x.T, u.T, None if w is None else w.T).T

    return wrapped


def rollout(
    airframe: Airframe,
    x0: np.ndarray,
    controller: Controller,
    dt: float = 0.01,
    n_samples: int = 1000,
    sample_every: int = 1,
    wind: Wind = None,
    out: tuple[np.ndarray, np.ndarray] | None = None,
    ground: Ground = None,
) -> Rollout:
    """Integrate N vehicles with classic RK4 at step ``dt``; see the module docstring.

    ``out``, if given, is a pair of float64 arrays (N, n_samples, 12) that receive the
    states and derivatives in place (the returned Rollout then holds them); this
    saves a copy when filling a larger dataset array.
    """
    if dt <= 0 or n_samples < 1 or sample_every < 1:
        raise ValueError("dt must be > 0, n_samples >= 1 and sample_every >= 1")
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    n = x0.shape[0]
    nc = airframe.n_controls
    f = _rows_f(airframe)

    if callable(controller):
        def control_rows(t: float, x: np.ndarray) -> np.ndarray:
            u = np.asarray(controller(t, x.T), dtype=float)
            return np.ascontiguousarray(airframe.clip_control(np.broadcast_to(u, (n, nc))).T)
        u_const = None
    else:
        u_const = np.ascontiguousarray(
            airframe.clip_control(np.broadcast_to(np.asarray(controller, dtype=float), (n, nc))).T)

    if callable(wind):
        def wind_rows(t: float) -> np.ndarray:
            return np.ascontiguousarray(np.broadcast_to(np.asarray(wind(t), dtype=float), (n, 3)).T)
        w_const = None
    else:
        wind_rows = None
        w_const = None if wind is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(wind, dtype=float), (n, 3)).T)

    if out is not None:
        states, derivs = out
        if states.shape != (n, n_samples, 12) or derivs.shape != (n, n_samples, 12):
            raise ValueError("out arrays must be shaped (N, n_samples, 12)")
    else:
        # sample-major row layout (T, 12, N): each recorded sample is one contiguous block
        xs = np.empty((n_samples, 12, n))
        ds = np.empty((n_samples, 12, n))
        states, derivs = xs.transpose(2, 0, 1), ds.transpose(2, 0, 1)
    us = np.empty((n_samples, nc, n))
    x = np.ascontiguousarray(x0.T)
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0
    n_steps = (n_samples - 1) * sample_every
    for step in range(n_steps + 1):
        t = step * dt
        held = None
        if ground is not None:
            held = ground(t, x.T)
            if not held.any():
                held = None
        u = u_const if u_const is not None else control_rows(t, x)
        w = w_const if wind_rows is None else wind_rows(t)
        k1 = f(x, u, w)
        if held is not None:
            k1[:, held] = 0.0
        if step % sample_every == 0:
            k = step // sample_every
            if out is None:
                xs[k] = x
                ds[k] = k1
            else:
                states[:, k, :] = x.T
                derivs[:, k, :] = k1.T
            us[k] = u
        if step == n_steps:
            break
        k2 = f(x + h2 * k1, u, w)
        k3 = f(x + h2 * k2, u, w)
        k4 = f(x + h * k3, u, w)
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= h6
        if held is not None:
            k2[:, held] = 0.0
        x = x + k2
    time = np.arange(n_samples) * (dt * sample_every)
    return Rollout(time=time, states=states, derivatives=derivs, controls=us.transpose(2, 0, 1))


def rollout_resolved(
    airframe: Airframe,
    x0: np.ndarray,
    control: np.ndarray,
    dt: float = 0.01,
    n_samples: int = 1000,
    sample_every: int = 1,
    max_turn_per_step: float = 1.0,
    max_refine: int = 16,
    out: tuple[np.ndarray, np.ndarray] | None = None,
) -> Rollout:
    """:func:`rollout` with constant controls, re-integrating fast-spinning vehicles with finer steps.

    Fixed-step RK4 goes unstable when a body turns by more than ~1 rad per step
    (open-loop helicopter yaw runs reach ~300 rad/s, i.e. 3 rad per 0.01 s step;
    their Euler angles then blow up). Body rates themselves stay accurate at the
    coarse step, so one coarse pass finds the peak rate of each vehicle, and
    those turning more than ``max_turn_per_step`` rad per step are integrated
    again, together, with dt / k (k the smallest power of two, at most
    ``max_refine``, that brings the fastest of them under the limit), sampled on
    the same time grid. The default limit of 1 rad per step keeps RK4 well inside
    its stability region; the attitude error left on 300 rad/s spins is then of
    the order of the reference's own solve_ivp(rtol=1e-3) data. Deterministic:
    the result depends only on the inputs. ``out`` as for :func:`rollout`.
    """
    control = np.broadcast_to(np.asarray(control, dtype=float), (np.atleast_2d(x0).shape[0], airframe.n_controls))
    ro = rollout(airframe, x0, control, dt=dt, n_samples=n_samples, sample_every=sample_every, out=out)
    peak = np.abs(ro.states[:, :, 9:12]).max(axis=(1, 2))
    peak = np.where(np.isfinite(peak), peak, np.inf)
    need = np.ceil(np.log2(np.maximum(peak * dt / max_turn_per_step, 1.0)))
    refine = np.minimum(2.0 ** need, max_refine).astype(int)
    if (refine == 1).all():
        return ro
    # one refined pass at the largest factor needed: per-step cost is dominated by numpy's
    # per-call overhead for small groups, so one group is cheaper than several
    k = int(refine.max())
    idx = np.flatnonzero(refine > 1)
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    fine = rollout(airframe, x0[idx], control[idx], dt=dt / k, n_samples=n_samples,
                   sample_every=sample_every * k)
    # the coarse arrays are rollout's buffers (or ``out``): overwrite those vehicles in place
    ro.states[idx], ro.derivatives[idx], ro.controls[idx] = fine.states, fine.derivatives, fine.controls
    return ro
