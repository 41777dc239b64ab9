"""Labelled windows for training and evaluation, from the simulator (two paths) or from logs.

- analytic (the paper protocol): the simulator's states and analytic
  derivatives on its own grid, one window per trajectory (its first
  ``window_seconds``);
- estimated (the telemetry path): trajectories become telemetry as MAVLink
  would carry it (rates, jitter, float32, loss) and go through the same window
  builder and derivative estimator as live data
  (:func:`mavclass.telemetry.fastpath.windows_from_batch`).

Windows keep the index of the trajectory they came from (``groups``), so
splits are made by trajectory, never by window.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavclass.telemetry.state import POSITION, VELOCITY
from mavclass.telemetry.windowbatch import WindowBatch


@dataclass
class LabelledWindows:
    """Windows with their true class index and source trajectory id."""

    windows: WindowBatch
    labels: np.ndarray  # (W,) class index
    groups: np.ndarray  # (W,) trajectory id
    class_names: list[str]
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.windows)

    def subset(self, idx: np.ndarray) -> LabelledWindows:
        idx = np.arange(len(self))[idx]
        return LabelledWindows(self.windows.subset(idx), self.labels[idx], self.groups[idx], self.class_names, self.info)

    @staticmethod
    def concat(parts: list[LabelledWindows]) -> LabelledWindows:
        offset = 0
        groups = []
        for p in parts:  # each part numbers its flights from 0; keep them apart
            groups.append(p.groups + offset)
            offset += int(p.groups.max()) + 1 if len(p) else 0
        return LabelledWindows(
            WindowBatch.concat([p.windows for p in parts]),
            np.concatenate([p.labels for p in parts]),
            np.concatenate(groups),
            parts[0].class_names,
            {"parts": [p.info for p in parts]},
        )


def default_class_names() -> list[str]:
    """The simulator's classes in the paper's order (only used when making new data)."""
    from sim.airframes import CLASS_NAMES

    return list(CLASS_NAMES)


def simulate(family: str, per_class: int, seconds: float, rate: float, seed: int,
             class_names: list[str] | None = None, wind: str | None = None, start: str = "random",
             sizes: str | None = None):
    """Trajectory batches, one per class, seeded (a list of sim.trajectory.TrajectoryBatch).

    ``wind``: "gusty" or "calm" for missions (None: the family's default, see sim.scenarios.WINDS);
    ``start``: "random" or "beginning" (missions from the ground, as logs run); ``sizes``: None (every
    size) or a band of each class's mass range, "inner" or "outer" (sim.airframes.ranges.SIZE_BANDS;
    randomised airframes only, so the missions family)."""
    from sim.airframes.ranges import size_band
    from sim.scenarios import generate_batch

    names = class_names or default_class_names()
    rng = np.random.default_rng(seed)
    with size_band(sizes):
        return [generate_batch(family, name, per_class, seconds, rate, rng, wind=wind, start=start) for name in names]


def analytic_windows(batches: list, class_names: list[str], window_seconds: float | None = None,
                     info: dict | None = None) -> LabelledWindows:
    """The paper protocol: each trajectory's first ``window_seconds`` with analytic derivatives."""
    states, derivs, labels, source = [], [], [], []
    rate = None
    for c, b in enumerate(batches):
        source += [f"sim:{b.airframe}:{i}:{name}" for i, name in enumerate(b.scenarios)]  # as the fast path names them
        r = round(1.0 / float(np.median(np.diff(b.time))), 6)
        rate = r if rate is None else rate
        if abs(r - rate) > 1e-6 * rate:
            raise ValueError("all batches must share one sample rate")
        n = b.states.shape[1] if window_seconds is None else int(round(window_seconds * r))
        if n > b.states.shape[1]:
            raise ValueError(f"window of {window_seconds} s is longer than the trajectories ({b.states.shape[1] / r:g} s)")
        states.append(b.states[:, :n])
        derivs.append(b.derivatives[:, :n])
        labels.append(np.full(len(b), c))
    labels_a = np.concatenate(labels)
    wb = WindowBatch(np.concatenate(states), np.concatenate(derivs), float(rate), source=source)
    return LabelledWindows(wb, labels_a, np.arange(len(labels_a)), list(class_names), dict(info or {}))


