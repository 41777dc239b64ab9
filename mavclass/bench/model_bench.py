"""``mavclass bench model``: latency of one window and batched throughput of the classifier.

The machine this runs on is often shared, so absolute figures move with the
load: each figure is a median, and the classifier is timed against the
previous implementation (:class:`PreviousClassifier`, kept here as it was
before the folded inference path) in the same run, turn about, so the ratio
holds even when the absolute speed does not.
"""

from __future__ import annotations

import statistics
import time

import click
import numpy as np


def _previous_classifier_type():
    """A Classifier whose losses are computed as before the folded inference path (the baseline)."""
    import torch

    from mavclass.model.classifier import Classifier, _run_passes, sample_indices
    from mavclass.model.features import make_inputs_targets, smooth_windows

    class PreviousClassifier(Classifier):
        """``window_losses`` as it was: PIRNN.forward_all_classes (tanh, every output), np.where copies,
        1024 samples a pass, and a single pass run on the caller's torch threads."""

        rows_per_pass = 1024

        def window_losses(self, states, derivatives, max_points=None, rate=None):
            states, derivatives = np.asarray(states), np.asarray(derivatives)
            n_win, n_samp = states.shape[:2]
            if n_win == 0:
                return np.zeros((0, len(self.bundle.class_names)))
            idx = sample_indices(n_samp, self.bundle.max_points if max_points is None else max_points)
            rate = rate or self.rate
            out = np.empty((n_win, len(self.bundle.class_names)))
            win_per_pass = max(1, self.rows_per_pass // len(idx))

            def one_pass(lo: int) -> None:
                sl = slice(lo, lo + win_per_pass)
                out[sl] = self._previous_pass(states[sl], derivatives[sl], idx, rate)

            starts = range(0, n_win, win_per_pass)
            if min(self.threads, len(starts)) <= 1:
                for lo in starts:
                    one_pass(lo)
            else:
                _run_passes(one_pass, starts, self.threads)
            return out

        def _previous_pass(self, states, derivatives, idx, rate):
            st, de = smooth_windows(states, derivatives, rate, self.bundle.smoothing_seconds, idx)
            x, y = make_inputs_targets(st, de, self.bundle.feature_key)
            valid = np.isfinite(x).all(-1) & np.isfinite(y).all(-1)
            x = np.where(valid[..., None], x, 0.0).astype(np.float32)
            y = np.where(valid[..., None], y, 0.0).astype(np.float32)
            with torch.inference_mode():
                xb = self._norm.inputs(torch.from_numpy(x))
                yb = self._norm.targets(torch.from_numpy(y))
                res = self.network.forward_all_classes(xb) - yb.unsqueeze(-2)
                per_point = (res**2 * self._weights).sum(-1).numpy().astype(np.float64)
            counts = valid.sum(1)
            total = (per_point * valid[..., None]).sum(1)
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(counts[:, None] > 0, total / np.maximum(counts, 1)[:, None], np.nan)

    return PreviousClassifier


def _ratio(new: list[float], old: list[float]) -> tuple[float, float]:
    """(ratio of the medians, median of the turn-about ratios) of two equally long series."""
    return statistics.median(new) / statistics.median(old), statistics.median(a / b for a, b in zip(new, old, strict=True))


@click.command("model")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None, help="Model file (default: models/default.pt).")
@click.option("--batch", default=2048, show_default=True, type=click.IntRange(1), help="Windows per batched call.")
@click.option("--repeats", default=50, show_default=True, type=click.IntRange(3), help="Single-window calls to time.")
@click.option("--runs", default=5, show_default=True, type=click.IntRange(3), help="Batched calls to time.")
@click.option("--threads", default=2, show_default=True, type=click.IntRange(1), help="torch threads.")
@click.option("--baseline/--no-baseline", default=True, show_default=True,
              help="Also time the previous implementation, alternately with the current one, and print the ratio.")
