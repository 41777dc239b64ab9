"""Files the model commands write after the work is done (models, loss curves, figures): one-line errors."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import click

from mavclass.cli.options import output_errors, wrote


def _loss_plot(history: dict, out: Path, plots: str | None, draw: Any) -> Path | None:
    """The loss-curve PNG, in ``--plots`` or beside the model; none beside a model written to a device or
    FIFO (that folder, /dev say, is no place for it)."""
    from mavclass.outputs.atomic import writes_through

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

    from mavclass.model.modelfile import save_model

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


def _drawn(draw: Any, *args: Any) -> None:
    """``draw(*args)``, a figure whose path is the last Path among ``args``: a failed write is one line and
    exit 1, and the file written is named on stderr."""
    path = [a for a in args if isinstance(a, Path)][-1]
    with output_errors(path):
        draw(*args)
    wrote(path)


def rate_hint(meanings: str) -> Any:
    """A hidden ``--rate`` that refuses with a one-line hint: it meant more than one thing here."""
    def refuse(ctx: click.Context, param: click.Parameter, value: Any) -> None:
        if value is not None:
            raise click.BadParameter(f"--rate is ambiguous here and was retired: use {meanings}", param_hint="--rate")

    return click.option("--rate", default=None, hidden=True, expose_value=False, callback=refuse)


def evaluation_plots(clf, s, ev, out: dict, pdir: Path) -> dict:
    """The confusion and reliability figures and the three sweeps, drawn and printed; the sweep records."""
    from mavclass.training.eval_run import sweeps
    from mavclass.training.plots import plot_confusion, plot_reliability, plot_sweep

    pdir.mkdir(parents=True, exist_ok=True)
    _drawn(plot_confusion, ev.summary["confusion"], pdir / "confusion.png", f"{s.family}, {s.derivatives}, {s.window:g} s")
    if "reliability" in ev.summary:
        tables = {"windows": ev.summary["reliability"], **({"whole flights": out["flights"]["reliability"]}
                                                          if "flights" in out else {})}
        name = clf.path.name if clf.path else "model"
        _drawn(plot_reliability, tables, pdir / "reliability.png", f"{name}: {s.family}, seed {s.seed}")
    tables, skipped = sweeps(clf, s, ev)
    axes = {"window": ("window_seconds", "window (s)", f"accuracy vs window length ({s.derivatives})"),
            "rate": ("telemetry_rate", "telemetry rate (Hz)", "accuracy vs telemetry rate (estimated derivatives)"),
            "loss": ("packet_loss", "packet loss (fraction)", "accuracy vs packet loss (estimated derivatives)")}
    for key, table in tables.items():
        column, label, title = axes[key]
        _drawn(plot_sweep, table, column, pdir / f"accuracy_vs_{key}.png", label, title)
    if skipped:
        click.echo(f"telemetry sweeps skipped: {skipped}")
    for key, table in tables.items():
        click.echo(f"\naccuracy vs {key}:\n" + table.to_string(index=False))
    click.echo(f"\nplots in {pdir}")
    return {k: v.to_dict(orient="records") for k, v in tables.items()}
