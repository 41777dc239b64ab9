"""Simulated training datasets: generation in memory, and one uncompressed ``.npz`` on disk.

Determinism: ``np.random.SeedSequence(seed)`` is spawned into one child per
class of :data:`sim.airframes.CLASS_NAMES` (whether or not that class is
generated), and each class is generated in batches of :data:`CHUNK`
trajectories from its own generator. The same (family, per_class, seconds,
rate, seed, dt) therefore gives the same arrays, and a class's data does not
depend on which other classes are requested.

Parallelism: on request, classes are simulated in forked worker processes
that write straight into shared anonymous memory; the arrays are the same as
a serial run.

Storage: in memory the arrays are float64 (what training uses). Files store
states and derivatives as float32 (half the size, and the precision MAVLink
itself carries), everything else exactly; strings are fixed-width unicode
arrays and airframe parameters a JSON string, so ``np.load(...,
allow_pickle=False)`` reads every field. The zip members carry a fixed
timestamp, so the same dataset gives a byte-identical file. The members are
stored, not deflated: float32 trajectories shrink only by a third under
zlib, and deflating the paper dataset (288 MB) took three times as long as
simulating it; stored, writing costs about as much as copying the bytes.
Files written deflated by earlier versions load the same way.
"""

from __future__ import annotations

import json
import mmap
import multiprocessing
import os
import time as _time
import zipfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .airframes import CLASS_NAMES
from .atomic import atomic_write
from .scenarios import DEFAULT_WIND, FAMILIES, family_wind, generate_batch
from .scenarios.paper import sampling

CHUNK = 1000  # trajectories simulated per batch (part of the determinism contract)
FORMAT_VERSION = 1
FILE_DTYPE = np.float32
FILE_COMPRESSION = zipfile.ZIP_STORED  # see the module docstring: stored members write at disk speed
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_KEYS = ("format_version", "states", "derivatives", "time", "labels", "class_names", "scenarios",
         "params", "seed", "family", "rate", "seconds")


class DatasetError(ValueError):
    """A dataset file that is missing, unreadable or not a mavclass dataset."""


@dataclass
class Dataset:
    """M labelled trajectories on a common time grid (canonical 12-state, analytic derivatives)."""

    states: np.ndarray  # (M, T, 12)
    derivatives: np.ndarray  # (M, T, 12)
    time: np.ndarray  # (T,)
    labels: np.ndarray  # (M,) int, index into class_names
    class_names: tuple[str, ...]
    scenarios: list[str]  # (M,) scenario or mission name of each trajectory
    params: dict[str, dict[str, float]] = field(default_factory=dict)  # class -> airframe parameters
    seed: int = 0
    family: str = "paper"
    rate: float = 100.0
    seconds: float = 10.0
    wind: str = "calm"  # the air the vehicles flew in (sim.scenarios.WINDS)
    generation_seconds: float = 0.0  # wall time of generate_dataset (not saved)

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def counts(self) -> dict[str, int]:
        """Number of trajectories per class name."""
        return {name: int((self.labels == i).sum()) for i, name in enumerate(self.class_names)}


def _check_classes(classes: tuple[str, ...] | list[str] | None) -> tuple[str, ...]:
    if classes is None:
        return CLASS_NAMES
    unknown = [c for c in classes if c not in CLASS_NAMES]
    if unknown or not classes:
        raise ValueError(f"unknown classes {unknown}; known: {', '.join(CLASS_NAMES)}")
    return tuple(c for c in CLASS_NAMES if c in classes)  # canonical order, no duplicates


def _simulate_class(family: str, name: str, per_class: int, seconds: float, rate: float, dt: float,
                    seed: np.random.SeedSequence, states: np.ndarray, derivs: np.ndarray,
                    on_chunk=None, wind: str | None = None) -> tuple[list[str], dict[str, float]]:
    """Fill ``states``/``derivs`` (per_class, T, 12) with one class, in CHUNK-sized batches."""
    rng = np.random.default_rng(seed)
    scenarios: list[str] = []
    params: dict[str, float] = {}
    for done in range(0, per_class, CHUNK):
        n = min(CHUNK, per_class - done)
        rows = slice(done, done + n)
        batch = generate_batch(family, name, n, seconds, rate, rng, dt=dt, out=(states[rows], derivs[rows]),
                               wind=wind)
        scenarios.extend(batch.scenarios)
        params = dict(batch.params)
        if on_chunk is not None:
            on_chunk(n)
    return scenarios, params