@click.option("--seed", default=0, show_default=True, type=int)
def bench_model(model_path, batch, repeats, runs, threads, baseline, seed) -> None:
    """Median latency of one 10-s window and windows per second in batches (simulated paper flights),
    against the previous implementation in the same run."""
    import torch

    from mavclass.model.classifier import Classifier
    from mavclass.model.modelfile import ModelFileError
    from mavclass.telemetry.windowbatch import WindowBatch
    from mavclass.training.sources import simulate

    try:
        clf = Classifier.load(model_path, threads=threads)
    except ModelFileError as exc:
        raise click.ClickException(str(exc)) from None
    torch.set_num_threads(threads)
    contenders = [("current", clf)]
    if baseline:
        contenders.append(("previous", _previous_classifier_type()(clf.bundle, clf.path, threads)))
    rate = clf.rate
    seconds = 10.0
    per_class = max(1, min(200, batch // len(clf.class_names) + 1))
    flights = simulate("paper", per_class, seconds, rate, seed, clf.class_names)
    states = np.concatenate([b.states for b in flights])
    derivs = np.concatenate([b.derivatives for b in flights])
    reps = int(np.ceil(batch / len(states)))
    big = WindowBatch(np.tile(states, (reps, 1, 1))[:batch], np.tile(derivs, (reps, 1, 1))[:batch], rate)
    one = big.subset(np.arange(1))
    warm = big.subset(np.arange(min(64, batch)))
    lat: dict[str, list[float]] = {name: [] for name, _ in contenders}
    tput: dict[str, list[float]] = {name: [] for name, _ in contenders}
    losses = {}
    for _, c in contenders:
        c.classify(one)
        c.classify(warm)
    for _ in range(repeats):
        for name, c in contenders:
            t = time.perf_counter()
            c.classify(one)
            lat[name].append(time.perf_counter() - t)
    for _ in range(runs):
        for name, c in contenders:
            t = time.perf_counter()
            losses[name] = c.classify(big).losses
            tput[name].append(batch / (time.perf_counter() - t))
    med = statistics.median(lat["current"]) * 1000
    rate_med = statistics.median(tput["current"])
    click.echo(f"model {clf.path}: {len(clf.class_names)} classes, window {seconds:g} s at {rate:g} Hz "
               f"({big.states.shape[1]} samples, {clf.bundle.max_points or 'all'} used), {threads} threads")
    click.echo(f"one window: median {med:.2f} ms (p90 {np.percentile(lat['current'], 90) * 1000:.2f} ms) "
               f"[target <= 5 ms: {'met' if med <= 5 else 'MISSED'}]")
    click.echo(f"batched ({batch} windows): median {rate_med:.0f} windows/s, best {max(tput['current']):.0f} "
               f"of {runs} runs [target >= 2000: {'met' if rate_med >= 2000 else 'MISSED'} (median)]")
    if baseline:
        old_lat, old_rate = lat["previous"], tput["previous"]
        lat_r, lat_pair = _ratio(old_lat, lat["current"])
        tput_r, tput_pair = _ratio(tput["current"], old_rate)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.abs(losses["current"] - losses["previous"]) / np.abs(losses["previous"])
        click.echo(f"previous implementation (timed alternately with the current one in this run): one window median "
                   f"{statistics.median(old_lat) * 1000:.2f} ms, batched median {statistics.median(old_rate):.0f} "
                   f"windows/s")
        click.echo(f"speed-up: batched {tput_r:.2f}x (median of the turn-about ratios {tput_pair:.2f}x), "
                   f"one window {lat_r:.2f}x ({lat_pair:.2f}x); losses agree to {np.nanmedian(rel):.1e} relative "
                   f"(median; largest {np.nanmax(rel):.1e}, at a loss of {losses['previous'].flat[np.nanargmax(rel)]:.2g}, "
                   f"median loss {np.nanmedian(losses['previous']):.2g})")
