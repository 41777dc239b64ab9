"""``mavclass bench label``: batch labelling rate against pymavlink iterating the same files alone.

The baseline is the floor of any pymavlink-based reader: open each log with
``mavutil.mavlink_connection`` and call ``recv_msg`` until it returns None.
``label`` then does that plus Tracks, windows and classification; the ratio
says what that extra work costs. ``--jobs 2`` shows how it scales on 2 cores.
"""

from __future__ import annotations

import time
from pathlib import Path

import click


def pymavlink_iterate(path: str) -> int:
    """Messages in a log, counted by pymavlink's own iteration (the baseline)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(path, robust_parsing=True) if path.lower().endswith(".tlog") \
        else mavutil.mavlink_connection(path)
    n = 0
    try:
        while conn.recv_msg() is not None:
            n += 1
    finally:
        conn.close()
    return n


def generate_bench_logs(folder: Path, seconds: float, seed: int = 0) -> list[str]:
    """Bench logs from the simulator: 4 three-vehicle .tlog (25 Hz) and 3 DataFlash .bin, ``seconds`` each."""
    from sim.mavlink.dataflash_writer import write_dataflash
    from sim.mavlink.encoder import encode_stream
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.tlog_writer import write_tlog

    fleet = fly_fleet([("quadcopter", 1), ("fixed-wing", 1), ("helicopter", 1)], "missions", seconds, seed=seed)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(4):
        path = folder / f"fleet-{i}.tlog"
        write_tlog(path, encode_stream([f.vehicle for f in fleet]), start_unix=1.7e9 + i * 1000)
        out.append(str(path))
    for f in fleet:
        path = folder / f"{f.vehicle.kind}.bin"
        write_dataflash(path, f.time, f.states, f.vehicle.kind, "xkf1-timeus", ground_before=3.0, ground_after=2.0)
        out.append(str(path))
    return out


def _median(values: list[float]) -> float:
    s = sorted(values)
    return s[len(s) // 2]


@click.command()
@click.argument("logs", nargs=-1, type=click.Path(exists=True, path_type=str))
@click.option("--repeat", type=int, default=3, show_default=True, help="Timed runs of each measurement (median kept).")
@click.option("--copies", type=int, default=2, show_default=True,
              help="Label each file this many times per run (more work per run, steadier figures).")
@click.option("--jobs", type=int, default=2, show_default=True, help="Processes for the parallel run.")
@click.option("--seconds", type=float, default=120.0, show_default=True,
              help="Flight time of each generated log (when no LOGS are given).")
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None)
def bench_label(logs: tuple[str, ...], repeat: int, copies: int, jobs: int, seconds: float, model: str | None) -> None:
    """Label LOGS (default: simulated logs generated in a temporary folder) against pymavlink iterating them."""
    import tempfile

    from ..labelling import _classifier, find_logs, label_logs

    tmp = None
    if logs:
        files = [str(p) for p in find_logs(logs)]
    else:
        tmp = tempfile.TemporaryDirectory(prefix="mavclass-bench-label-")
        click.echo(f"generating bench logs ({seconds:g} s flights) in {tmp.name} ...")
        files = generate_bench_logs(Path(tmp.name), seconds)
    if not files:
        raise click.ClickException("no .tlog / .bin files to benchmark")
    try:
        _bench(files, repeat, copies, jobs, model, _classifier, label_logs)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _bench(files: list[str], repeat: int, copies: int, jobs: int, model: str | None, _classifier, label_logs) -> None:
    """The timed part of ``bench label``."""
    work = files * max(1, copies)
    size = sum(Path(f).stat().st_size for f in files) * max(1, copies)
    click.echo(f"{len(files)} file(s) x {copies} = {len(work)} labelled per run, {size / 1e6:.1f} MB")

    msgs = sum(pymavlink_iterate(f) for f in files) * max(1, copies)  # warm the page cache too
    base = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for f in work:
            pymavlink_iterate(f)
        base.append(time.perf_counter() - t0)
    t_base = _median(base)

    t0 = time.perf_counter()
    _classifier(model)
    t_load = time.perf_counter() - t0
    single = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        report = label_logs(work, model=model, jobs=1)
        single.append(time.perf_counter() - t0)
    t_single = _median(single)
    errors = int(report.rows["error"].notna().sum())

    # the parallel run starts its workers (and loads the model in each) inside the timing
    parallel = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        label_logs(work, model=model, jobs=jobs)
        parallel.append(time.perf_counter() - t0)
    t_par = _median(parallel)

    def line(name: str, t: float) -> str:
        return f"{name:<34} {t:8.3f} s  {msgs / t:10.0f} msg/s  {size / t / 1e6:7.2f} MB/s"

    click.echo(f"messages per run: {msgs}  (model load once: {t_load:.2f} s, label errors: {errors})")
    click.echo(line("pymavlink recv_msg loop (1 proc)", t_base))
    click.echo(line("mavclass label (1 proc)", t_single))
    click.echo(line(f"mavclass label --jobs {jobs}", t_par))
    click.echo(f"ratio label / pymavlink (1 proc): {t_base / t_single:.2f}x  (target >= 0.8)")
    click.echo(f"speed-up --jobs {jobs} / 1 proc: {t_single / t_par:.2f}x")
    click.echo(f"ratio label --jobs {jobs} / pymavlink (1 proc): {t_base / t_par:.2f}x")
