"""``mavclass calibrate MODEL``: fit the model's confidence calibration on held-out simulated flights."""

from __future__ import annotations

import time

import click

from mavclass.cli.options import OutputPath, output_errors, wrote


@click.command()
@click.argument("model", type=click.Path(dir_okay=False, exists=True, path_type=str))
@click.option("-o", "--output", type=OutputPath(dash=False), default=None,
              help="Write the calibrated model here (default: replace MODEL).")
@click.option("--family", type=click.Choice(["missions", "paper"]), default="missions", show_default=True,
              help="Simulated flights to calibrate on (through the telemetry path, windows every half window).")
@click.option("--per-class", type=click.IntRange(min=10), default=150, show_default=True,
              help="Held-out flights per class.")
@click.option("--seconds", type=click.FloatRange(min=10.0), default=60.0, show_default=True,
              help="Seconds per flight (missions fly from their start, as logs do).")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Calibration flights use seed + 3333333 (never a training or evaluation seed).")
@click.option("--telemetry-world", type=click.Choice(["default", "autopilot"]), default="default", show_default=True,
              help="Telemetry path of the flights: default, or autopilot (estimator, baro, AHRS, held samples, rates "
                   "drawn per flight).")
@click.option("--logs", "log_truth", type=click.Path(dir_okay=False, exists=True, path_type=str), default=None,
              help="A file,class CSV of labelled logs (e.g. SITL flights from scripts/sitl_flights.py, files "
                   "relative to it) whose windows join the residual limits and the coarse ratio.")
@click.option("--limits-world", type=click.Choice(["autopilot", "none"]), default="autopilot", show_default=True,
              help="The same flights also go through this telemetry world (autopilot: estimator, AHRS and the "
                   "0.5-5 Hz airframe wobble of real flights) for the residual limits and the coarse ratio only.")
def calibrate(model: str, output: str | None, family: str, per_class: int, seconds: float, seed: int,
              telemetry_world: str, log_truth: str | None, limits_world: str) -> None:
    """Fit how far MODEL's confidences can be trusted and store it in the model file.

    Window temperature, the flight-evidence exponent (windows of one flight are correlated), a
    probability floor, and per-class residual limits beyond which a window is `unfamiliar`.
    """
    from mavclass.model.classifier import Classifier
    from mavclass.model.modelfile import ModelFileError, save_model
    from mavclass.training.calibrate import fit_calibration

    try:
        clf = Classifier.load(model)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(f"calibrating {model} on {per_class} held-out {family} flights per class ({seconds:g} s, "
               f"seed {seed} + 3333333)...", err=True)
    t0 = time.perf_counter()
    try:
        cal = fit_calibration(clf, per_class, seed, seconds, family, telemetry_world=telemetry_world,
                              log_truth=log_truth, limits_world=None if limits_world == "none" else limits_world)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    clf.bundle.calibration = cal
    out = output or model
    with output_errors(out):
        save_model(clf.bundle, out)
    click.echo(cal.summary())
    wrote(out, detail=f"{time.perf_counter() - t0:.0f} s")
