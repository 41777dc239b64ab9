"""``mavclass evaluate``: score a model on fresh simulated flights it never saw (thin wrapper)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click

from mavclass.cli.model_outputs import _drawn, evaluation_plots, rate_hint
from mavclass.cli.options import OutputPath, check_wind, output_errors, wind_option, wrote
from mavclass.outputs.atomic import write_text_atomic
from mavclass.training.eval_run import LOSS_SWEEP, RATE_SWEEP, WINDOW_SWEEP

__all__ = ["evaluate", "_drawn", "LOSS_SWEEP", "RATE_SWEEP", "WINDOW_SWEEP"]


@click.command("evaluate")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Model file (default: $MAVCLASS_MODEL when set, else the shipped model).")
@click.option("--family", type=click.Choice(["paper", "missions"]), default="paper", show_default=True)
@click.option("--per-class", default=100, show_default=True, type=click.IntRange(1), help="Test flights per class.")
@click.option("--seed", default=1, show_default=True, type=int,
              help="Seed of the test flights (simulated with seed + 7777777, apart from any training seed).")
@click.option("--noise", type=click.Choice(["paper"]), default=None, help="Also run the paper's four noise levels (Table V).")
@click.option("--sim-rate", default=100.0, show_default=True, type=click.FloatRange(min=0.1),
              help="Hz: simulator samples on the analytic path (it must divide 100).")
@click.option("--telemetry-rate", default=25.0, show_default=True, type=click.FloatRange(min=0.1),
              help="Hz: MAVLink message rate on the telemetry path (the model's grid rate stays).")
@rate_hint("--sim-rate (analytic path) or --telemetry-rate (telemetry path)")
@click.option("--window", default=None, type=click.FloatRange(min=0.1), help="Window seconds (default: the model's).")
@click.option("--loss", default=0.0, show_default=True, type=click.FloatRange(0, 1, max_open=True),
              help="Packet loss fraction (estimated path).")
@click.option("--derivatives", type=click.Choice(["analytic", "estimated"]), default=None,
              help="analytic = paper protocol (default for --family paper); estimated = telemetry path (default for missions).")
@click.option("--json", "json_path", type=OutputPath(dash=False), default=None, help="Write the results as JSON.")
@click.option("--plots", type=OutputPath(folder=True), default=None,
              help="Write confusion matrix and accuracy-vs-window/rate/loss PNGs here.")
@click.option("--gamma", default=None, type=click.FloatRange(min=0, min_open=True), help="Override the model's gamma.")
@click.option("--min-gap", default=None, type=click.FloatRange(min=0),
              help="Override the model's min_loss_gap: informative windows whose two best losses differ by less are ambiguous.")
@click.option("--flight-seconds", default=None, type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Also label whole missions flights of S seconds from the mission start as `mavclass label` "
                   "labels a log (telemetry path).")
@click.option("--held-out-sizes", is_flag=True,
              help="Also test on the smallest and largest sixth of each class's airframe masses against the middle "
                   "(missions; held out for a model trained with airframe_sizes = \"inner\").")
@click.option("--telemetry-world", type=click.Choice(["default", "autopilot"]), default="default", show_default=True,
              help="Telemetry path: default (truth at --telemetry-rate) or autopilot (estimator with GPS fusion, baro, "
                   "AHRS noise and bias, held samples, rates drawn per flight: --telemetry-rate unused).")
@wind_option
def evaluate(model_path, family, per_class, seed, noise, sim_rate, telemetry_rate, window, loss, derivatives,
             json_path, plots, gamma, min_gap, flight_seconds, held_out_sizes, telemetry_world, wind) -> None:
    """Report like the paper's Tables IV and V on fresh flights (seeds printed)."""
    import pandas as pd

    from mavclass.model.classifier import Classifier
    from mavclass.model.modelfile import ModelFileError
    from mavclass.outputs.jsonable import to_jsonable
    from mavclass.training import eval_run as er
    from mavclass.training import eval_text as et
    from mavclass.training.evaluation import noise_table
    from sim.scenarios import family_wind

    try:
        clf = Classifier.load(model_path)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    if gamma:
        clf.gamma = gamma
    if min_gap is not None:
        clf.bundle.min_loss_gap = min_gap
    check_wind([family], wind)
    s = er.EvalSettings(family, per_class, seed, derivatives or ("analytic" if family == "paper" else "estimated"),
                        window or clf.window_seconds, family_wind(family, wind), sim_rate, telemetry_rate, loss,
                        telemetry_world=telemetry_world)
    try:
        er.check_settings(s, clf.window_seconds, flight_seconds, held_out_sizes)
    except er.SettingsError as exc:
        raise click.BadParameter(str(exc), param_hint=exc.option) from None
    click.echo(et.header(str(clf.path), clf.bundle.training.get("seed"), s, clf.rate))
    t0 = time.perf_counter()
    try:
        ev = er.evaluate_windows(clf, s)
        pd.set_option("display.precision", 3)
        click.echo(et.window_report(ev, family, clf.class_names))
        out = er.record(clf, s, ev)
        out["invariance"] = er.invariance(clf, s, ev)
        click.echo(et.invariance_line(out["invariance"]))
        if flight_seconds is not None:
            out["flights"] = er.whole_flights(clf, s, flight_seconds)
            click.echo(et.flights_report(out["flights"]))
        if held_out_sizes:
            out["held_out_sizes"] = er.held_out_sizes(clf, s)
            click.echo(et.held_out_report(out["held_out_sizes"]))
        if noise:
            table = noise_table(clf, ev.windows, seed)
            click.echo("\nTable V (paper's noise levels on standardised states / derivatives):\n" + table.to_string(index=False))
            out["noise"] = table.to_dict(orient="records")
        if plots:
            out["sweeps"] = evaluation_plots(clf, s, ev, out, Path(plots))
    except (ValueError, RuntimeError) as exc:
        raise click.ClickException(str(exc)) from None
    out["seconds"] = round(time.perf_counter() - t0, 1)
    if json_path:
        with output_errors(json_path):  # the figures are printed above: nothing else is lost
            write_text_atomic(json_path, json.dumps(to_jsonable(out), indent=2))
        wrote(json_path)

