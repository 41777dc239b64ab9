"""``mavclass label LOG...``: thin wrapper over :func:`mavclass.labelling.fleet.label_logs`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from mavclass.cli.options import (
    OutputPath,
    origin_option,
    output_errors,
    table_width,
    use_color,
    wrote,
)
from mavclass.outputs.atomic import write_text_atomic


@click.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="Output format of the per-log, per-vehicle report (stdout).")
@click.option("--model", type=click.Path(dir_okay=False), default=None, help="Model file (default: the shipped model).")
@click.option("--window", type=float, default=None, help="Window length in seconds (default: the model's).")
@click.option("--hop", type=float, default=None, help="Seconds between window starts (default: half a window).")
@click.option("--timeline", type=OutputPath(), default=None, help="Write one CSV row per window here.")
@click.option("--plot", type=OutputPath(), default=None, help="PNG: flight paths by label and confidences over time.")
@click.option("--report", "report_html", type=OutputPath(dash=False), default=None, metavar="FILE.html",
              help="One self-contained HTML page (opens offline): per log and vehicle the verdict and why, "
                   "the track, the window timeline and probabilities; with --truth the fleet's scores.")
@click.option("--jobs", "-j", type=click.IntRange(min=0), default=0,
              help="Worker processes (default 0: one per core, at most one per log; 1: in this process).")
@click.option("--dask", "dask_address", default=None, metavar="ADDRESS", help="Run on a Dask distributed scheduler (tcp://host:8786).")
@click.option("--truth", type=click.Path(dir_okay=False, path_type=str), default=None,
              help="CSV of file,class[,flight] rows: score the fleet (accuracy, confident errors, false MISMATCH, "
                   "shares of invalid / unfamiliar / rotorcraft verdicts) after the report.")
@click.option("--score-json", type=OutputPath(), default=None, help="With --truth: write the scores here (JSON).")
@click.option("--progress/--no-progress", default=None, help="Progress bar on stderr (default: when it is a terminal).")
@click.option("--geojson", type=OutputPath(), default=None,
              help="Write the flight paths as GeoJSON: a line per window, coloured and named by its verdict.")
@click.option("--kml", type=OutputPath(), default=None, help="Write the same flight paths as KML (Google Earth).")
@click.option("--origin", default=None, metavar="LAT,LON[,ALT]", callback=origin_option,
              help="With --geojson / --kml: where a log's local frame lies when the log has no geodetic position.")
def label(logs: tuple[str, ...], fmt: str, model: str | None, window: float | None, hop: float | None,
          timeline: str | None, plot: str | None, jobs: int, dask_address: str | None, truth: str | None,
          score_json: str | None, progress: bool | None, report_html: str | None = None,
          geojson: str | None = None, kml: str | None = None,
          origin: tuple[float, float, float] | None = None) -> None:
    """Label the vehicles in .tlog / .bin / .ulg LOGS (files or folders): one row per log and vehicle.

    Each vehicle gets one verdict: a class (quadcopter = any multirotor, fixed-wing, helicopter),
    rotorcraft (not fixed-wing, quadcopter vs helicopter unresolved), ambiguous (no motion), invalid
    (not flight data: the reason says why), unfamiliar (no class's dynamics fit) or vtol (fixed-wing
    and rotorcraft phases). MISMATCH: a confident verdict contradicts the declared type.

    Exit status 1 when any file could not be read (its row says why); 130 after Ctrl-C, with the logs
    labelled so far written.
    """
    from mavclass.labelling.fleet import (
        LabelInterrupted,
        format_table,
        label_logs,
        plot_report,
        report_records,
    )
    from mavclass.labelling.report import csv_text

    if model is not None and not Path(model).is_file():
        raise click.ClickException(f"model file not found: {model}")
    if not dask_address:  # fail fast on a bad model (a Dask cluster loads it where it runs)
        from mavclass.labelling.fleet import _classifier

        try:
            _classifier(model)
        except Exception as exc:  # noqa: BLE001 - ModelFileError names the file; anything else too
            raise click.ClickException(str(exc) if type(exc).__name__ == "ModelFileError"
                                       else f"cannot load model {model or '(default)'}: {exc}") from None
    if window is not None and window <= 0:
        raise click.BadParameter("must be > 0", param_hint="--window")
    if hop is not None and hop <= 0:
        raise click.BadParameter("must be > 0", param_hint="--hop")
    truth_rows = None
    if truth is not None:
        from mavclass.labelling.scoring import TruthFileError, read_truth

        try:
            truth_rows = read_truth(truth)
        except TruthFileError as exc:
            raise click.BadParameter(str(exc), param_hint="--truth") from None
    elif score_json is not None:
        raise click.BadParameter("needs --truth", param_hint="--score-json")
    interrupted = None
    try:
        report = label_logs(logs, model=model, jobs=jobs, dask=dask_address, window=window, hop=hop,
                            keep_path=any(p is not None for p in (plot, report_html, geojson, kml)),
                            progress=progress)
    except OSError as exc:  # e.g. a Dask scheduler that cannot be reached
        raise click.ClickException(f"{type(exc).__name__}: {exc}") from None
    except LabelInterrupted as exc:  # Ctrl-C: the logs done are written as usual, then exit 130
        report, interrupted = exc.report, exc
    if interrupted is not None and report.rows.empty:
        raise SystemExit(130)
    if report.rows.empty:
        raise click.ClickException("no .tlog, .bin or .ulg files found")
    if fmt == "json":
        click.echo(json.dumps(report_records(report), indent=2, allow_nan=False))
    elif fmt == "csv":
        click.echo(csv_text(report.rows), nl=False)
    else:
        tty = sys.stdout.isatty()
        click.echo(format_table(report, table_width(tty), color=use_color(tty)))
    # the report is on stdout already: a failed extra file loses nothing else
    if timeline:
        with output_errors(timeline):
            write_text_atomic(timeline, csv_text(report.timeline), newline="")
        wrote(timeline, lines=len(report.timeline) + 1)
    if plot:
        with output_errors(plot):
            plot_report(report, plot)
        wrote(plot)
    score = None
    if truth_rows is not None:
        score = _score(report, truth_rows, score_json, err=fmt != "table", roots=logs)
    if geojson or kml:
        from mavclass.labelling.geo_export import write_geo

        with output_errors(geojson or kml):
            doc = write_geo(report, geojson, kml, origin)
        for path in (p for p in (geojson, kml) if p):
            wrote(path, detail=f"{len(doc.features)} windows")
        for why in doc.skipped:
            click.echo(f"mavclass label: not on the map: {why}", err=True)
    if report_html:
        from mavclass.web.report import write_report

        with output_errors(report_html):
            write_report(report, report_html, score)
        wrote(report_html)
    if interrupted is not None:
        click.echo(f"mavclass label: interrupted: {report.rows['file'].nunique()} of {interrupted.total} "
                   "log(s) labelled, written above (exit status 130)", err=True)
        sys.exit(130)
    if report.failed:
        from mavclass.labelling.report import failed_files

        bad = failed_files(report)
        click.echo(f"mavclass label: {len(bad)} of {report.rows['file'].nunique()} file(s) could not be read "
                   "(exit status 1; the others are labelled above):", err=True)
        for name, error in bad:
            click.echo(f"  {name}: {error}", err=True)
        sys.exit(1)


def _score(report, truth_rows: dict, score_json: str | None, err: bool, roots: tuple[str, ...] = ()) -> dict:
    """Print the fleet's scores (on stderr when stdout carries CSV / JSON) and write them as JSON."""
    from mavclass.labelling.scoring import format_score, score_report
    from mavclass.outputs.jsonable import to_jsonable

    score = score_report(report.rows, truth_rows, report.class_names, roots=roots)
    click.echo(("\n" if not err else "") + format_score(score), err=err)
    if score_json:
        doc = json.dumps(to_jsonable(score), indent=2, allow_nan=False)
        with output_errors(score_json):
            write_text_atomic(score_json, doc + "\n")
        wrote(score_json)
    return score
