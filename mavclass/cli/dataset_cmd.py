"""``mavclass dataset``: simulate a labelled training dataset and write it as one .npz."""

from __future__ import annotations

import time
from pathlib import Path

import click

from mavclass.cli.options import OutputPath, check_wind, output_errors, wind_option, wrote


@click.command("dataset")
@click.option("--family", type=click.Choice(["paper", "missions"]), default="paper", show_default=True,
              help="paper: the paper's open-loop manoeuvres; missions: closed-loop autopilot flights.")
@click.option("--per-class", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Trajectories per class.")
@click.option("--seconds", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True,
              help="Duration of each trajectory.")
@click.option("--sim-rate", "rate", type=click.FloatRange(min=0, min_open=True), default=100.0,
              show_default=True, help="Simulator sample rate in Hz (must divide the 1/dt integration rate).")
@click.option("--rate", "rate_alias", type=click.FloatRange(min=0, min_open=True), default=None, hidden=True)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed; same seed, same file.")
@click.option("--classes", default=None, metavar="A,B",
              help="Comma-separated subset of quadcopter,fixed-wing,helicopter (default: all).")
@click.option("--dt", type=click.FloatRange(min=0, min_open=True), default=0.01, show_default=True,
              help="Integration step (s).")
@click.option("--out", "out", type=OutputPath(dash=False, path_type=Path), required=True,
              help="Output .npz file.")
@click.option("--plot", "plot", type=OutputPath(dash=False, path_type=Path), default=None,
              help="Also draw sample trajectories per class into this PNG.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Worker processes (default: one per core, at most one per class).")
@wind_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def dataset(family: str, per_class: int, seconds: float, rate: float, rate_alias: float | None, seed: int,
            classes: str | None, dt: float, out: Path, plot: Path | None, workers: int | None, wind: str | None,
            quiet: bool) -> None:
    """Write a simulated training dataset (.npz): states (trajectories, steps, 12), analytic
    derivatives, time, labels, scenario names, airframe parameters and the seed."""
    rate = rate_alias or rate  # --rate: the old name of --sim-rate, kept hidden
    from sim.airframes import CLASS_NAMES
    from sim.dataset import default_workers, generate_dataset, save_dataset
    from sim.scenarios.paper import sampling

    chosen = None
    if classes:
        chosen = [c.strip() for c in classes.split(",") if c.strip()]
        bad = [c for c in chosen if c not in CLASS_NAMES]
        if bad or not chosen:
            raise click.BadParameter(f"unknown class(es) {', '.join(bad) or '(none)'}; "
                                     f"choose from {', '.join(CLASS_NAMES)}", param_hint="--classes")
    try:
        sampling(seconds, rate, dt)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--rate" if rate_alias else "--sim-rate") from None
    check_wind([family], wind)
    if plot is not None and plot.suffix.lower() != ".png":
        raise click.BadParameter("the plot file must end in .png", param_hint="--plot")

    t0 = time.perf_counter()
    try:
        ds = generate_dataset(family, per_class, seconds, rate, seed, classes=chosen, progress=not quiet,
                              dt=dt, workers=workers or default_workers(len(chosen or CLASS_NAMES)), wind=wind)
    except (RuntimeError, ValueError) as exc:  # e.g. the missions family is not installed yet
        raise click.ClickException(str(exc)) from None
    t_gen = time.perf_counter() - t0
    if not quiet:
        click.echo(f"simulated in {t_gen:.1f} s; writing {out} ...", err=True)
    from mavclass.outputs.atomic import write_via_file, writes_through

    path = out if writes_through(out) or out.suffix == ".npz" else out.with_name(out.name + ".npz")  # as save_dataset
    with output_errors(out):  # a device or FIFO gets the bytes; a symlink's target is replaced
        size = write_via_file(out, lambda p: save_dataset(ds, p), ".npz")
    t_total = time.perf_counter() - t0

    click.echo(f"family {family} ({ds.wind} air), seed {seed}: {len(ds)} trajectories x {ds.time.size} samples "
               f"({seconds:g} s at {rate:g} Hz)")
    for name, count in ds.counts().items():
        n_scen = len({s for s, lab in zip(ds.scenarios, ds.labels, strict=True) if ds.class_names[lab] == name})
        click.echo(f"  {name:<11} {count:6d} trajectories, {n_scen} scenarios")
    wrote(path, detail=f"{size / 1e6:.1f} MB in {t_total:.1f} s, simulation {t_gen:.1f} s")
    if plot is not None:
        from sim.plot import plot_dataset

        with output_errors(plot):
            write_via_file(plot, lambda p: plot_dataset(ds, p), ".png")
        wrote(plot)
