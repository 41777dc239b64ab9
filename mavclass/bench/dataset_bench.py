"""``mavclass bench dataset``: the ``mavclass dataset`` command against the simulation it saves.

Two figures per run, interleaved so that a change in machine load hits both
alike: the simulation alone (``generate_dataset`` in this process, what
``mavclass bench sim`` times), and the whole command as a user runs it
(``mavclass dataset --family paper ...`` in a fresh interpreter: start-up,
simulation, the .npz written to a temporary folder). The ratio of the
medians is what writing the file (and starting the command) costs on top of
simulating; the target is <= 2. The write alone is timed too, on the last
simulated dataset.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import click


def command_seconds(out: Path, per_class: int, seconds: float, rate: float, seed: int, workers: int) -> float:
    """Wall time of ``mavclass dataset`` writing ``out`` in a fresh interpreter (raises if it fails)."""
    cmd = [sys.executable, "-c", "from mavclass.cli.main import cli; cli()", "dataset", "--family", "paper",
           "--per-class", str(per_class), "--seconds", f"{seconds:g}", "--sim-rate", f"{rate:g}",
           "--seed", str(seed), "--workers", str(workers), "--out", str(out), "--quiet"]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise click.ClickException(f"mavclass dataset failed: {done.stderr.strip() or done.stdout.strip()}")
    return wall


@click.command("dataset")
@click.option("--per-class", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--seconds", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True)
@click.option("--rate", type=click.FloatRange(min=0, min_open=True), default=100.0, show_default=True)
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes for both (default: one per core, at most 3).")
def bench_dataset(per_class: int, seconds: float, rate: float, repeat: int, seed: int, workers: int | None) -> None:
    """Time mavclass dataset --family paper against the simulation alone (target: ratio <= 2)."""
    from sim.dataset import default_workers, generate_dataset, save_dataset

    workers = default_workers(3) if workers is None else workers
    click.echo(f"paper family: {3 * per_class} trajectories x {int(round(seconds * rate))} samples, "
               f"{repeat} repeats, {workers} worker process(es)")
    sims, cmds = [], []
    size = 0
    ds = None
    with tempfile.TemporaryDirectory(prefix="mavclass-bench-dataset-") as tmp:
        out = Path(tmp) / "paper.npz"
        for r in range(repeat):
            del ds
            start = time.perf_counter()
            ds = generate_dataset("paper", per_class, seconds, rate, seed + r, progress=False, workers=workers)
            sims.append(time.perf_counter() - start)
            cmds.append(command_seconds(out, per_class, seconds, rate, seed + r, workers))
            size = out.stat().st_size
            out.unlink()
            click.echo(f"  run {r + 1}: simulation {sims[-1]:.2f} s, mavclass dataset {cmds[-1]:.2f} s")
        start = time.perf_counter()
        save_dataset(ds, out)
        t_save = time.perf_counter() - start
    sim, cmd = statistics.median(sims), statistics.median(cmds)
    click.echo(f"simulation alone (generate_dataset): median {sim:.2f} s")
    click.echo(f"mavclass dataset (fresh process, {size / 1e6:.0f} MB .npz): median {cmd:.2f} s; "
               f"the write alone {t_save:.2f} s")
    ratio = cmd / sim
    click.echo(f"ratio mavclass dataset / simulation: {ratio:.2f} (target <= 2: {'ok' if ratio <= 2 else 'BELOW TARGET'})")
    try:
        click.echo(f"  1-minute load average {os.getloadavg()[0]:.1f} on {os.cpu_count() or 1} cores")
    except (AttributeError, OSError):
        pass
