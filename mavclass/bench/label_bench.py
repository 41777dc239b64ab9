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

REPO = Path(__file__).resolve().parents[2]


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


def _median(values: list[float]) -> float:
    s = sorted(values)
    return s[len(s) // 2]


@click.command()
@click.argument("logs", nargs=-1, type=click.Path(exists=True, path_type=str))
@click.option("--repeat", type=int, default=3, show_default=True, help="Timed runs of each measurement (median kept).")
@click.option("--copies", type=int, default=2, show_default=True,
              help="Label each file this many times per run (more work per run, steadier figures).")
@click.option("--jobs", type=int, default=2, show_default=True, help="Processes for the parallel run.")
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None)
def bench_label(logs: tuple[str, ...], repeat: int, copies: int, jobs: int, model: str | None) -> None:
    """Label LOGS (default: logs/) and compare with pymavlink's own message iteration."""
    from ..labelling import _classifier, find_logs, label_logs

    files = [str(p) for p in find_logs(logs or [REPO / "logs"])]
    if not files:
        raise click.ClickException("no .tlog / .bin files to benchmark (give LOGS or run in the repository)")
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
