"""``mavclass train``: fit a PIRNN model from a recipe file (thin wrapper: parse, call the library, print)."""

from __future__ import annotations

import sys

import click

from mavclass.cli.model_outputs import _loss_plot, _save_or_rescue, rate_hint
from mavclass.cli.options import OutputPath, check_wind, wind_option, wrote

__all__ = ["train", "_loss_plot", "_save_or_rescue"]


@click.command("train")
@click.option("--recipe", "recipe", default="default", show_default=True, metavar="FILE|NAME",
              help="Recipe file (.toml or .json: data, training settings, seed; models/recipes/ has the shipped "
                   "models' recipes) or a built-in schedule (default, paper) on the default data.")
@click.option("--family", "families", multiple=True, type=click.Choice(["paper", "missions"]),
              help="Override the recipe's simulated families (repeat for both).")
@click.option("--per-class", default=None, type=click.IntRange(1), help="Override: flights per class and family.")
@click.option("--logs", "logs", multiple=True, type=click.Path(exists=True),
              help="Also train on labelled .tlog / .bin logs or folders of them (labels from HEARTBEAT / firmware).")
@click.option("--manifest", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Also train on the logs of a CSV of file,label rows.")
@click.option("--seed", default=None, type=int, help="Override: seed of data, split and training (recipe default 0).")
@click.option("--budget", default=None, type=click.FloatRange(min=1), help="Override: training time budget, seconds.")
@click.option("--epochs", default=None, type=click.IntRange(1), help="Override: epochs (when there is no budget).")
@click.option("--threads", default=None, type=click.IntRange(1), help="Override: torch threads for training.")
@click.option("--init", "init", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Start from this model file (fine-tune; keeps its normalisation).")
@click.option("--output", "-o", default="model.pt", show_default=True, type=OutputPath(dash=False),
              help="Model file to write (in the current folder unless a path is given).")
@click.option("--plots", default=None, type=OutputPath(folder=True), help="Folder for the loss curve PNG (default: beside --output).")
@wind_option
@click.option("--progress/--no-progress", default=None,
              help="Progress bar on stderr (default: when stderr is a terminal; a pipe gets no redraws).")
@rate_hint("sim_rate (analytic path) or grid_rate (window grid) in the recipe's [data] table")
def train(recipe, families, per_class, logs, manifest, seed, budget, epochs, threads, init, output, plots, wind,
          progress) -> None:
    """Train a PIRNN model and write it (with its training record) to --output."""
    from mavclass.model.modelfile import ModelFileError, load_model
    from mavclass.training.assemble import assemble
    from mavclass.training.pipeline import run_training
    from mavclass.training.plan import load_plan
    from mavclass.training.plots import plot_loss_curves

    try:
        plan = load_plan(recipe)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--recipe") from None
    overrides = {"seed": seed, "budget": budget, "threads": threads, "init": init, "data_families": families or None,
                 "data_per_class": per_class, "data_manifest": manifest, "data_wind": wind,
                 "data_logs": plan.data.logs + tuple(logs) if logs else None}
    plan = plan.with_(**{k: v for k, v in overrides.items() if v is not None})
    if epochs:
        plan = plan.with_(recipe=plan.recipe.with_(epochs=epochs))
    check_wind(plan.data.resolved_families(), plan.data.wind)
    init_bundle = None
    if plan.init:
        try:
            init_bundle = load_model(plan.init)
        except ModelFileError as exc:
            raise click.ClickException(str(exc)) from None
    r, d = plan.recipe, plan.data
    click.echo(f"seed {plan.seed}; recipe {r.name} ({recipe}); derivatives {d.resolved_derivatives()}; "
               f"families {', '.join(d.resolved_families()) or '-'}")
    try:
        data = assemble(d, plan.seed, init_bundle)
    except (ValueError, RuntimeError, OSError) as exc:
        raise click.ClickException(str(exc)) from None
    w = data.windows.windows
    click.echo(f"data: {len(data.windows)} windows of {w.seconds:g} s at {w.rate:g} Hz {data.counts()} "
               f"(prepared in {data.seconds:.1f} s)")
    try:
        run = run_training(data.windows, r, plan.seed, budget=plan.budget, init=init_bundle,
                           progress=sys.stderr.isatty() if progress is None else progress,
                           data_info=data.info, noise_augment=d.noise_augment, threads=plan.threads)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    run.bundle.training["data_seconds"] = round(data.seconds, 1)
    out = _save_or_rescue(run.bundle, output)
    wrote(out, detail=f"{out.stat().st_size / 1e6:.2f} MB" if out.is_file() else "")
    png = _loss_plot(run.history.as_dict(), out, plots, plot_loss_curves)
    click.echo(f"trained {run.history.steps} steps in {run.history.seconds:.1f} s ({run.history.stopped}); "
               f"model {out}, loss curves {png or '-'}")
    if run.test is not None:
        t = run.test
        click.echo(f"held-out test split ({t['windows']} windows): informative accuracy {100 * t['accuracy_informative']:.2f}% "
                   f"(ambiguous {100 * t['ambiguous_share']:.2f}%), paper-style accuracy {100 * t['accuracy_paper_style']:.2f}%")
