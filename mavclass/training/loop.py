"""The one training loop: schedule, validation, early stopping, time budget, progress.

Batches come from :mod:`mavclass.training.batches`, the data from
:mod:`mavclass.training.sequences` (re-exported here for callers of the old layout).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from mavclass.model.features import get_feature_set
from mavclass.model.modelfile import ModelBundle, Normaliser
from mavclass.model.network import PIRNN
from mavclass.training.batches import _Batches, _chunk_starts, _ChunkBatches, hybrid_loss
from mavclass.training.recipes import Recipe
from mavclass.training.sequences import Sequences, fit_normaliser, split_indices, target_weights

__all__ = ["History", "Sequences", "_chunk_starts", "fit_normaliser", "hybrid_loss", "split_indices",
           "target_weights", "train_network"]


@dataclass
class History:
    """Loss curves (per validation pass) and run facts."""

    epoch: list[float] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    seconds: float = 0.0
    steps: int = 0
    stopped: str = ""

    def as_dict(self) -> dict:
        return {"epoch": self.epoch, "train_loss": self.train_loss, "val_loss": self.val_loss, "lr": self.lr,
                "seconds": round(self.seconds, 2), "steps": self.steps, "stopped": self.stopped}


def _lr_factor(recipe: Recipe, frac: float) -> float:
    """Learning-rate multiplier at run fraction ``frac`` in [0, 1]."""
    if recipe.schedule == "three-phase":
        return 1.0 if frac < 0.5 else (0.1 if frac < 0.75 else 0.01)
    if recipe.schedule == "cosine":
        if frac < recipe.warmup:
            return max(frac / recipe.warmup, 0.05)
        f = (frac - recipe.warmup) / max(1e-9, 1.0 - recipe.warmup)
        return 0.02 + 0.98 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, f)))
    raise ValueError(f"unknown schedule {recipe.schedule!r}")


@dataclass
class _EarlyStop:
    """Keeps the best validation weights; says stop after ``checks`` validations without a gain over ``threshold``."""

    checks: float
    threshold: float
    best: float = math.inf
    state: dict[str, torch.Tensor] | None = None
    since: int = 0

    def should_stop(self, val_loss: float, net: PIRNN) -> bool:
        if val_loss < self.best - self.threshold:
            self.best, self.since = val_loss, 0
            self.state = {k: v.clone() for k, v in net.state_dict().items()}
            return False
        self.since += 1
        return self.since >= self.checks


def _set_lr(opt: torch.optim.Optimizer, recipe: Recipe, frac: float) -> float:
    """Apply the schedule's learning rate at run fraction ``frac``; returns it."""
    lr = recipe.lr * _lr_factor(recipe, frac)
    for g in opt.param_groups:
        g["lr"] = lr
    return lr


def _optimiser_step(opt: torch.optim.Optimizer, loss: torch.Tensor) -> float:
    """One Adam step on ``loss``; returns its value."""
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.detach())


def _show_progress(bar: tqdm, step: int, elapsed: float, budget: float | None) -> None:
    """Seconds of the budget, or steps, on the bar (a budget bar redraws every 50 steps only)."""
    if budget:
        bar.n = round(min(elapsed, budget), 1)
        if step % 50 == 0:
            bar.refresh()
    else:
        bar.update(1)


def _validate(net: PIRNN, batches: _Batches) -> float:
    """Validation loss in eval mode (NaN without validation data); leaves the network training."""
    net.eval()
    vl = batches.val_loss(net) if batches.has_val else float("nan")
    net.train()
    return vl