def dataset_windows(path: str, window_seconds: float | None = None) -> LabelledWindows:
    """Analytic windows from a saved simulator dataset (.npz written by ``mavclass dataset``)."""
    from sim.dataset import load_dataset

    ds = load_dataset(path)
    rate = round(1.0 / float(np.median(np.diff(ds.time))), 6)
    n = ds.states.shape[1] if window_seconds is None else int(round(window_seconds * rate))
    wb = WindowBatch(ds.states[:, :n], ds.derivatives[:, :n], rate)
    labels = np.asarray(ds.labels, dtype=int)
    return LabelledWindows(wb, labels, np.arange(len(labels)), list(ds.class_names),
                           {"dataset": str(path), "seed": getattr(ds, "seed", None)})


@dataclass(frozen=True)
class TelemetrySettings:
    """How simulated flights become telemetry windows (the field conditions to train or test on)."""

    window_seconds: float = 10.0
    grid_rate: float = 25.0  # Hz of the window grid (the classifier's rate)
    rates: tuple[float, float] = (4.0, 50.0)  # telemetry message rate range, Hz (log-uniform draw)
    loss: tuple[float, float] = (0.0, 0.3)  # packet loss fraction range
    groups: int = 4  # rate/loss draws per class (each is one fast-path call)
    hop: float | None = None  # seconds between window starts (None: back to back)
    world: str = "default"  # telemetry world (sim.mavlink.autopilot_world.TELEMETRY_WORLDS); autopilot: own rates

    def as_dict(self) -> dict:
        out = {"window_seconds": self.window_seconds, "grid_rate": self.grid_rate, "rates": list(self.rates),
               "loss": list(self.loss), "groups": self.groups, "hop": self.hop}
        return out if self.world == "default" else dict(out, world=self.world)


def _take(batch, idx: np.ndarray):
    from sim.trajectory import TrajectoryBatch

    return TrajectoryBatch(batch.airframe, batch.time, batch.states[idx], batch.derivatives[idx],
                           [batch.scenarios[i] for i in idx], None, dict(batch.params))


def window_groups(wb: WindowBatch, n_traj: int, offset: int) -> np.ndarray:
    """Trajectory id per window from the fast path's ``source`` (``sim:<airframe>:<index>:<scenario>``)."""
    ids = []
    for s in wb.source:
        parts = str(s).split(":")
        ids.append(int(parts[2]) if len(parts) > 2 and parts[2].isdigit() else -1)
    if len(ids) != len(wb) or min(ids, default=0) < 0:
        raise ValueError("fast-path windows carry no trajectory index in their source; cannot split by trajectory")
    return np.asarray(ids) + offset


def telemetry_windows(batches: list, class_names: list[str], settings: TelemetrySettings,
                      rng: np.random.Generator, info: dict | None = None) -> LabelledWindows:
    """The telemetry path: each class's flights split into ``settings.groups`` rate/loss draws."""
    from mavclass.telemetry.fastpath import windows_from_batch

    parts = []
    offset = 0
    draws = []
    for c, b in enumerate(batches):
        chunks = np.array_split(np.arange(len(b)), max(1, min(settings.groups, len(b))))
        for idx in chunks:
            if not len(idx):
                continue
            lo, hi = settings.rates
            tel_rate = float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) if hi > lo else float(lo)
            loss = float(rng.uniform(*settings.loss)) if settings.loss[1] > settings.loss[0] else float(settings.loss[0])
            sub = _take(b, idx)
            wb = windows_from_batch(sub, position_rate=tel_rate, attitude_rate=tel_rate, loss=loss,
                                    seconds=settings.window_seconds, rate=settings.grid_rate, rng=rng,
                                    hop=settings.hop, telemetry_world=settings.world)
            if len(wb):
                parts.append(LabelledWindows(wb, np.full(len(wb), c), window_groups(wb, len(idx), 0), list(class_names)))
            draws.append({"class": class_names[c], "n": int(len(idx)), "loss": round(loss, 3), "windows": int(len(wb)),
                          **({"rate": round(tel_rate, 2)} if settings.world == "default" else {"world": settings.world})})
            offset += len(idx)
    if not parts:
        raise ValueError("the telemetry path produced no windows (flights shorter than one window?)")
    out = LabelledWindows.concat(parts)
    out.info = dict(info or {}, telemetry=settings.as_dict(), draws=draws)
    return out


