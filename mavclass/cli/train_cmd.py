"""``mavclass train``: fit a PIRNN model from simulated flights or labelled logs (thin wrapper)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import click

from ..model.features import FEATURE_SETS
from .options import OutputPath, check_wind, output_errors, wind_for, wind_option, wrote


def _pair(text: str | None, name: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        parts = [float(p) for p in text.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected two numbers A,B, got {text!r}", param_hint=name) from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or parts[0] < 0 or parts[1] < parts[0]:
        raise click.BadParameter(f"expected A,B with 0 <= A <= B, got {text!r}", param_hint=name)
    return parts[0], parts[1]


@click.command("train")
@click.option("--family", "families", multiple=True, type=click.Choice(["paper", "missions"]),
              help="Simulated scenario family (repeat for both). Default: paper unless --data/--logs given.")
@click.option("--per-class", default=1000, show_default=True, type=click.IntRange(1), help="Flights per class and family.")
@click.option("--seconds", default=None, type=click.FloatRange(min=0.1),
              help="Seconds per simulated flight (default: the window length, +2 s on the telemetry path).")
@click.option("--derivatives", type=click.Choice(["analytic", "estimated"]), default=None,
              help="analytic = the paper protocol (simulator derivatives); estimated = the telemetry path. "
                   "Default: analytic for --family paper alone, else estimated.")
@click.option("--rate", default=None, type=click.FloatRange(min=0.1, min_open=False),
              help="Hz: simulator rate on the analytic path (default 100), window grid on the telemetry path (default 25).")
@click.option("--window", default=10.0, show_default=True, type=click.FloatRange(min=0.1), help="Window seconds.")
@click.option("--telemetry-rates", default="4,50", show_default=True, help="Telemetry message rates LO,HI (Hz) drawn per group.")
@click.option("--loss", "loss", default="0,0.3", show_default=True, help="Packet loss range LO,HI (fractions).")
@click.option("--data", "datasets", multiple=True, type=click.Path(exists=True, dir_okay=False),
              help="Simulator dataset .npz (mavclass dataset), analytic path; repeatable.")
@click.option("--logs", "logs", multiple=True, type=click.Path(exists=True),
              help="Labelled .tlog / .bin logs or directories of them (labels from HEARTBEAT type / firmware).")
@click.option("--manifest", type=click.Path(exists=True, dir_okay=False), default=None,
              help="CSV of file,label rows (labels: class names).")
@click.option("--recipe", type=click.Choice(["default", "paper"]), default="default", show_default=True)
@click.option("--budget", default=None, type=click.FloatRange(min=1), help="Training time budget in seconds.")
@click.option("--epochs", default=None, type=click.IntRange(1), help="Override the recipe's epochs.")
@click.option("--targets", type=click.Choice(["dynamic", "all"]), default=None,
              help="Targets in the loss: dynamic (forces, angular accelerations) or all 12. Default: dynamic.")
@click.option("--features", "feature_key", type=click.Choice(sorted(FEATURE_SETS)), default=None,
              help="Invariant feature set (default body-v1).")
@click.option("--smoothing", default=None, type=click.FloatRange(min=0), help="Moving-average seconds (default 0.1).")
@click.option("--noise-augment", default=None, help="SX,SD: also train on a copy with the paper's Gaussian noise.")
@click.option("--lr", default=None, type=click.FloatRange(min=0, min_open=True),
              help="Peak learning rate (default: the recipe's; lower it to fine-tune with --init).")
@click.option("--init", "init", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Start from this model file (fine-tune; keeps its normalisation).")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of data, split and training.")
@click.option("--output", "-o", default="models/model.pt", show_default=True, type=OutputPath(dash=False))
@click.option("--plots", default=None, type=OutputPath(folder=True), help="Directory for the loss curve PNG (default: next to --output).")
@click.option("--threads", default=2, show_default=True, type=click.IntRange(1), help="torch threads for training.")
@wind_option
@click.option("--progress/--no-progress", default=True, show_default=True)
def train(families, per_class, seconds, derivatives, rate, window, telemetry_rates, loss, datasets, logs, manifest,
          recipe, budget, epochs, targets, feature_key, smoothing, noise_augment, lr, init, seed, output, plots, threads, wind, progress) -> None:
    """Train a PIRNN model and write it (with its training record) to --output."""
    import numpy as np

    from ..model.modelfile import ModelFileError, load_model
    from ..model.pipeline import run_training
    from ..model.plots import plot_loss_curves
    from ..model.recipes import get_recipe
    from ..model.sources import (
        LabelledWindows,
        TelemetrySettings,
        analytic_windows,
        dataset_windows,
        simulate,
        telemetry_windows,
    )

    rates = _pair(telemetry_rates, "--telemetry-rates")
    losses = _pair(loss, "--loss")
    if losses[1] >= 1:
        raise click.BadParameter("packet loss must be below 1", param_hint="--loss")
    if rates[0] <= 0:
        raise click.BadParameter("rates must be > 0", param_hint="--telemetry-rates")
    augment = _pair(noise_augment, "--noise-augment")
    if not families and not datasets and not logs and not manifest:
        families = ("paper",)
    check_wind(families, wind)
    if derivatives is None:
        # logs always go through the telemetry path; simulated flights mixed with them must too
        derivatives = "analytic" if set(families) <= {"paper"} and not (logs or manifest) else "estimated"
    r = get_recipe(recipe)
    changes = {"targets": targets or "dynamic"}
    if feature_key:
        changes["feature_key"] = feature_key
    if epochs:
        changes["epochs"] = epochs
    if smoothing is not None:
        changes["smoothing_seconds"] = smoothing
    if lr is not None:
        changes["lr"] = lr
    r = r.with_(**changes)
    init_bundle = None
    if init:
        try:
            init_bundle = load_model(init)
        except ModelFileError as exc:
            raise click.ClickException(str(exc)) from None

    click.echo(f"seed {seed}; recipe {r.name}; derivatives {derivatives}; families {', '.join(families) or '-'}")
    t0 = time.perf_counter()
    parts: list[LabelledWindows] = []
    info: dict = {"families": list(families), "per_class": per_class, "derivatives": derivatives, "seed": seed,
                  "wind": wind}
    try:
        for k, fam in enumerate(families):
            if derivatives == "analytic":
                sim_rate = rate or 100.0
                secs = seconds or window
                batches = simulate(fam, per_class, secs, sim_rate, seed * 1000 + k, wind=wind_for(fam, wind))
                names = [b.airframe for b in batches]
                parts.append(analytic_windows(batches, names, window, {"family": fam, "rate": sim_rate}))
            else:
                grid = rate or 25.0
                secs = seconds or window + 2.0
                batches = simulate(fam, per_class, secs, 100.0, seed * 1000 + k, wind=wind_for(fam, wind))
                names = [b.airframe for b in batches]
                settings = TelemetrySettings(window_seconds=window, grid_rate=grid, rates=rates, loss=losses)
                parts.append(telemetry_windows(batches, names, settings, np.random.default_rng(seed * 1000 + k + 500),
                                               {"family": fam}))
        for path in datasets:
            parts.append(dataset_windows(path, window))
        if logs or manifest:
            from ..model.logs import labelled_log_windows

            grid = rate or (parts[0].windows.rate if parts else (init_bundle.rate if init_bundle else 25.0))
            parts.append(labelled_log_windows(list(logs), manifest, window, grid,
                                              init_bundle.class_names if init_bundle else None))
    except (ValueError, RuntimeError, OSError) as exc:
        raise click.ClickException(str(exc)) from None
    rates_seen = {p.windows.rate for p in parts}
    if len(rates_seen) > 1:
        raise click.ClickException(f"all data must share one window rate, got {sorted(rates_seen)} Hz (set --rate)")
    data = LabelledWindows.concat(parts) if len(parts) > 1 else parts[0]
    prep = time.perf_counter() - t0
    counts = {name: int(np.sum(data.labels == i)) for i, name in enumerate(data.class_names)}
    click.echo(f"data: {len(data)} windows of {data.windows.seconds:g} s at {data.windows.rate:g} Hz {counts} "
               f"(prepared in {prep:.1f} s)")
    try:
        run = run_training(data, r, seed, budget=budget, init=init_bundle, progress=progress, data_info=info,
                           noise_augment=augment, threads=threads)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    run.bundle.training["data_seconds"] = round(prep, 1)
    out = _save_or_rescue(run.bundle, output)
    wrote(out, detail=f"{out.stat().st_size / 1e6:.2f} MB" if out.is_file() else "")
    png = _loss_plot(run.history.as_dict(), out, plots, plot_loss_curves)
    click.echo(f"trained {run.history.steps} steps in {run.history.seconds:.1f} s ({run.history.stopped}); "
               f"model {out}, loss curves {png or '-'}")
    if run.test is not None:
        t = run.test
        click.echo(f"held-out test split ({t['windows']} windows): informative accuracy {100 * t['accuracy_informative']:.2f}% "
                   f"(ambiguous {100 * t['ambiguous_share']:.2f}%), paper-style accuracy {100 * t['accuracy_paper_style']:.2f}%")


def _loss_plot(history: dict, out: Path, plots: str | None, draw: Any) -> Path | None:
    """The loss-curve PNG, in ``--plots`` or beside the model; none beside a model written to a device or
    FIFO (that folder, /dev say, is no place for it)."""
    from ..atomic import writes_through

    if not plots and writes_through(out):
        return None
    plot_dir = Path(plots) if plots else out.parent
    with output_errors(plot_dir):
        plot_dir.mkdir(parents=True, exist_ok=True)
        png = draw(history, plot_dir / f"{out.stem}.loss.png")
    wrote(png)
    return png


def _save_or_rescue(bundle, output: str) -> Path:
    """Write the trained model; if ``output`` fails after the training (disk full, folder gone), keep
    it in the temporary folder and say where, so the training time is not lost."""
    import tempfile

    from ..model.modelfile import save_model

    try:
        return save_model(bundle, output)
    except OSError as exc:
        rescue = Path(tempfile.gettempdir()) / f"mavclass-rescued-{time.strftime('%Y%m%d-%H%M%S')}.pt"
        try:
            save_model(bundle, rescue)
        except OSError:
            raise click.ClickException(f"cannot write {output} ({exc.strerror or exc}), nor {rescue}") from None
        raise click.ClickException(f"cannot write {output} ({exc.strerror or exc}); "
                                   f"the trained model is saved as {rescue}") from None
