"""What every airframe module provides, so integrators, scenarios and autopilots stay generic."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass

import numpy as np


def col(v: float | np.ndarray) -> float | np.ndarray:
    """A per-vehicle parameter as a column (N, 1) for (N, k) arrays; a plain float stays a float."""
    return v[:, None] if isinstance(v, np.ndarray) and v.ndim == 1 else v


@dataclass(frozen=True)
class AirframeParams:
    """Base for an airframe's physical parameters, saved into datasets as JSON.

    Fields are plain floats (one airframe for the whole batch, e.g. the paper's) or
    per-vehicle arrays (N,) (randomised airframes, :mod:`sim.airframes.ranges`): the
    batched dynamics broadcast either.
    """

    @property
    def per_vehicle(self) -> bool:
        return any(isinstance(v, np.ndarray) and v.ndim > 0 for v in asdict(self).values())

    def as_dict(self) -> dict[str, float]:
        """Plain floats; per-vehicle fields are summarised as NAME_min / NAME_max (JSON-safe)."""
        out: dict[str, float] = {}
        for k, v in asdict(self).items():
            if isinstance(v, np.ndarray) and v.ndim > 0:
                out[f"{k}_min"], out[f"{k}_max"] = float(v.min()), float(v.max())
            else:
                out[k] = float(v)
        return out

    def arrays(self, n: int) -> dict[str, np.ndarray]:
        """Every field as an (n,) array (the per-flight record of a batch)."""
        return {k: np.broadcast_to(np.asarray(v, float), (n,)).copy() for k, v in asdict(self).items()}


class Airframe(ABC):
    """One airframe kind: batched dynamics in the canonical NED/FRD 12-state.

    ``derivative(state, control)`` takes ``state`` shaped (N, 12) and ``control``
    shaped (N, n_controls) and returns d(state)/dt shaped (N, 12). Controls are
    the airframe's own actuators (motor speeds, thrusts and cyclic angles, or
    throttle and surfaces); ``control_names`` says which.
    """

    name: str
    mav_type: int
    control_names: tuple[str, ...]
    params: AirframeParams

    @property
    def n_controls(self) -> int:
        return len(self.control_names)

    @abstractmethod
    def rows_derivative(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """d(state)/dt in row layout: x (12, N), u (nc, N), wind (3, N) or None -> (12, N)."""

    def derivative(self, state: np.ndarray, control: np.ndarray, wind: np.ndarray | None = None) -> np.ndarray:
        """d(state)/dt for a batch; ``wind`` (N, 3) NED m/s affects air-relative forces only."""
        state = np.atleast_2d(np.asarray(state, dtype=float))
        control = np.atleast_2d(np.asarray(control, dtype=float))
        w = None if wind is None else np.atleast_2d(np.asarray(wind, dtype=float)).T
        return np.ascontiguousarray(self.rows_derivative(state.T, control.T, w).T)

    @abstractmethod
    def clip_control(self, control: np.ndarray) -> np.ndarray:
        """Actuator limits (motor speed range, surface deflection range, throttle 0..1)."""

    @abstractmethod
    def trim_control(self, n: int) -> np.ndarray:
        """Control that holds the reference condition: hover for rotorcraft, trim cruise for fixed-wing."""
