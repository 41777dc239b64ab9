"""Flights from another simulator into this project's telemetry path: (T, 12) NED states -> a .tlog,
and the truth.csv that ``mavclass label --truth`` reads (the cross-check scripts in ``scripts/``)."""

from __future__ import annotations

import csv
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .encoder import EmittedVehicle, declared_mav_type, encode_stream
from .schedule import vehicle_telemetry
from .tlog_writer import write_tlog

START_UNIX = 1_765_000_000.0  # fixed, so the files are reproducible
BOOT_MS = 60_000  # the autopilot has been up a minute when the flight starts


def write_flight_tlog(path: str | Path, class_name: str, time_s: np.ndarray, states: np.ndarray, rate_hz: float,
                      rng: np.random.Generator) -> None:
    """One flight as the simulator's own vehicles go out: LOCAL_POSITION_NED and ATTITUDE at ``rate_hz``
    with jitter, a HEARTBEAT declaring ``class_name`` honestly, armed and flying."""
    telemetry = vehicle_telemetry(np.asarray(time_s, float), np.asarray(states, float), position_rate=rate_hz,
                                  attitude_rate=rate_hz, rng=rng, boot_ms=BOOT_MS)
    mav_type = declared_mav_type(class_name, "true", rng)
    write_tlog(path, encode_stream([EmittedVehicle(1, class_name, mav_type, telemetry)]), START_UNIX)


def flight_extremes(states: np.ndarray) -> dict[str, float]:
    """What a flight reached (for the truth rows): ground speed, tilt and body rate maxima."""
    tilt = np.degrees(np.arccos(np.clip(np.cos(states[:, 6]) * np.cos(states[:, 7]), -1.0, 1.0)))
    return {"max_speed_m_s": round(float(np.linalg.norm(states[:, 3:6], axis=1).max()), 2),
            "max_tilt_deg": round(float(tilt.max()), 1),
            "max_rate_deg_s": round(float(np.degrees(np.linalg.norm(states[:, 9:12], axis=1)).max()), 1)}


def write_truth(folder: str | Path, rows: list[dict]) -> Path:
    """``truth.csv`` (file, class, flight, then what each flight did) in ``folder``; returns its path."""
    truth = Path(folder) / "truth.csv"
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with truth.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    return truth


def crosscheck_options(func: Callable) -> Callable:
    """The options every cross-check script takes: --out, --flights, --seed, --seconds, --rate, --jobs."""
    import click

    for option in reversed([
        click.option("--out", type=click.Path(file_okay=False), required=True,
                     help="Folder for the .tlog files and truth.csv."),
        click.option("--flights", default=12, show_default=True, type=click.IntRange(1, 1000)),
        click.option("--seed", default=1, show_default=True, type=int),
        click.option("--seconds", default=60.0, show_default=True, type=click.FloatRange(12.0, 600.0),
                     help="Seconds of flight each."),
        click.option("--rate", default=25.0, show_default=True, type=click.FloatRange(1.0, 100.0),
                     help="LOCAL_POSITION_NED and ATTITUDE rate (Hz)."),
        click.option("-j", "--jobs", default=2, show_default=True, type=click.IntRange(1, 64),
                     help="Worker processes."),
    ]):
        func = option(func)
    return func


def fly_flights(fly_one: Callable[[tuple], dict], jobs: list[tuple], out: str, workers: int, simulator: str,
                seed: int) -> None:
    """Fly ``jobs`` with ``fly_one`` in ``workers`` processes (a progress bar), write truth.csv, say what was written."""
    import click
    from tqdm import tqdm

    Path(out).mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(workers) as pool:
        rows = list(tqdm(pool.map(fly_one, jobs), total=len(jobs), desc=f"{simulator} flights", unit="flight"))
    truth = write_truth(out, rows)
    click.echo(f"wrote {len(rows)} .tlog files and {truth} (seed {seed}); now: mavclass label {out} --truth {truth}")