# shared anonymous mappings handed to forked workers, by job token (set before the fork)
_SHARED: dict[int, tuple[mmap.mmap, mmap.mmap, tuple[int, int, int]]] = {}


def _worker(token: int, k: int, family: str, name: str, per_class: int, seconds: float, rate: float,
            dt: float, seed: np.random.SeedSequence, wind: str | None = None) -> tuple[list[str], dict[str, float]]:
    """Worker-process entry: simulate class slot ``k`` straight into the shared arrays."""
    mm_s, mm_d, shape = _SHARED[token]
    states = np.frombuffer(mm_s, dtype=np.float64).reshape(shape)
    derivs = np.frombuffer(mm_d, dtype=np.float64).reshape(shape)
    rows = slice(k * per_class, (k + 1) * per_class)
    return _simulate_class(family, name, per_class, seconds, rate, dt, seed, states[rows], derivs[rows], wind=wind)


def _can_fork() -> bool:
    """Forked workers need the fork start method and a non-daemonic parent process."""
    return "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon


def default_workers(n_classes: int) -> int:
    """Worker processes used by default: one per core, at most one per class (1 where fork is unavailable)."""
    return max(1, min(os.cpu_count() or 1, n_classes)) if _can_fork() else 1


def generate_dataset(family: str, per_class: int, seconds: float, rate: float, seed: int,
                     classes: tuple[str, ...] | list[str] | None = None, progress: bool = True,
                     dt: float = 0.01, workers: int = 1, wind: str | None = None) -> Dataset:
    """Simulate ``per_class`` trajectories of each class from one scenario family, in memory.

    ``workers`` > 1 simulates classes in parallel forked processes that write into
    shared memory (like scikit-learn's n_jobs, serial unless asked; the CLI and
    the benchmark use :func:`default_workers`). The arrays are identical to a
    serial run because each class has its own generator. ``wind``: "gusty" or
    "calm" (missions only), None for the family's default.
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown scenario family {family!r}; known: {', '.join(FAMILIES)}")
    if per_class < 1:
        raise ValueError("per_class must be at least 1")
    if seed < 0:
        raise ValueError("seed must be a non-negative integer")
    names = _check_classes(classes)
    air = family_wind(family, wind)
    children = np.random.SeedSequence(seed).spawn(len(CLASS_NAMES))
    seeds = [children[CLASS_NAMES.index(name)] for name in names]
    workers = max(1, min(int(workers), len(names)))
    if workers > 1 and not _can_fork():
        workers = 1
    start = _time.perf_counter()
    m = per_class * len(names)
    n_samples = sampling(seconds, rate, dt)[0]
    shape = (m, n_samples, 12)
    results: list[tuple[list[str], dict[str, float]]] = []
    from tqdm.auto import tqdm

    if workers == 1:
        states, derivs = np.empty(shape), np.empty(shape)
        with tqdm(total=m, unit="traj", desc=f"{family} dataset", disable=not progress) as bar:
            for k, name in enumerate(names):
                rows = slice(k * per_class, (k + 1) * per_class)
                results.append(_simulate_class(family, name, per_class, seconds, rate, dt, seeds[k],
                                               states[rows], derivs[rows], on_chunk=bar.update, wind=air))
    else:
        nbytes = 8 * m * n_samples * 12
        mm_s, mm_d = mmap.mmap(-1, nbytes), mmap.mmap(-1, nbytes)  # anonymous, shared with children
        token = id(mm_s)
        _SHARED[token] = (mm_s, mm_d, shape)
        try:
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                # submit the last classes first: the helicopter (refined spinning runs) is the slowest
                futures = {k: pool.submit(_worker, token, k, family, names[k], per_class, seconds, rate, dt,
                                          seeds[k], air) for k in reversed(range(len(names)))}
                with tqdm(total=m, unit="traj", desc=f"{family} dataset", disable=not progress) as bar:
                    for fut in as_completed(futures.values()):
                        fut.result()
                        bar.update(per_class)
                results = [futures[k].result() for k in range(len(names))]
        finally:
            del _SHARED[token]
        states = np.frombuffer(mm_s, dtype=np.float64).reshape(shape)
        derivs = np.frombuffer(mm_d, dtype=np.float64).reshape(shape)
    scenarios = [s for scen, _ in results for s in scen]
    params = {name: p for name, (_, p) in zip(names, results, strict=True)}
    labels = np.repeat(np.arange(len(names)), per_class)
    return Dataset(states=states, derivatives=derivs, time=np.arange(n_samples) / rate, labels=labels,
                   class_names=names, scenarios=scenarios, params=params, seed=int(seed), family=family,
                   rate=float(rate), seconds=float(seconds), wind=air, generation_seconds=_time.perf_counter() - start)


def _fields(ds: Dataset) -> dict[str, np.ndarray]:
    return {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "states": np.ascontiguousarray(ds.states, dtype=FILE_DTYPE),
        "derivatives": np.ascontiguousarray(ds.derivatives, dtype=FILE_DTYPE),
        "time": np.asarray(ds.time, dtype=np.float64),
        "labels": np.asarray(ds.labels, dtype=np.int64),
        "class_names": np.array(ds.class_names, dtype=str),
        "scenarios": np.array(ds.scenarios, dtype=str) if ds.scenarios else np.zeros(0, dtype="<U1"),
        "params": np.array(json.dumps(ds.params, sort_keys=True)),
        "seed": np.array(ds.seed, dtype=np.int64),
        "family": np.array(ds.family),
        "rate": np.array(ds.rate, dtype=np.float64),
        "seconds": np.array(ds.seconds, dtype=np.float64),
        "wind": np.array(ds.wind),
    }


def save_dataset(ds: Dataset, path: str | Path) -> Path:
    """Write ``ds`` as one .npz of stored (uncompressed) members (no pickled objects, reproducible bytes);
    returns the path."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    # atomic: an interrupted or failing save leaves the previous file (or none), never half a zip
    with atomic_write(path, "wb") as out, \
            zipfile.ZipFile(out, "w", compression=FILE_COMPRESSION, allowZip64=True) as zf:
        for key, arr in _fields(ds).items():
            info = zipfile.ZipInfo(key + ".npy", date_time=_ZIP_TIME)
            info.compress_type = FILE_COMPRESSION
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, arr, allow_pickle=False)
    return path


