"""How training batches are drawn and scored: chunks of consecutive steps of one window, the hybrid loss.

Every optimiser step sees B chunks of ``chunk_len`` consecutive samples, each
from one trajectory (or window), so the smoothness term
0.2 * mean ||y_hat_{t+1} - y_hat_t||^2 is computed between true temporal
neighbours, never between unrelated shuffled samples. An epoch visits every
non-overlapping chunk once (with a random phase per epoch).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol

import numpy as np
import torch

from mavclass.model.modelfile import Normaliser
from mavclass.model.network import PIRNN
from mavclass.training.recipes import Recipe
from mavclass.training.sequences import Sequences


def hybrid_loss(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor,
                data_weight: float = 1.0, smooth_weight: float = 0.2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(total, data, smooth) for chunks (B, L, 12) of consecutive steps; weights (12,) sum-normalised.

    data = mean over steps of the weighted mean squared error; smooth = the
    same of y_hat_{t+1} - y_hat_t along each chunk's time axis.
    """
    w = weights / weights.sum()
    data = (((pred - target) ** 2) * w).sum(-1).mean()
    if pred.shape[-2] > 1:
        smooth = (((pred[..., 1:, :] - pred[..., :-1, :]) ** 2) * w).sum(-1).mean()
    else:
        smooth = pred.new_zeros(())
    return data_weight * data + smooth_weight * smooth, data, smooth


def _chunk_starts(n_seq: int, length: int, chunk: int, rng: np.random.Generator) -> np.ndarray:
    """All non-overlapping chunk starts (seq, t0), shuffled, with a random phase."""
    phase = int(rng.integers(0, max(1, length - chunk * (length // chunk) + 1)))
    t0 = np.arange(phase, length - chunk + 1, chunk)
    grid = np.stack(np.meshgrid(np.arange(n_seq), t0, indexing="ij"), -1).reshape(-1, 2)
    return grid[rng.permutation(len(grid))]


def _eval_loss(net: PIRNN, xv: torch.Tensor, yv: torch.Tensor, lv: torch.Tensor, weights: torch.Tensor,
               recipe: Recipe) -> float:
    with torch.inference_mode():
        total = 0.0
        n = 0
        for lo in range(0, xv.shape[0], 4096):
            pred = net(xv[lo : lo + 4096], lv[lo : lo + 4096, None].expand(-1, xv.shape[1]))
            loss, _, _ = hybrid_loss(pred, yv[lo : lo + 4096], weights, recipe.data_weight, recipe.smooth_weight)
            total += float(loss) * pred.shape[0]
            n += pred.shape[0]
        return total / max(n, 1)


def _fixed_chunks(seqs: Sequences, norm: Normaliser, chunk: int, limit: int, rng: np.random.Generator
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A fixed sample of validation chunks, normalised, with NaN chunks removed."""
    starts = _chunk_starts(len(seqs), seqs.x.shape[1], chunk, rng)[:limit]
    ar = np.arange(chunk)
    x = seqs.x[starts[:, :1], starts[:, 1:] + ar]
    y = seqs.y[starts[:, :1], starts[:, 1:] + ar]
    ok = np.isfinite(x).all((1, 2)) & np.isfinite(y).all((1, 2))
    xt = norm.inputs(torch.from_numpy(x[ok]))
    yt = norm.targets(torch.from_numpy(y[ok]))
    return xt, yt, torch.from_numpy(seqs.labels[starts[ok, 0]])


def _finite_normalised(seqs: Sequences, norm: Normaliser) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Normalised inputs and targets with NaNs zeroed, and which sequences were finite throughout.

    Batches are drawn only from finite sequences; zeroing keeps the indexing cheap.
    """
    x = norm.inputs(torch.from_numpy(seqs.x))
    y = norm.targets(torch.from_numpy(seqs.y))
    ok = torch.isfinite(x).flatten(1).all(1) & torch.isfinite(y).flatten(1).all(1)
    return torch.nan_to_num(x), torch.nan_to_num(y), ok


class _Batches(Protocol):
    """How batches are drawn and scored (one kind today, :class:`_ChunkBatches`).

    Everything else (schedule, validation, history, early stopping, budget,
    progress) lives once, in :func:`_fit`.
    """

    steps_per_epoch: int
    has_val: bool

    def epoch(self, rng: np.random.Generator) -> Iterator[Any]:
        """The batches of one epoch; draws from ``rng`` as soon as iteration starts."""
        ...

    def loss(self, net: PIRNN, batch: Any) -> torch.Tensor:
        """Training loss of one batch (with grad)."""
        ...

    def val_loss(self, net: PIRNN) -> float:
        """Loss on the fixed validation sample (only called when ``has_val``)."""
        ...


class _ChunkBatches:
    """Plain training: each batch is single chunks of ``chunk`` consecutive steps; the hybrid loss."""

    def __init__(self, train: Sequences, val: Sequences | None, norm: Normaliser, weights: torch.Tensor,
                 recipe: Recipe, chunk: int, seed: int) -> None:
        self.x, self.y, self.ok = _finite_normalised(train, norm)
        self.labels = torch.from_numpy(train.labels)
        self.weights, self.recipe, self.chunk = weights, recipe, chunk
        self.shape = (len(train), train.x.shape[1])
        n_chunks_epoch = len(train) * (train.x.shape[1] // chunk)
        # small data: one smaller batch per epoch
        self.per_batch = max(1, min(recipe.batch_samples // chunk, n_chunks_epoch))
        self.steps_per_epoch = max(1, n_chunks_epoch // self.per_batch)
        self.val = (_fixed_chunks(val, norm, chunk, 20000, np.random.default_rng(seed + 1))
                    if val is not None and len(val) else None)
        self.has_val = self.val is not None
        self._ar = torch.arange(chunk)

    def epoch(self, rng: np.random.Generator) -> Iterator[torch.Tensor]:
        starts = torch.from_numpy(_chunk_starts(*self.shape, self.chunk, rng))
        starts = starts[self.ok[starts[:, 0]]]
        for lo in range(0, len(starts) - self.per_batch + 1, self.per_batch):
            yield starts[lo : lo + self.per_batch]

    def loss(self, net: PIRNN, batch: torch.Tensor) -> torch.Tensor:
        ti, tt = batch[:, :1], batch[:, 1:] + self._ar
        cb = self.labels[batch[:, 0]][:, None].expand(-1, self.chunk)
        r = self.recipe
        return hybrid_loss(net(self.x[ti, tt], cb), self.y[ti, tt], self.weights, r.data_weight, r.smooth_weight)[0]

    def val_loss(self, net: PIRNN) -> float:
        assert self.val is not None
        return _eval_loss(net, *self.val, self.weights, self.recipe)
