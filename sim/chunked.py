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

How the set-up is reached: the scenario modules do set-up and integration in
one function, so :func:`start_flights` runs it with the recorded integration
call replaced by a one-sample rollout whose arguments (airframe, start state,
autopilot, wind, ground hook) it keeps. The replacement lives only for that
call, on the calling thread; any other rollout (the warm-up) runs unchanged.
A ``setup``/``fly`` split of ``sim.scenarios.missions.fly_missions`` would
make this unnecessary.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from . import integrate
from .airframes.base import Airframe
from .wind import WindField

_CAPTURE_LOCK = threading.Lock()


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
                 autopilot: Any = None, scenarios: list[str] | None = None) -> None:
        self.airframe, self.dt, self.every = airframe, dt, every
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


@contextmanager
def _capturing(n_samples: int) -> Iterator[list[ChunkedFlights]]:
    """Replace the scenarios' recorded rollout (the call asking for ``n_samples``) by a one-sample one
    and keep what it was given as :class:`ChunkedFlights`; other calls (the warm-up) run as they are."""
    import sim.scenarios.missions as missions
    import sim.scenarios.paper as paper

    me = threading.get_ident()
    caught: list[ChunkedFlights] = []
    real_rollout, real_resolved = missions.rollout, paper.rollout_resolved

    def wanted(n: int) -> bool:
        return threading.get_ident() == me and n == n_samples and not caught

    def rollout(airframe, x0, controller, dt=0.01, n_samples=1000, sample_every=1, wind=None, out=None,
                ground=None):
        if not wanted(n_samples) or not callable(controller):
            return real_rollout(airframe, x0, controller, dt=dt, n_samples=n_samples, sample_every=sample_every,
                                wind=wind, out=out, ground=ground)
        # the first sample goes through the scenario's own controller (its bookkeeping wants one entry);
        # later ones through the autopilot it wraps (the bookkeeping only observes, and grows per sample)
        memo_c = _Memo(controller, dt)
        memo_g = _Memo(ground, dt, copy=True) if ground is not None else None
        first = real_rollout(airframe, x0, _on_clock(memo_c, 0, dt), dt=dt, n_samples=1, sample_every=sample_every,
                             wind=wind, ground=_on_clock(memo_g, 0, dt))
        autopilot = getattr(controller, "ap", controller)
        memo_c.func = autopilot
        if hasattr(autopilot, "nav_error"):  # the estimator's wander is a record too
            autopilot.nav_error = _looped(autopilot.nav_error)
        caught.append(ChunkedFlights(airframe, first.states[:, 0], memo_c, dt, sample_every, _looped(wind), memo_g,
                                     autopilot=autopilot))
        return first

    def rollout_resolved(airframe, x0, control, dt=0.01, n_samples=1000, sample_every=1, **kw):
        if not wanted(n_samples) or kw.get("out") is not None:
            return real_resolved(airframe, x0, control, dt=dt, n_samples=n_samples, sample_every=sample_every, **kw)
        control = np.broadcast_to(np.asarray(control, float), (np.atleast_2d(x0).shape[0], airframe.n_controls))
        first = real_resolved(airframe, x0, control, dt=dt, n_samples=1, sample_every=sample_every)
        caught.append(ChunkedFlights(airframe, first.states[:, 0], np.array(control), dt, sample_every,
                                     resolved=True))
        return first

    with _CAPTURE_LOCK:
        missions.rollout, paper.rollout_resolved = rollout, rollout_resolved
        try:
            yield caught
        finally:
            missions.rollout, paper.rollout_resolved = real_rollout, real_resolved


def start_flights(family: str, airframe: str, n: int, seconds: float, rate: float, rng: np.random.Generator,
                  start: str = "random", wind: str | None = None) -> ChunkedFlights:
    """What ``generate_batch(family, airframe, n, seconds, rate, rng, start=, wind=)`` would fly, set up
    (same draws from ``rng``) but not yet integrated past its first sample."""
    from .scenarios import generate_batch

    n_samples = max(int(round(seconds * rate)), 1)
    if n_samples < 3:
        raise ValueError("a chunked flight needs seconds * rate >= 3 (the warm-up asks for 2 samples)")
    with _capturing(n_samples) as caught:
        batch = generate_batch(family, airframe, n, seconds, rate, rng, start=start, wind=wind)
    if len(caught) != 1:
        raise RuntimeError(f"the {family} family's set-up could not be separated from its integration")
    flights = caught[0]
    flights.scenarios = list(batch.scenarios)
    return flights