def load_dataset(path: str | Path) -> Dataset:
    """Read a file written by :func:`save_dataset` (float32 states/derivatives, as stored)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"dataset file not found: {path}")
    if not zipfile.is_zipfile(path):  # np.load would guess a pickle and talk about allow_pickle
        raise DatasetError(f"{path} is not a mavclass dataset (an .npz file written by `mavclass dataset`)")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise DatasetError(f"{path} is not a mavclass dataset (missing {', '.join(missing)})")
            data = {k: z[k] for k in _KEYS}
            wind = str(z["wind"]) if "wind" in z.files else None  # files from before the wind field
    except DatasetError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DatasetError(f"cannot read dataset {path}: {exc}") from None
    if int(data["format_version"]) != FORMAT_VERSION:
        raise DatasetError(f"{path}: unsupported dataset format version {int(data['format_version'])}")
    states, derivs = data["states"], data["derivatives"]
    if states.ndim != 3 or states.shape[2] != 12 or derivs.shape != states.shape \
            or data["time"].shape != (states.shape[1],) or data["labels"].shape != (states.shape[0],) \
            or data["scenarios"].shape != (states.shape[0],):
        raise DatasetError(f"{path}: inconsistent array shapes")
    try:
        params = json.loads(str(data["params"]))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: bad params field: {exc}") from None
    return Dataset(states=states, derivatives=derivs, time=data["time"], labels=data["labels"],
                   class_names=tuple(str(c) for c in data["class_names"]),
                   scenarios=[str(s) for s in data["scenarios"]], params=params,
                   seed=int(data["seed"]), family=str(data["family"]), rate=float(data["rate"]),
                   seconds=float(data["seconds"]), wind=wind or DEFAULT_WIND.get(str(data["family"]), "calm"))