def _fit(net: PIRNN, batches: _Batches, recipe: Recipe, rng: np.random.Generator, budget: float | None,
         progress: bool, desc: str) -> History:
    """The one training loop, whatever the batches: schedule, validation, early stopping, budget, progress.

    Ends with the best validation weights loaded when early stopping is on.
    """
    opt = torch.optim.Adam(net.parameters(), lr=recipe.lr, weight_decay=recipe.weight_decay)
    per_epoch = batches.steps_per_epoch
    total_steps = per_epoch * recipe.epochs
    val_every = max(1, int(round(per_epoch * recipe.validate_every)))
    stopper = (_EarlyStop(recipe.patience / recipe.validate_every, recipe.threshold)
               if recipe.patience and batches.has_val else None)
    hist = History()
    bar = tqdm(total=budget if budget else total_steps, disable=not progress, unit="s" if budget else "step",
               desc=desc, leave=False)
    t0 = time.perf_counter()
    step, running, n_running = 0, 0.0, 0
    while not hist.stopped:
        for batch in batches.epoch(rng):
            elapsed = time.perf_counter() - t0
            frac = elapsed / budget if budget else step / total_steps
            if frac >= 1.0:
                hist.stopped = "budget" if budget else "epochs"
                break
            lr = _set_lr(opt, recipe, frac)
            running += _optimiser_step(opt, batches.loss(net, batch))
            n_running += 1
            step += 1
            _show_progress(bar, step, elapsed, budget)
            if step % val_every == 0:
                vl = _validate(net, batches)
                hist.epoch.append(step / per_epoch)
                hist.train_loss.append(running / max(n_running, 1))
                hist.val_loss.append(vl)
                hist.lr.append(lr)
                running, n_running = 0.0, 0
                bar.set_postfix(train=f"{hist.train_loss[-1]:.4f}", val=f"{vl:.4f}")
                if stopper is not None and stopper.should_stop(vl, net):
                    hist.stopped = f"early stop at epoch {step / per_epoch:.1f}"
                    break
        if step == 0 and not hist.stopped:
            raise ValueError("not enough training data for one batch")
    bar.close()
    if stopper is not None and stopper.state is not None:
        net.load_state_dict(stopper.state)
    net.eval()
    hist.seconds = time.perf_counter() - t0
    hist.steps = step
    return hist


def _starting_point(train: Sequences, recipe: Recipe, class_names: list[str],
                    init: ModelBundle | None) -> tuple[PIRNN, Normaliser, torch.Tensor]:
    """Network, normaliser and target weights: fresh from the recipe, or those of ``init``."""
    fs = get_feature_set(recipe.feature_key)
    if train.x.shape[-1] != fs.n_inputs:
        raise ValueError(f"training inputs have {train.x.shape[-1]} features, {fs.key} has {fs.n_inputs}")
    if init is not None:
        if list(init.class_names) != list(class_names) or init.feature_key != fs.key:
            raise ValueError(
                f"--init model has classes {init.class_names} / features {init.feature_key}, "
                f"this data has {class_names} / {fs.key}"
            )
        return init.network, init.normaliser, init.target_weights.clone()
    net = PIRNN(fs.n_inputs, len(class_names), fs.n_targets, skip=recipe.skip)
    return net, fit_normaliser(train), target_weights(recipe.targets)


def train_network(
    train: Sequences,
    val: Sequences | None,
    recipe: Recipe,
    class_names: list[str],
    window_seconds: float,
    seed: int,
    budget: float | None = None,
    init: ModelBundle | None = None,
    progress: bool = True,
    threads: int = 2,
) -> tuple[ModelBundle, History]:
    """Fit a PIRNN to ``train`` following ``recipe``; returns the model and its loss history.

    With ``budget`` (seconds of training wall time) the schedule is laid over
    the budget and training stops when it is spent; otherwise it runs
    ``recipe.epochs`` epochs. Early stopping follows ``recipe.patience``.
    """
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net, norm, weights = _starting_point(train, recipe, class_names, init)
    net.train()
    chunk = min(recipe.chunk_len, train.x.shape[1])
    batches = _ChunkBatches(train, val, norm, weights, recipe, chunk, seed)
    hist = _fit(net, batches, recipe, rng, budget, progress, f"train {recipe.name}")
    bundle = ModelBundle(
        network=net, normaliser=norm, target_weights=weights, class_names=list(class_names),
        feature_key=get_feature_set(recipe.feature_key).key, window_seconds=float(window_seconds),
        rate=float(train.rate), max_points=recipe.max_points,
        smoothing_seconds=recipe.smoothing_seconds if init is None else init.smoothing_seconds,
    )
    return bundle, hist
