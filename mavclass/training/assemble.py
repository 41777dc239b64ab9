"""The training data of a plan: simulated flights (both paths), datasets and labelled logs, seeded.

Seeds: family k of a run with seed s is simulated with seed ``s * 1000 + k``
and its telemetry (rates, jitter, loss) drawn with ``s * 1000 + k + 500``, so
one seed fixes the whole data set and no two families share a stream.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mavclass.model.modelfile import ModelBundle
from mavclass.training.plan import DataPlan
from mavclass.training.sources import LabelledWindows

ANALYTIC_DEFAULT_SIM_RATE = 100.0
TELEMETRY_SIM_RATE = 100.0  # the telemetry path always simulates at 100 Hz and resamples
DEFAULT_GRID_RATE = 25.0


@dataclass
class TrainingData:
    """Labelled windows ready to train on, what they are (for the model file) and how long they took."""

    windows: LabelledWindows
    info: dict
    seconds: float

    def counts(self) -> dict[str, int]:
        """Windows per class."""
        lw = self.windows
        return {name: int(np.sum(lw.labels == i)) for i, name in enumerate(lw.class_names)}


def family_seed(seed: int, k: int) -> int:
    """The simulation seed of the k-th family of a run seeded ``seed``."""
    return seed * 1000 + k


def assemble(data: DataPlan, seed: int, init: ModelBundle | None = None) -> TrainingData:
    """Simulate and read everything ``data`` names; raises ValueError / RuntimeError / OSError on bad input."""
    from mavclass.training.sources import (
        TelemetrySettings,
        analytic_windows,
        dataset_windows,
        simulate,
        telemetry_windows,
    )

    t0 = time.perf_counter()
    families = data.resolved_families()
    derivatives = data.resolved_derivatives()
    wind = data.wind
    parts: list[LabelledWindows] = []
    for k, fam in enumerate(families):
        air = wind if fam == "missions" else None
        fseed = family_seed(seed, k)
        if derivatives == "analytic":
            secs = data.seconds or data.window
            batches = simulate(fam, data.per_class, secs, data.sim_rate, fseed, wind=air, sizes=data.airframe_sizes)
            parts.append(analytic_windows(batches, [b.airframe for b in batches], data.window,
                                          {"family": fam, "rate": data.sim_rate}))
        else:
            secs = data.seconds or data.window + 2.0
            batches = simulate(fam, data.per_class, secs, TELEMETRY_SIM_RATE, fseed, wind=air,
                               sizes=data.airframe_sizes)
            settings = TelemetrySettings(window_seconds=data.window, grid_rate=data.grid_rate or DEFAULT_GRID_RATE,
                                         rates=data.telemetry_rates, loss=data.loss, world=data.telemetry_world)
            parts.append(telemetry_windows(batches, [b.airframe for b in batches], settings,
                                           np.random.default_rng(fseed + 500), {"family": fam}))
    for path in data.datasets:
        parts.append(dataset_windows(path, data.window))
    if data.logs or data.manifest:
        from mavclass.training.logs import labelled_log_windows

        grid = data.grid_rate or (parts[0].windows.rate if parts else (init.rate if init else DEFAULT_GRID_RATE))
        parts.append(labelled_log_windows(list(data.logs), data.manifest, data.window, grid,
                                          init.class_names if init else None))
    rates = {p.windows.rate for p in parts}
    if len(rates) > 1:
        raise ValueError(f"all data must share one window rate, got {sorted(rates)} Hz "
                         "(set sim_rate / grid_rate in the recipe)")
    lw = LabelledWindows.concat(parts) if len(parts) > 1 else parts[0]
    info = {"families": list(families), "per_class": data.per_class, "derivatives": derivatives, "seed": seed,
            "wind": wind, **({"airframe_sizes": data.airframe_sizes} if data.airframe_sizes else {}),
            **({"telemetry_world": data.telemetry_world} if data.telemetry_world != "default" else {})}
    return TrainingData(lw, info, time.perf_counter() - t0)
