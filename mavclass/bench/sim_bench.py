"""``mavclass bench sim``: time paper-scale dataset generation against a solve_ivp baseline.

The baseline does what the public reference implementation does, per
trajectory: ``scipy.integrate.solve_ivp`` (RK45, default tolerances) with
``t_eval`` on the sample grid, then the analytic derivative at every sample in
a Python loop. It runs on a handful of trajectories drawn from the same
scenarios, in the same process, and is extrapolated per class.
"""

from __future__ import annotations

import os
import statistics
import time

import click
import numpy as np

REFERENCE_SECONDS = 364.0  # public reference implementation, 3000 trajectories, 2-core machine
REFERENCE_PER_TRAJECTORY = 0.12


def _baseline(per_class: int, seconds: float, rate: float, n_probe: int, seed: int) -> tuple[float, int]:
    """(extrapolated seconds for per_class trajectories of every class, trajectories probed)."""
    from scipy.integrate import solve_ivp

    from sim.airframes import CLASS_NAMES, get_airframe
    from sim.scenarios.paper import sample_initial

    t_eval = np.arange(int(round(seconds * rate))) / rate
    total, probed = 0.0, 0
    for k, name in enumerate(CLASS_NAMES):
        af = get_airframe(name)
        x0, u, _ = sample_initial(af, n_probe, np.random.default_rng([seed, k]))
        start = time.perf_counter()
        for i in range(n_probe):
            ui = u[i:i + 1]

            def f(t: float, y: np.ndarray, ui: np.ndarray = ui, af=af) -> np.ndarray:
                return af.derivative(y[None, :], ui)[0]

            sol = solve_ivp(f, (0.0, float(t_eval[-1])), x0[i], t_eval=t_eval)
            _ = [f(0.0, y) for y in sol.y.T]  # labels: analytic derivative per sample, as the reference
        total += (time.perf_counter() - start) / n_probe * per_class
        probed += n_probe
    return total, probed


def _cpu_seconds() -> float:
    """User + system CPU of this process and its finished (reaped) worker processes."""
    try:
        import resource
    except ImportError:  # not POSIX
        return time.process_time()
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def _cores() -> int:
    return os.cpu_count() or 1


@click.command("sim")
@click.option("--per-class", type=click.IntRange(min=1), default=1000, show_default=True)
@click.option("--seconds", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True)
@click.option("--rate", type=click.FloatRange(min=0, min_open=True), default=100.0, show_default=True)
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--baseline", "n_probe", type=click.IntRange(min=0), default=3, show_default=True,
              help="solve_ivp baseline trajectories per class (0 skips the baseline).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes for generation (default: one per core, at most 3).")
def bench_sim(per_class: int, seconds: float, rate: float, repeat: int, n_probe: int, seed: int,
              workers: int | None) -> None:
    """Time generating the paper-scale dataset (3 classes x --per-class trajectories) in memory."""
    from sim.dataset import default_workers, generate_dataset

    n_total = 3 * per_class
    steps = int(round(seconds * rate))
    workers = default_workers(3) if workers is None else workers
    click.echo(f"paper family: {n_total} trajectories x {steps} samples, {repeat} repeats, "
               f"{workers} worker process(es)")
    times, cpu = [], []
    for r in range(repeat):
        start, start_cpu = time.perf_counter(), _cpu_seconds()
        ds = generate_dataset("paper", per_class, seconds, rate, seed + r, progress=False, workers=workers)
        times.append(time.perf_counter() - start)
        cpu.append(_cpu_seconds() - start_cpu)
        click.echo(f"  run {r + 1}: {times[-1]:.2f} s wall, {cpu[-1]:.2f} s CPU (this process and its workers)")
        del ds
    med = statistics.median(times)
    click.echo(f"mavclass (batched RK4, dt 0.01, {workers} worker(s)): median {med:.2f} s wall, "
               f"{statistics.median(cpu):.2f} s CPU, {n_total / med:,.0f} trajectories/s "
               f"(target <= 5 s for 3000 x 1000)")
    load = _load()
    if load is not None:
        click.echo(f"  1-minute load average {load:.1f} on {_cores()} cores (other work inflates wall time)")
    if n_probe:
        base, probed = _baseline(per_class, seconds, rate, n_probe, seed)
        click.echo(f"solve_ivp baseline (RK45 per trajectory, measured on {probed}): "
                   f"{base:.1f} s extrapolated, {base / n_total:.3f} s per trajectory")
        click.echo(f"speed ratio: {base / med:.0f}x faster than the baseline")
    click.echo(f"reference implementation figure: {REFERENCE_SECONDS:.0f} s for 3000 trajectories on a "
               f"2-core machine ({REFERENCE_PER_TRAJECTORY} s per trajectory), "
               f"{REFERENCE_SECONDS * n_total / 3000 / med:.0f}x this median")
