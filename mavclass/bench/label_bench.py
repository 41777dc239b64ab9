"""``mavclass bench label``: batch labelling rate against pymavlink iterating the same files alone.

The baseline is the floor of any pymavlink-based reader: open each log with
``mavutil.mavlink_connection`` and call ``recv_msg`` until it returns None.
``label`` then does that plus Tracks, windows and classification; the readers
decode only the message types the Tracks need (pymavlink's own framing and
message table, DFReader's type index, numpy for the bulk), so the ratio is
well above 1 (target >= 5). ``--jobs 2`` shows how it scales on 2 cores.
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

    from mavclass.labelling.fleet import _classifier, find_logs, label_logs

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


def _timed(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` over ``repeat`` runs."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return _median(times)


def _bench(files: list[str], repeat: int, copies: int, jobs: int, model: str | None, _classifier, label_logs) -> None:
    """The timed part of ``bench label``: per format (the readers differ) and all together."""
    work = files * max(1, copies)
    size = sum(Path(f).stat().st_size for f in files) * max(1, copies)
    click.echo(f"{len(files)} file(s) x {copies} = {len(work)} labelled per run, {size / 1e6:.1f} MB")
    counts = {f: pymavlink_iterate(f) for f in files}  # also warms the page cache
    t0 = time.perf_counter()
    _classifier(model)
    click.echo(f"model load (once, not timed below): {time.perf_counter() - t0:.2f} s")
    groups = {"tlog": [f for f in work if f.lower().endswith(".tlog")],
              "bin": [f for f in work if f.lower().endswith(".bin")], "all": work}
    click.echo(f"{'files':<6} {'msgs':>8} {'pymavlink s':>12} {'label s':>9} {'label msg/s':>12} {'ratio':>6}")
    t_all = (0.0, 0.0)
    errors = 0
    for name, group in groups.items():
        if not group:
            continue
        msgs = sum(counts[f] for f in group)
        base, lab = [], []
        for _ in range(repeat):  # interleaved, so a change in machine load hits both alike
            t0 = time.perf_counter()
            for f in group:
                pymavlink_iterate(f)
            base.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            report = label_logs(group, model=model, jobs=1)
            lab.append(time.perf_counter() - t0)
        t_base, t_label = _median(base), _median(lab)
        errors = max(errors, int(report.rows["error"].notna().sum()))
        click.echo(f"{name:<6} {msgs:8d} {t_base:12.3f} {t_label:9.3f} {msgs / t_label:12.0f} {t_base / t_label:5.2f}x")
        t_all = (t_base, t_label)
    t_base, t_single = t_all
    # the parallel run starts its workers inside the timing (they inherit the loaded model by fork)
    t_par = _timed(lambda: label_logs(work, model=model, jobs=jobs), repeat)
    msgs = sum(counts[f] for f in work)
    click.echo(f"label --jobs {jobs}: {t_par:.3f} s, {msgs / t_par:.0f} msg/s; speed-up over 1 process "
               f"{t_single / t_par:.2f}x; vs pymavlink 1 process {t_base / t_par:.2f}x")
    click.echo(f"ratio label / pymavlink, single process, all files: {t_base / t_single:.2f}x (target >= 5); "
               f"label errors: {errors}")