def split_by_group(lw: LabelledWindows, fractions: tuple[float, float, float], rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window indices of train/val/test, split by trajectory and stratified by class."""
    groups = np.unique(lw.groups)
    first = {g: i for i, g in reversed(list(enumerate(lw.groups)))}
    g_labels = np.array([lw.labels[first[g]] for g in groups])
    parts: list[list[np.ndarray]] = [[], [], []]
    for c in np.unique(g_labels):
        gs = rng.permutation(groups[g_labels == c])
        n_tr = int(round(fractions[0] * len(gs)))
        n_va = int(round(fractions[1] * len(gs)))
        parts[0].append(gs[:n_tr])
        parts[1].append(gs[n_tr : n_tr + n_va])
        parts[2].append(gs[n_tr + n_va :])
    out = []
    for p in parts:
        sel = np.concatenate(p) if p else np.zeros(0)
        out.append(np.flatnonzero(np.isin(lw.groups, sel)))
    return tuple(out)  # type: ignore[return-value]


EVAL_SEED_OFFSET = 7_777_777  # evaluation flights use seed + this, never a training seed derivation


def evaluation_windows(family: str, per_class: int, seed: int, derivatives: str, window_seconds: float,
                 class_names: list[str], sim_rate: float = 100.0, grid_rate: float = 25.0,
                 telemetry_rate: float = 25.0, loss: float = 0.0, flight_seconds: float | None = None,
                 batches: list | None = None, wind: str | None = None, sizes: str | None = None,
                 telemetry_world: str = "default") -> LabelledWindows:
    """Fresh labelled windows for evaluation (one window per flight on the analytic path).

    ``batches`` reuses already simulated flights (sweeps); otherwise they are
    simulated with seed ``seed + EVAL_SEED_OFFSET``. ``telemetry_world`` (telemetry path):
    "default" or "autopilot" (:mod:`sim.mavlink.autopilot_world`, which draws its own rates).
    """
    data_seed = seed + EVAL_SEED_OFFSET
    info = {"family": family, "per_class": per_class, "seed": seed, "data_seed": data_seed, "derivatives": derivatives}
    if derivatives == "analytic":
        secs = flight_seconds or window_seconds
        batches = batches or simulate(family, per_class, secs, sim_rate, data_seed, class_names, wind, sizes=sizes)
        return analytic_windows(batches, class_names, window_seconds, dict(info, rate=sim_rate))
    secs = flight_seconds or window_seconds + 2.0
    batches = batches or simulate(family, per_class, secs, 100.0, data_seed, class_names, wind, sizes=sizes)
    settings = TelemetrySettings(window_seconds=window_seconds, grid_rate=grid_rate,
                                 rates=(telemetry_rate, telemetry_rate), loss=(loss, loss), groups=1,
                                 world=telemetry_world)
    lw = telemetry_windows(batches, class_names, settings, np.random.default_rng(data_seed + 1), info)
    # one window per flight keeps the support equal to the flights (the first window of each)
    _, first = np.unique(lw.groups, return_index=True)
    return lw.subset(np.sort(first))


def moved_flights(batches: list, shift: np.ndarray, yaw: np.ndarray | float) -> list:
    """The same flights translated by ``shift`` (NED m) and turned by ``yaw`` (rad, one per flight or one)."""
    from sim.trajectory import TrajectoryBatch

    out = []
    for b in batches:
        n = len(b)
        ang = np.broadcast_to(np.asarray(yaw, dtype=float), (n,))
        c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]

        def rot(v: np.ndarray, c=c, s=s) -> np.ndarray:
            r = v.copy()
            r[..., 0] = c * v[..., 0] - s * v[..., 1]
            r[..., 1] = s * v[..., 0] + c * v[..., 1]
            return r

        st, de = b.states.copy(), b.derivatives.copy()
        st[..., POSITION] = rot(b.states[..., POSITION]) + np.asarray(shift, dtype=float)
        st[..., VELOCITY] = rot(b.states[..., VELOCITY])
        st[..., 8] = b.states[..., 8] + ang[:, None]
        de[..., POSITION] = rot(b.derivatives[..., POSITION])
        de[..., VELOCITY] = rot(b.derivatives[..., VELOCITY])
        out.append(TrajectoryBatch(b.airframe, b.time, st, de, list(b.scenarios), None, dict(b.params)))
    return out
