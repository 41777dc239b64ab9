"""Scenario families: what the simulated vehicles do.

- ``paper``: the paper's open-loop manoeuvre sets (:mod:`sim.scenarios.paper`).
- ``missions``: closed-loop autopilot missions (:mod:`sim.scenarios.missions`),
  imported lazily so ``paper`` works on its own.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..trajectory import TrajectoryBatch

# family -> (module, function, one-line description)
FAMILIES: dict[str, tuple[str, str, str]] = {
    "paper": ("sim.scenarios.paper", "paper_batch", "the paper's open-loop manoeuvres (10 s, constant inputs)"),
    "missions": ("sim.scenarios.missions", "mission_batch", "closed-loop autopilot missions with wind"),
}
# The air a family's vehicles fly in: "gusty" (a mean wind and gusts per vehicle, sim.wind) or "calm"
# (still air). The paper's open-loop runs are always calm; missions default to gusty.
WINDS: tuple[str, ...] = ("gusty", "calm")
DEFAULT_WIND: dict[str, str] = {"paper": "calm", "missions": "gusty"}


def family_wind(family: str, wind: str | None) -> str:
    """The wind a family flies in when asked for ``wind`` (None: the family's default); checked."""
    default = DEFAULT_WIND.get(family, "calm")
    if wind is None:
        return default
    if wind not in WINDS:
        raise ValueError(f"wind must be one of {', '.join(WINDS)}, got {wind!r}")
    if wind != default and family != "missions":
        raise ValueError(f"wind={wind!r} needs the missions family (the {family} family always flies in calm air)")
    return wind


def generate_batch(family: str, airframe: str, n: int, seconds: float, rate: float,
                   rng: np.random.Generator, dt: float = 0.01,
                   out: tuple[np.ndarray, np.ndarray] | None = None, start: str = "random",
                   wind: str | None = None) -> TrajectoryBatch:
    """n trajectories of one airframe from one scenario family, seeded by ``rng``.

    ``out``: optional (states, derivatives) arrays (n, T, 12) that receive the result
    (the paper family writes into them directly, others are copied in). ``start``: where
    recordings begin, "random" (the family's default) or "beginning" (missions only: whole
    flights from the mission start, rotorcraft parked on the ground). ``wind``: one of
    :data:`WINDS`, or None for the family's default (:data:`DEFAULT_WIND`)."""
    try:
        module_name, func_name, _ = FAMILIES[family]
    except KeyError:
        raise ValueError(f"unknown scenario family {family!r}; known: {', '.join(FAMILIES)}") from None
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name != module_name:
            raise
        raise RuntimeError(f"scenario family {family!r} is not available yet ({module_name} is missing)") from None
    func = getattr(module, func_name, None)
    if func is None:
        raise RuntimeError(f"scenario family {family!r}: {module_name}.{func_name} is missing")
    if start != "random" and family != "missions":
        raise ValueError(f"start={start!r} needs the missions family (scenario family {family!r} has no mission start)")
    air = family_wind(family, wind)
    if out is not None and family == "paper":
        return func(airframe, n, seconds, rate, rng, dt=dt, out=out)
    options: dict = {} if start == "random" else {"start": start}
    if family == "missions":
        options["wind"] = air == "gusty"
    batch = func(airframe, n, seconds, rate, rng, dt=dt, **options)
    if out is None:
        return batch
    if batch.states.shape != out[0].shape:
        raise ValueError(f"{family} batch shaped {batch.states.shape}, expected {out[0].shape}")
    out[0][...] = batch.states
    out[1][...] = batch.derivatives
    return TrajectoryBatch(airframe=batch.airframe, time=batch.time, states=out[0], derivatives=out[1],
                           scenarios=batch.scenarios, controls=batch.controls, params=batch.params)
