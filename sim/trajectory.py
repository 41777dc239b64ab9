"""A batch of simulated trajectories of one airframe: the simulator's single output type."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TrajectoryBatch:
    """N trajectories of one airframe sampled on a common time grid.

    ``states`` and ``derivatives`` are (N, T, 12) in the canonical state of
    :mod:`sim.state`; ``derivatives`` are the simulator's analytic ones (an
    oracle for tests and the paper protocol, never a run-time input).
    """

    airframe: str
    time: np.ndarray  # (T,) seconds from the start
    states: np.ndarray  # (N, T, 12)
    derivatives: np.ndarray  # (N, T, 12)
    scenarios: list[str]  # (N,) scenario or mission name of each trajectory
    controls: np.ndarray | None = None  # (N, T, n_controls) actuator commands, if kept
    params: dict[str, float] = field(default_factory=dict)
    # per-flight airframe parameters and autopilot limits (N,) of randomised airframes, else None
    airframe_params: dict[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        n, t, k = self.states.shape
        if k != 12 or self.derivatives.shape != self.states.shape or self.time.shape != (t,):
            raise ValueError("inconsistent trajectory batch shapes")
        if len(self.scenarios) != n:
            raise ValueError("one scenario name per trajectory is required")

    def __len__(self) -> int:
        return self.states.shape[0]
