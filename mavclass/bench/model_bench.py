"""``mavclass bench model``: latency of one window and batched throughput of the classifier."""

from __future__ import annotations

import statistics
import time

import click


@click.command("model")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None, help="Model file (default: models/default.pt).")
@click.option("--batch", default=2048, show_default=True, type=click.IntRange(1), help="Windows per batched call.")
@click.option("--repeats", default=50, show_default=True, type=click.IntRange(3), help="Single-window calls to time.")
@click.option("--threads", default=2, show_default=True, type=click.IntRange(1), help="torch threads.")
@click.option("--seed", default=0, show_default=True, type=int)
def bench_model(model_path, batch, repeats, threads, seed) -> None:
    """Median latency of one 10-s window and windows per second in batches (simulated paper flights)."""
    import numpy as np
    import torch

    from ..model.classifier import Classifier
    from ..model.modelfile import ModelFileError
    from ..model.sources import simulate
    from ..windowbatch import WindowBatch

    try:
        clf = Classifier.load(model_path, threads=threads)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    torch.set_num_threads(threads)
    rate = clf.rate
    seconds = 10.0
    per_class = max(1, min(200, batch // len(clf.class_names) + 1))
    flights = simulate("paper", per_class, seconds, rate, seed, clf.class_names)
    states = np.concatenate([b.states for b in flights])
    derivs = np.concatenate([b.derivatives for b in flights])
    reps = int(np.ceil(batch / len(states)))
    big = WindowBatch(np.tile(states, (reps, 1, 1))[:batch], np.tile(derivs, (reps, 1, 1))[:batch], rate)
    one = big.subset(np.arange(1))
    clf.classify(one)
    lat = []
    for _ in range(repeats):
        t = time.perf_counter()
        clf.classify(one)
        lat.append(time.perf_counter() - t)
    clf.classify(big.subset(np.arange(min(64, batch))))
    tput = []
    for _ in range(5):
        t = time.perf_counter()
        clf.classify(big)
        tput.append(batch / (time.perf_counter() - t))
    med = statistics.median(lat) * 1000
    click.echo(f"model {clf.path}: {len(clf.class_names)} classes, window {seconds:g} s at {rate:g} Hz "
               f"({big.states.shape[1]} samples, {clf.bundle.max_points or 'all'} used), {threads} threads")
    click.echo(f"one window: median {med:.2f} ms (p90 {np.percentile(lat, 90) * 1000:.2f} ms) [target <= 5 ms: "
               f"{'met' if med <= 5 else 'MISSED'}]")
    click.echo(f"batched ({batch} windows): median {statistics.median(tput):.0f} windows/s, best {max(tput):.0f} "
               f"of 5 runs [target >= 2000: {'met' if statistics.median(tput) >= 2000 else 'MISSED'} (median)]")
