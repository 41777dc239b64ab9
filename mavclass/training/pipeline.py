"""One training run end to end: split by trajectory, fit, score the held-out split, record it all."""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass

import numpy as np
import torch

from mavclass.model.classifier import Classifier
from mavclass.model.modelfile import ModelBundle
from mavclass.training.evaluation import summarise
from mavclass.training.loop import History, train_network
from mavclass.training.recipes import Recipe
from mavclass.training.sequences import Sequences
from mavclass.training.sources import LabelledWindows, split_by_group


@dataclass
class TrainingRun:
    """The trained model, its loss history and the scores on the held-out test split."""

    bundle: ModelBundle
    history: History
    test: dict | None
    split_sizes: dict


def sequences_of(lw: LabelledWindows, idx: np.ndarray, feature_key: str, smoothing_seconds: float) -> Sequences:
    """Network inputs and targets of the selected windows (smoothed as the classifier will)."""
    w = lw.windows
    return Sequences.from_states(w.states[idx], w.derivatives[idx], lw.labels[idx], w.rate, feature_key,
                                 smoothing_seconds)


def run_training(
    data: LabelledWindows,
    recipe: Recipe,
    seed: int,
    budget: float | None = None,
    init: ModelBundle | None = None,
    progress: bool = True,
    data_info: dict | None = None,
    threads: int = 2,
    noise_augment: tuple[float, float] | None = None,
) -> TrainingRun:
    """Train on ``data`` with ``recipe``; the test split (by trajectory) is scored, never trained on.

    ``noise_augment`` (sx, sd) adds a noisy copy of the training windows
    (doubling them): the paper's kind of Gaussian noise, each window with a
    level drawn uniformly between 0 and (sx, sd), for robustness.
    """
    rng = np.random.default_rng(seed)
    tr, va, te = split_by_group(data, recipe.split, rng)
    smoothing = init.smoothing_seconds if init is not None else recipe.smoothing_seconds
    train_seq = sequences_of(data, tr, recipe.feature_key, smoothing)
    if noise_augment is not None:
        from mavclass.training.noise import add_paper_noise

        level = rng.uniform(0.0, 1.0, len(tr))
        noisy = add_paper_noise(data.windows.subset(tr), level * noise_augment[0], level * noise_augment[1], rng)
        extra = Sequences.from_states(noisy.states, noisy.derivatives, data.labels[tr], data.windows.rate,
                                      recipe.feature_key, smoothing)
        train_seq = Sequences.concat([train_seq, extra])
    val_seq = sequences_of(data, va, recipe.feature_key, smoothing) if len(va) else None
    started = time.time()
    bundle, hist = train_network(train_seq, val_seq, recipe, data.class_names, data.windows.seconds, seed,
                                 budget=budget, init=init, progress=progress, threads=threads)
    test = None
    if len(te):
        test = summarise(Classifier(bundle).classify(data.windows.subset(te)), data.subset(te))
    sizes = {"train_windows": int(len(tr)), "val_windows": int(len(va)), "evaluation_windows": int(len(te)),
             "trajectories": int(len(np.unique(data.groups)))}
    bundle.training = {
        "recipe": recipe.as_dict(),
        "seed": int(seed),
        "budget_seconds": budget,
        "data": dict(data_info or {}, **sizes, noise_augment=list(noise_augment) if noise_augment else None),
        "init": init.training.get("created") if init is not None else None,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "train_seconds": round(hist.seconds, 1),
        "steps": hist.steps,
        "stopped": hist.stopped,
        "history": hist.as_dict(),
        "machine": f"{platform.machine()} {torch.get_num_threads()} threads, torch {torch.__version__}",
        "test_split": None if test is None else {
            k: test[k] for k in ("windows", "accuracy_informative", "ambiguous_share", "accuracy_paper_style")
        },
    }
    return TrainingRun(bundle, hist, test, sizes)
