"""Flights integrated a chunk at a time, carrying every vehicle's state from chunk to chunk.

Why: ``generate_batch`` integrates a whole flight before returning, so a
streaming simulator would wait for the end of the flight before it could send
anything. :func:`start_flights` does the same set-up (the very same random
draws: missions, airframes, wind, start points and the warm-up) but stops
before the recorded integration; :meth:`ChunkedFlights.advance` then
integrates the next few seconds on demand.

Same numbers: a chunk is :func:`sim.integrate.rollout` started from the last
sample of the previous chunk, and the controller, the wind and the ground hook
see the absolute time ``step * dt`` of the whole flight (the same floats). The
controller and the ground hook of the sample where two chunks meet are called
once, as in a single rollout (the second call returns the first one's result),
so a mission flight cut into chunks is bit-identical to ``generate_batch``'s
(tested). Past the end of the set-up's wind record (a flight flown longer than
it was set up for) the gusts play backwards and forwards rather than freeze. The paper family's constant-control runs are chunked with
:func:`sim.integrate.rollout_resolved`, which refines a fast-spinning vehicle
per chunk rather than per flight: vehicles that never spin fast are
bit-identical, spinning ones agree to the integrator's accuracy.

How the set-up is reached: :func:`sim.scenarios.missions.setup_missions` and the paper
family's :func:`sim.scenarios.paper.sample_initial` make the draws without the recorded
integration.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from . import integrate
from .airframes.base import Airframe
from .wind import WindField


class _Memo:
    """A controller or ground hook on the absolute step clock; a repeated step returns the last result."""

    def __init__(self, func: Callable[..., np.ndarray], dt: float, copy: bool = False) -> None:
        self.func, self.dt, self.copy = func, dt, copy
        self.step = -1
        self.value: np.ndarray | None = None

    def at(self, step: int, *args: Any) -> np.ndarray:
        if step != self.step or self.value is None:
            out = self.func(step * self.dt, *args)
            self.value = np.array(out, copy=True) if self.copy else out
            self.step = step
        return self.value


class ChunkedFlights:
    """N flights of one airframe advanced on demand; ``state`` is the last sample (N, 12)."""

    def __init__(self, airframe: Airframe, state: np.ndarray, control: Any, dt: float, every: int,
                 wind: Any = None, ground: _Memo | None = None, resolved: bool = False,
                 autopilot: Any = None, scenarios: list[str] | None = None, drawn: Any = None,
                 air: Any = None) -> None:
        self.airframe, self.dt, self.every = airframe, dt, every
        self.drawn = drawn  # the randomised vehicles (sim.airframes.ranges.DrawnAirframes), None: reference ones
        self.air = air  # the missions' whole wind record (sim.wind.WindField), None: none
        self.state = np.array(state, float)
        self.scenarios = list(scenarios or [""] * len(self.state))
        self.autopilot = autopilot
        self.resolved = resolved
        self._control, self._wind, self._ground = control, wind, ground
        self.sample = 0  # index of the last sample

    def time_of(self, sample: np.ndarray | int) -> np.ndarray:
        """Flight time (s) of sample indices, as the whole rollout computes it."""
        return np.asarray(sample) * (self.dt * self.every)

    def advance(self, n_new: int) -> tuple[np.ndarray, np.ndarray]:
        """Integrate ``n_new`` more samples: (time (n_new + 1,), states (N, n_new + 1, 12)), the first
        sample being the previous last one."""
        if n_new < 1:
            raise ValueError("advance needs at least one new sample")
        offset = self.sample * self.every  # absolute integration step of the first sample
        dt = self.dt
        if self.resolved:
            ro = integrate.rollout_resolved(self.airframe, self.state, self._control, dt=dt, n_samples=n_new + 1,
                                            sample_every=self.every)
        else:
            ro = integrate.rollout(self.airframe, self.state, _on_clock(self._control, offset, dt), dt=dt,
                                   n_samples=n_new + 1, sample_every=self.every,
                                   wind=_on_clock(self._wind, offset, dt),
                                   ground=_on_clock(self._ground, offset, dt))
        time = self.time_of(np.arange(self.sample, self.sample + n_new + 1))
        states = np.ascontiguousarray(ro.states)
        self.state = np.array(states[:, -1])
        self.sample += n_new
        return time, states

    def finished(self) -> np.ndarray:
        """(N,) bool: holding at the last point of the mission (landed, or loitering); paper runs never finish."""
        progress = getattr(self.autopilot, "progress", None)
        if progress is None:
            return np.zeros(len(self.state), bool)
        return progress.holding & (progress.leg >= progress.plan.n_legs - 1)

    def parked(self) -> np.ndarray:
        """(N,) bool: standing on the ground (rotorcraft only)."""
        parked = getattr(self.autopilot, "parked", None)
        return np.zeros(len(self.state), bool) if parked is None else np.array(parked, bool)


class _Looped:
    """A wind record (:class:`sim.wind.WindField`) that plays back and forth past its end instead of
    freezing there, so a flight that outlasts its set-up keeps flying in gusty air. Inside the
    record it is the record itself, bit for bit; the reversal points are continuous."""

    def __init__(self, field: WindField) -> None:
        self.field = field
        self.mean = field.mean
        self._k = field.gusts.shape[1] - 1

    def __call__(self, t: float) -> np.ndarray:
        f = self.field
        s = (t + f.t_offset) / f.grid_dt
        if s <= self._k or self._k < 1:
            return f(t)
        r = s % (2 * self._k)
        if r > self._k:
            r = 2 * self._k - r
        return f(r * f.grid_dt - f.t_offset)


def _looped(field: Any) -> Any:
    return _Looped(field) if isinstance(field, WindField) else field


def _on_clock(func: Any, offset: int, dt: float) -> Any:
    """``func`` seen from a rollout that starts at absolute step ``offset``: the time it is given is
    ``(offset + step) * dt``, the very float a whole-flight rollout would pass."""
    if isinstance(func, _Memo):
        memo = func
        return lambda t, *args: memo.at(offset + int(round(t / dt)), *args)
    if callable(func):
        field = func
        return lambda t: field((offset + int(round(t / dt))) * dt)
    return func


def start_flights(family: str, airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                  start: str = "random", wind: str | None = None, dt: float = 0.01,
                  drawn: Any = None, air: Any = None) -> ChunkedFlights:
    """What ``generate_batch(family, airframe, n, seconds, rate, rng, start=, wind=)`` would fly, set up
    (same draws from ``rng``) but not yet integrated past its first sample. ``drawn`` and ``air``: the
    missions' vehicles and their wind record when they exist already (a fleet's next missions are
    flown by the same airframes in the same air)."""
    from .scenarios import FAMILIES, family_wind

    if family not in FAMILIES:
        raise ValueError(f"unknown scenario family {family!r}; known: {', '.join(FAMILIES)}")
    if start != "random" and family != "missions":
        raise ValueError(f"start={start!r} needs the missions family (scenario family {family!r} has no mission start)")
    wind_record, air = air, family_wind(family, wind)
    if family == "paper":
        return _start_paper(airframe, n, seconds, rate, rng, dt)
    return _start_missions(airframe, n, seconds, rate, rng, dt, start, air == "gusty", drawn, wind_record)


def _start_paper(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                 dt: float) -> ChunkedFlights:
    """The paper family's open-loop runs: constant controls, refined per chunk when spinning fast."""
    from .airframes import get_airframe
    from .scenarios.paper import sample_initial, sampling

    frame = get_airframe(airframe)
    _, every = sampling(seconds, rate, dt)
    x0, control, names = sample_initial(frame, n, rng)
    control = np.array(np.broadcast_to(np.asarray(control, float), (len(x0), frame.n_controls)))
    first = integrate.rollout_resolved(frame, x0, control, dt=dt, n_samples=1, sample_every=every)
    return ChunkedFlights(frame, first.states[:, 0], control, dt, every, resolved=True, scenarios=names)


def _start_missions(airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                    dt: float, start: str, wind: bool, drawn: Any = None, air: Any = None) -> ChunkedFlights:
    """Closed-loop missions: the autopilot, wind and ground hook on the whole flight's step clock."""
    from .scenarios.missions import setup_missions

    su = setup_missions(airframe, n, seconds, rate, rng, dt=dt, wind=wind, start=start, drawn=drawn, air=air)
    memo_c = _Memo(su.autopilot, dt)
    memo_g = _Memo(su.ground, dt, copy=True) if su.ground is not None else None
    first = integrate.rollout(su.frame, su.x_start, _on_clock(memo_c, 0, dt), dt=dt, n_samples=1,
                              sample_every=su.every, wind=su.wind, ground=_on_clock(memo_g, 0, dt))
    if hasattr(su.autopilot, "nav_error"):  # the estimator's wander is a record too
        su.autopilot.nav_error = _looped(su.autopilot.nav_error)
    return ChunkedFlights(su.frame, first.states[:, 0], memo_c, dt, su.every, _looped(su.wind), memo_g,
                          autopilot=su.autopilot, scenarios=su.names, drawn=su.drawn,
                          air=su.field if su.wind_on else None)
