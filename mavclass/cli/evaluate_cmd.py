"""``mavclass evaluate``: score a model on fresh simulated flights it never saw (thin wrapper)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from ..atomic import write_text_atomic
from .options import OutputPath, check_wind, output_errors, wind_option, wrote

if TYPE_CHECKING:
    import pandas as pd

WINDOW_SWEEP = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0)
SWEEP_KEYS = ("accuracy_informative", "ambiguous_share", "accuracy_paper_style")
RATE_SWEEP = (4.0, 8.0, 12.5, 25.0, 50.0)
LOSS_SWEEP = (0.0, 0.1, 0.2, 0.3, 0.5)


def _pct(x: float | None) -> str:
    return "n/a" if x is None or x != x else f"{100 * x:.2f}%"


def _headline(s: dict) -> str:
    return (f"informative accuracy {_pct(s['accuracy_informative'])} of {s['informative_windows']} informative windows "
            f"(ambiguous {_pct(s['ambiguous_share'])}) | paper-style accuracy {_pct(s['accuracy_paper_style'])} "
            f"of {s['windows']} (static windows: {s['static_windows']}, "
            f"labelled ambiguous {_pct(s['static_labelled_ambiguous'])})")


def _accuracy_cells(by: pd.DataFrame, column: str, names: list[str]) -> str:
    """An accuracy-per-class table as text: one row per ``column`` value, "0.95 (163)" cells."""
    table = by.pivot(index=column, columns="class", values="accuracy_informative")
    counts = by.pivot(index=column, columns="class", values="informative")
    cells = table.map(lambda v: "" if v != v else f"{v:.2f}") + counts.map(lambda v: "" if v != v else f" ({int(v)})")
    return cells[[c for c in names if c in cells.columns]].fillna("").to_string()


def _whole_flights(out: dict, clf, per_class: int, seed: int, seconds: float, tel_rate: float, loss: float,
                   air: str) -> None:
    """Label whole missions flights as ``mavclass label`` does; print and record the flight accuracy."""
    import numpy as np

    from ..model.evaluation import (
        confident_flights,
        flight_accuracy,
        flight_calibration,
        flight_labels,
    )
    from ..model.sources import EVAL_SEED_OFFSET, simulate
    from ..verdict import DEFAULT_CONFIG

    MISMATCH_CONFIDENCE = DEFAULT_CONFIG.confident

    data_seed = seed + EVAL_SEED_OFFSET + 3  # apart from the window set's flights
    try:
        batches = simulate("missions", per_class, seconds, 100.0, data_seed, clf.class_names, air, start="beginning")
    except (ValueError, RuntimeError) as exc:
        raise click.ClickException(str(exc)) from None
    flights = flight_labels(clf, batches, np.random.default_rng(data_seed + 1), tel_rate, loss)
    table = flight_accuracy(flights)
    click.echo(f"\nwhole flights ({seconds:g} s from the mission start, data seed {data_seed}, telemetry {tel_rate:g} Hz, "
               f"loss {loss:g}), labelled as `mavclass label` labels a log; share labelled right:")
    click.echo(table.to_string(float_format=lambda v: f"{v:.3f}"))
    out["flights"] = {"seconds": seconds, "data_seed": data_seed, "accuracy": table,
                      "manoeuvring_windows_per_flight": float(flights["manoeuvring"].mean()) if len(flights) else None}
    for name, part in (("with", flights[flights["manoeuvring"] > 0]), ("without", flights[flights["manoeuvring"] == 0])):
        if len(part):
            split = flight_accuracy(part)
            click.echo(f"flights {name} any window with a horizontal manoeuvre:")
            click.echo(split.to_string(float_format=lambda v: f"{v:.3f}"))
            out["flights"][f"accuracy_{name}_manoeuvre"] = split
    sure = confident_flights(flights, MISMATCH_CONFIDENCE)
    click.echo(f"flights labelled with confidence >= {MISMATCH_CONFIDENCE:g} (where a MISMATCH flag can be raised):")
    click.echo(sure.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    out["flights"]["confident"] = sure.to_dict(orient="records")
    rel = flight_calibration(flights)
    out["flights"]["reliability"] = rel
    out["flights"]["expected_calibration_error"] = rel["expected_calibration_error"]
    click.echo(f"whole-flight calibration: ECE {rel['expected_calibration_error']:.4f}; verdicts at >= 0.9: "
               f"{_pct(rel['share_at_0_9'])} of flights, {_pct(rel['accuracy_at_0_9'])} of them right")


@click.command("evaluate")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Model file (default: models/default.pt).")
@click.option("--family", type=click.Choice(["paper", "missions"]), default="paper", show_default=True)
@click.option("--per-class", default=100, show_default=True, type=click.IntRange(1), help="Test flights per class.")
@click.option("--seed", default=1, show_default=True, type=int,
              help="Seed of the test flights (simulated with seed + 7777777, apart from any training seed).")
@click.option("--noise", type=click.Choice(["paper"]), default=None, help="Also run the paper's four noise levels (Table V).")
@click.option("--rate", default=None, type=click.FloatRange(min=0.1),
              help="Hz: simulator rate on the analytic path (default 100; it must divide 100), telemetry rate on the "
                   "estimated path (default 25).")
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
                   "labels a log (windows every half window), under both vote rules (telemetry path).")
@wind_option
def evaluate(model_path, family, per_class, seed, noise, rate, window, loss, derivatives, json_path, plots, gamma,
             min_gap, flight_seconds, wind) -> None:
    """Report like the paper's Tables IV and V on fresh flights (seeds printed)."""

    import numpy as np
    import pandas as pd

    from ..model.classifier import Classifier
    from ..model.evaluation import (
        accuracy_by_horizontal_motion,
        accuracy_by_manoeuvre,
        accuracy_by_scenario,
        noise_table,
        summarise,
        to_jsonable,
    )
    from ..model.evaluation import evaluate as run_eval
    from ..model.modelfile import ModelFileError
    from ..model.sources import EVAL_SEED_OFFSET, evaluation_windows, moved_flights, simulate
    from ..motion import HORIZONTAL_STILL, MANOEUVRE_SPREAD

    try:
        clf = Classifier.load(model_path)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    if gamma:
        clf.gamma = gamma
    if min_gap is not None:
        clf.bundle.min_loss_gap = min_gap
    check_wind([family], wind)
    from sim.scenarios import family_wind

    air = family_wind(family, wind)
    derivatives = derivatives or ("analytic" if family == "paper" else "estimated")
    if derivatives == "analytic" and loss:
        raise click.BadParameter("packet loss needs the telemetry path (--derivatives estimated)", param_hint="--loss")
    if flight_seconds is not None and family != "missions":
        raise click.BadParameter("whole flights need the missions family (they fly from the mission start)",
                                 param_hint="--flight-seconds")
    window = window or clf.window_seconds
    if flight_seconds is not None and flight_seconds < clf.window_seconds:
        raise click.BadParameter(f"flights must be at least one window ({clf.window_seconds:g} s) long",
                                 param_hint="--flight-seconds")
    sim_rate = rate or 100.0
    tel_rate = rate or 25.0
    if derivatives == "analytic" and abs(100.0 / sim_rate - round(100.0 / sim_rate)) > 1e-9:
        raise click.BadParameter(f"the analytic path samples the simulator's 100 Hz steps: the rate must divide "
                                 f"100 Hz (100, 50, 25, 20, 10, ...), got {sim_rate:g}", param_hint="--rate")
    names = clf.class_names
    train_seed = clf.bundle.training.get("seed")
    click.echo(f"model {clf.path} (trained with seed {train_seed}); test flights: family {family} ({air} air), {per_class} per class, "
               f"seed {seed} (data seed {seed + EVAL_SEED_OFFSET}); derivatives {derivatives}; window {window:g} s; "
               + (f"{sim_rate:g} Hz" if derivatives == "analytic" else f"telemetry {tel_rate:g} Hz, loss {loss:g}, grid {clf.rate:g} Hz"))
    t0 = time.perf_counter()
    kw = dict(sim_rate=sim_rate, grid_rate=clf.rate, telemetry_rate=tel_rate, loss=loss)
    flight_secs = window if derivatives == "analytic" else window + 2.0
    try:
        flights = simulate(family, per_class, flight_secs, sim_rate if derivatives == "analytic" else 100.0,
                           seed + EVAL_SEED_OFFSET, names, air)
        lw = evaluation_windows(family, per_class, seed, derivatives, window, names, batches=flights, **kw)
    except (ValueError, RuntimeError) as exc:
        raise click.ClickException(str(exc)) from None
    summary, result = run_eval(clf, lw)
    pd.set_option("display.precision", 3)
    click.echo("\nTable IV (paper-style: every window labelled by argmin):")
    click.echo(summary["report_paper_style"].to_string())
    click.echo("\ninformative windows (static ones excluded, 'ambiguous' counts as wrong):")
    click.echo(summary["report_informative"].to_string())
    click.echo("\nconfusion (rows true):")
    click.echo(summary["confusion"].to_string())
    by_scenario = accuracy_by_scenario(result, lw)
    if len(by_scenario):
        click.echo("\ninformative accuracy by " + ("mission phase" if family == "missions" else "scenario")
                   + " (informative windows):")
        click.echo(_accuracy_cells(by_scenario, "scenario", names))
    by_manoeuvre = accuracy_by_manoeuvre(result, lw)
    if len(by_manoeuvre):
        click.echo(f"\ninformative accuracy with and without a horizontal manoeuvre (horizontal velocity spread "
                   f">= {MANOEUVRE_SPREAD:g} m/s over the window):")
        click.echo(_accuracy_cells(by_manoeuvre, "manoeuvre", names))
    by_horizontal = accuracy_by_horizontal_motion(result, lw)
    if len(by_horizontal):
        click.echo(f"\ninformative accuracy of windows that stay horizontally still (ground speed <= "
                   f"{HORIZONTAL_STILL:g} m/s throughout: take-offs, climbs, landings) and of the rest:")
        click.echo(_accuracy_cells(by_horizontal, "horizontal", names))
    click.echo("\n" + _headline(summary))
    if "accuracy_coarse" in summary:
        rel = summary["reliability"]
        click.echo(f"verdicts: coarse (fixed-wing vs rotorcraft) {_pct(summary['accuracy_coarse'])}; rotorcraft windows "
                   f"resolved {_pct(summary['resolved_share'])}, right where resolved {_pct(summary['accuracy_resolved'])}; "
                   f"confident errors {_pct(summary['confident_error_rate'])}; unfamiliar {_pct(summary['unfamiliar_share'])}; "
                   f"ECE {summary['expected_calibration_error']:.4f} (labels at >= 0.9: {_pct(rel['share_at_0_9'])} of "
                   f"windows, {_pct(rel['accuracy_at_0_9'])} right)")
        click.echo("verdict confusion (rows true, informative windows):")
        click.echo(summary["verdict_confusion"].to_string())
    out: dict = {
        "model": str(clf.path), "model_training_seed": train_seed, "seed": seed, "data_seed": seed + EVAL_SEED_OFFSET,
        "family": family, "wind": air, "per_class": per_class, "derivatives": derivatives, "window_seconds": window,
        "rate": sim_rate if derivatives == "analytic" else tel_rate, "grid_rate": clf.rate if derivatives == "estimated" else sim_rate,
        "loss": loss, "gamma": clf.gamma, "min_loss_gap": clf.bundle.min_loss_gap,
        **{k: summary[k] for k in ("windows", "informative_windows", "static_windows", "accuracy_informative",
                                    "ambiguous_share", "accuracy_labelled", "accuracy_paper_style",
                                    "static_labelled_ambiguous", "accuracy_coarse", "resolved_share",
                                    "accuracy_resolved", "confident_error_rate", "unfamiliar_share",
                                    "expected_calibration_error", "reliability", "verdict_confusion") if k in summary},
        "calibration": clf.calibration.to_dict(),
        "report": summary["report_paper_style"], "report_informative": summary["report_informative"],
        "confusion": summary["confusion"],
        "by_scenario": by_scenario.to_dict(orient="records"),
        "by_manoeuvre": by_manoeuvre.to_dict(orient="records"),
        "by_horizontal_motion": by_horizontal.to_dict(orient="records"),
    }
    # invariance: the same flights 10 km north, 10 km west, 1 km higher, and each turned by a random yaw
    yaw = np.random.default_rng(seed + 2).uniform(-np.pi, np.pi, per_class)
    inv = {}
    for what, shift, turn in (("translated", np.array([10e3, -10e3, -1e3]), 0.0), ("rotated", np.zeros(3), yaw)):
        moved = evaluation_windows(family, per_class, seed, derivatives, window, names,
                                   batches=moved_flights(flights, shift, turn), **kw)
        res = clf.classify(moved.windows)
        same = len(res.labels) == len(result.labels) and all(a == b for a, b in zip(res.labels, result.labels, strict=True))
        inv[f"{what}_labels_unchanged"] = float(np.mean([a == b for a, b in zip(res.labels, result.labels, strict=False)]))
        inv[f"{what}_all_unchanged"] = bool(same)
    click.echo(f"invariance: labels unchanged after moving every flight by (10 km, -10 km, -1 km): "
               f"{_pct(inv['translated_labels_unchanged'])}; after a random yaw turn per flight: {_pct(inv['rotated_labels_unchanged'])}")
    out["invariance"] = inv
    if flight_seconds is not None:
        _whole_flights(out, clf, per_class, seed, flight_seconds, tel_rate, loss, air)
    if noise:
        table = noise_table(clf, lw, seed)
        click.echo("\nTable V (paper's noise levels on standardised states / derivatives):")
        click.echo(table.to_string(index=False))
        out["noise"] = table.to_dict(orient="records")
    if plots:
        from ..model.plots import plot_confusion, plot_reliability, plot_sweep

        pdir = Path(plots)
        pdir.mkdir(parents=True, exist_ok=True)
        _drawn(plot_confusion, summary["confusion"], pdir / "confusion.png", f"{family}, {derivatives}, {window:g} s")
        if "reliability" in summary:
            tables = {"windows": summary["reliability"]}
            if "flights" in out:
                tables["whole flights"] = out["flights"]["reliability"]
            _drawn(plot_reliability, tables, pdir / "reliability.png", f"{clf.path.name if clf.path else 'model'}: {family}, "
                             f"seed {seed}")
        sweeps = {}
        longest = max(WINDOW_SWEEP)
        flights_secs = longest if derivatives == "analytic" else longest + 2.0
        flights = simulate(family, per_class, flights_secs, sim_rate if derivatives == "analytic" else 100.0,
                           seed + EVAL_SEED_OFFSET, names, air)
        def sweep(param: str, values, windows_for) -> pd.DataFrame:
            """One accuracy row per value of ``param``; ``windows_for(value)`` gives the labelled windows."""
            rows = []
            for v in values:
                lw2 = windows_for(v)
                s = summarise(clf.classify(lw2.windows), lw2)
                rows.append({param: v, **{k: s[k] for k in SWEEP_KEYS}})
            return pd.DataFrame(rows)

        sweeps["window"] = sweep("window_seconds", WINDOW_SWEEP, lambda w: evaluation_windows(
            family, per_class, seed, derivatives, w, names, flight_seconds=flights_secs, batches=flights, **kw))
        _drawn(plot_sweep, sweeps["window"], "window_seconds", pdir / "accuracy_vs_window.png", "window (s)",
                   f"accuracy vs window length ({derivatives})")
        try:
            est = simulate(family, per_class, window + 2.0, 100.0, seed + EVAL_SEED_OFFSET, names, air)
            sweeps["rate"] = sweep("telemetry_rate", RATE_SWEEP, lambda r: evaluation_windows(
                family, per_class, seed, "estimated", window, names, grid_rate=clf.rate, telemetry_rate=r,
                loss=loss, batches=est))
            _drawn(plot_sweep, sweeps["rate"], "telemetry_rate", pdir / "accuracy_vs_rate.png", "telemetry rate (Hz)",
                       "accuracy vs telemetry rate (estimated derivatives)")
            sweeps["loss"] = sweep("packet_loss", LOSS_SWEEP, lambda p: evaluation_windows(
                family, per_class, seed, "estimated", window, names, grid_rate=clf.rate, telemetry_rate=tel_rate,
                loss=p, batches=est))
            _drawn(plot_sweep, sweeps["loss"], "packet_loss", pdir / "accuracy_vs_loss.png", "packet loss (fraction)",
                       "accuracy vs packet loss (estimated derivatives)")
        except (ImportError, RuntimeError, ValueError) as exc:
            click.echo(f"telemetry sweeps skipped: {exc}")
        for name, table in sweeps.items():
            click.echo(f"\naccuracy vs {name}:")
            click.echo(table.to_string(index=False))
        out["sweeps"] = {k: v.to_dict(orient="records") for k, v in sweeps.items()}
        click.echo(f"\nplots in {pdir}")
    out["seconds"] = round(time.perf_counter() - t0, 1)
    if json_path:
        with output_errors(json_path):  # the figures are printed above: nothing else is lost
            write_text_atomic(json_path, json.dumps(to_jsonable(out), indent=2))
        wrote(json_path)


def _drawn(draw: Any, *args: Any) -> None:
    """``draw(*args)``, a figure whose path is the last Path among ``args``: a failed write is one line and
    exit 1, and the file written is named on stderr."""
    path = [a for a in args if isinstance(a, Path)][-1]
    with output_errors(path):
        draw(*args)
    wrote(path)

