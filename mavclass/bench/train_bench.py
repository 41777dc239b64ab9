"""``mavclass bench train``: the accuracy the default recipe reaches within a training time budget."""

from __future__ import annotations

import time

import click


@click.command("train")
@click.option("--budget", default=60.0, show_default=True, type=click.FloatRange(min=1), help="Training seconds.")
@click.option("--per-class", default=1000, show_default=True, type=click.IntRange(3), help="Training flights per class.")
@click.option("--test-per-class", default=100, show_default=True, type=click.IntRange(1))
@click.option("--recipe", type=click.Choice(["default", "paper"]), default="default", show_default=True)
@click.option("--threads", default=2, show_default=True, type=click.IntRange(1))
@click.option("--seed", default=0, show_default=True, type=int)
def bench_train(budget, per_class, test_per_class, recipe, threads, seed) -> None:
    """Paper protocol (paper family, 100 Hz, analytic derivatives): train for --budget s, test on fresh flights."""
    from mavclass.model.classifier import Classifier
    from mavclass.training.evaluation import evaluate
    from mavclass.training.pipeline import run_training
    from mavclass.training.recipes import get_recipe
    from mavclass.training.sources import (
        EVAL_SEED_OFFSET,
        analytic_windows,
        default_class_names,
        evaluation_windows,
        simulate,
    )

    names = default_class_names()
    t0 = time.perf_counter()
    data = analytic_windows(simulate("paper", per_class, 10.0, 100.0, seed * 1000, names), names)
    prep = time.perf_counter() - t0
    r = get_recipe(recipe).with_(targets="dynamic")
    run = run_training(data, r, seed, budget=budget, progress=False, threads=threads)
    test = evaluation_windows("paper", test_per_class, seed + 1, "analytic", 10.0, names)
    s, _ = evaluate(Classifier(run.bundle, threads=threads), test)
    click.echo(f"data: {len(data)} flights of 10 s at 100 Hz (analytic), simulated in {prep:.1f} s; seed {seed}")
    click.echo(f"trained recipe {r.name} for {run.history.seconds:.1f} s ({run.history.steps} steps, {threads} threads)")
    click.echo(f"fresh test flights (seed {seed + 1}, data seed {seed + 1 + EVAL_SEED_OFFSET}, {len(test)} windows): "
               f"paper-style accuracy {100 * s['accuracy_paper_style']:.2f}% [paper: 96% after 55 min on a GPU; "
               f"target 96% within 60 s: {'met' if s['accuracy_paper_style'] >= 0.96 and budget <= 60 else 'not met'}], "
               f"informative accuracy {100 * s['accuracy_informative']:.2f}% (ambiguous {100 * s['ambiguous_share']:.2f}%)")
