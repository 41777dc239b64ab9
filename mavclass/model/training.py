"""Training loop: hybrid loss on chunks of consecutive steps of one trajectory.

Every optimiser step sees B chunks of ``chunk_len`` consecutive samples, each
from one trajectory (or window), so the smoothness term
0.2 * mean ||y_hat_{t+1} - y_hat_t||^2 is computed between true temporal
neighbours, never between unrelated shuffled samples. An epoch visits every
non-overlapping chunk once (with a random phase per epoch).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import torch
from tqdm.auto import tqdm

from ..motion import is_informative
from .features import (
    DYNAMIC_TARGETS,
    _rotation_body_to_ned,
    get_feature_set,
    make_inputs_targets,
    smooth_windows,
)
from .losses import CENTRINGS, centre_residuals
from .modelfile import ModelBundle, Normaliser
from .network import PIRNN
from .recipes import Recipe


@dataclass
class Sequences:
    """Trajectories or windows as network inputs/targets: x (M, T, F), y (M, T, 12), labels (M,)."""

    x: np.ndarray
    y: np.ndarray
    labels: np.ndarray
    rate: float
    rot: np.ndarray | None = None  # (M, T, 3, 3) body-to-NED rotations, only for residual centring
    informative: np.ndarray | None = None  # (M,) bool: motion in the data (mavclass.motion), for the ranking term

    @classmethod
    def from_states(cls, states: np.ndarray, derivatives: np.ndarray, labels: np.ndarray, rate: float,
                    feature_key: str, smoothing_seconds: float = 0.0, with_rotations: bool = False) -> Sequences:
        informative = is_informative(states, derivatives)  # judged as the classifier judges a window
        states, derivatives = smooth_windows(states, derivatives, rate, smoothing_seconds)
        x, y = make_inputs_targets(states, derivatives, feature_key)
        rot = None
        if with_rotations:
            rot = np.nan_to_num(_rotation_body_to_ned(states[..., 6], states[..., 7], states[..., 8])).astype(np.float32)
        return cls(x, y, np.asarray(labels, dtype=np.int64), float(rate), rot, informative)

    def __len__(self) -> int:
        return self.x.shape[0]

    def subset(self, idx: np.ndarray) -> Sequences:
        return Sequences(self.x[idx], self.y[idx], self.labels[idx], self.rate,
                         None if self.rot is None else self.rot[idx],
                         None if self.informative is None else self.informative[idx])

    @staticmethod
    def concat(parts: list[Sequences]) -> Sequences:
        rots = [p.rot for p in parts]
        infos = [p.informative for p in parts]
        return Sequences(np.concatenate([p.x for p in parts]), np.concatenate([p.y for p in parts]),
                         np.concatenate([p.labels for p in parts]), parts[0].rate,
                         None if any(r is None for r in rots) else np.concatenate(rots),
                         None if any(i is None for i in infos) else np.concatenate(infos))


def split_indices(labels: np.ndarray, fractions: tuple[float, float, float], rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Train/val/test indices split by trajectory, stratified by class."""
    parts: list[list[np.ndarray]] = [[], [], []]
    for c in np.unique(labels):
        idx = rng.permutation(np.flatnonzero(labels == c))
        n_tr = int(round(fractions[0] * len(idx)))
        n_va = int(round(fractions[1] * len(idx)))
        parts[0].append(idx[:n_tr])
        parts[1].append(idx[n_tr : n_tr + n_va])
        parts[2].append(idx[n_tr + n_va :])
    return tuple(np.sort(np.concatenate(p)) if p else np.zeros(0, int) for p in parts)  # type: ignore[return-value]


def fit_normaliser(seqs: Sequences, kind: str = "standard") -> Normaliser:
    """Per-feature centre and scale over every finite training sample (see :class:`Normaliser`)."""
    def stats(a: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        flat = a.reshape(-1, a.shape[-1]).astype(np.float64)
        ok = np.isfinite(flat).all(1)
        flat = flat[ok]
        if len(flat) > 2_000_000:
            flat = flat[np.random.default_rng(0).choice(len(flat), 2_000_000, replace=False)]
        std = flat.std(0)
        if kind == "robust-asinh":
            centre = np.median(flat, 0)
            q1, q3 = np.percentile(flat, [25, 75], axis=0)
            scale = np.maximum((q3 - q1) / 1.349, 0.05 * std)
        else:
            centre, scale = flat.mean(0), std
        scale = np.where(scale > 1e-6, scale, 1.0)
        return torch.tensor(centre, dtype=torch.float32), torch.tensor(scale, dtype=torch.float32)

    im, isd = stats(seqs.x)
    tm, tsd = stats(seqs.y)
    return Normaliser(im, isd, tm, tsd, kind)


def target_weights(kind: str) -> torch.Tensor:
    """Weights of the 12 targets in losses: 'all' ones, or 'dynamic' (kinematic identities dropped)."""
    w = torch.ones(12)
    if kind == "dynamic":
        w = torch.zeros(12)
        w[list(DYNAMIC_TARGETS)] = 1.0
    elif kind != "all":
        raise ValueError(f"targets must be 'all' or 'dynamic', got {kind!r}")
    return w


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


def _group_starts(n_seq: int, length: int, chunk: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """(n_seq, k) chunk starts per sequence, spread over the whole sequence with a random jitter each."""
    k = max(1, min(k, length // chunk))
    base = np.linspace(0, length - chunk, k)
    half = (length - chunk) / max(k - 1, 1) / 2 if k > 1 else (length - chunk) / 2
    jitter = rng.uniform(-half, half, (n_seq, k))
    starts = np.clip(np.round(base + jitter), 0, length - chunk).astype(np.int64)
    return np.sort(starts, axis=1)


def group_index(starts: np.ndarray, chunk: int) -> np.ndarray:
    """Time indices (n, k * chunk) of the chunks starting at ``starts`` (n, k)."""
    return (starts[:, :, None] + np.arange(chunk)).reshape(len(starts), -1)


def centred_loss(pred: torch.Tensor, target: torch.Tensor, rot: torch.Tensor, target_std: torch.Tensor,
                 weights: torch.Tensor, chunk: int, data_weight: float = 1.0, smooth_weight: float = 0.2,
                 horizontal: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The hybrid loss on groups (G, K * chunk, 12) of K chunks of one window, NED force residuals centred.

    data = weighted mean squared error after :func:`centre_residuals` over each
    group; smooth = 0.2-term along each chunk (true temporal neighbours only).
    """
    w = weights / weights.sum()
    res = centre_residuals(pred - target, rot, target_std, horizontal=horizontal)
    data = ((res**2) * w).sum(-1).mean()
    pc = pred.reshape(pred.shape[0], -1, chunk, pred.shape[-1])
    if chunk > 1:
        smooth = (((pc[..., 1:, :] - pc[..., :-1, :]) ** 2) * w).sum(-1).mean()
    else:
        smooth = pred.new_zeros(())
    return data_weight * data + smooth_weight * smooth, data, smooth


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
    """What differs between plain and centred training: how batches are drawn and scored.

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


def rank_loss(net: PIRNN, x: torch.Tensor, y: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor,
              margin: float) -> torch.Tensor:
    """Hinge on the classifier's own window losses: mean over windows and wrong classes j of
    relu(L_true - L_j + margin).

    ``x``, ``y`` (G, P, F / 12) are P points spread over each of G windows; L_c is the
    weighted mean squared error of class c's prediction over them, as the classifier
    computes it. The regression loss alone never tells a class model to fit another
    class's data badly; this term does, and keeps the argmin rule.
    """
    w = weights / weights.sum()
    pred = net.forward_all_classes(x)  # (G, P, C, 12)
    losses = (((pred - y.unsqueeze(-2)) ** 2) * w).sum(-1).mean(1)  # (G, C)
    n_cls = losses.shape[1]
    true = losses.gather(1, labels[:, None])
    wrong = torch.ones_like(losses, dtype=torch.bool)
    wrong[torch.arange(len(labels)), labels] = False
    return (torch.relu(true - losses + margin) * wrong).sum(1).div(max(n_cls - 1, 1)).mean()


class _RankedBatches:
    """Plain training plus the ranking term: each step also scores ``rank_windows`` whole windows.

    The windows are informative, finite training windows (a static window fits every
    class alike and has nothing to rank); ``centre_chunks`` chunks of ``chunk`` steps
    spread over each, as classification samples a window.
    """

    def __init__(self, inner: _ChunkBatches, train: Sequences, recipe: Recipe, chunk: int) -> None:
        self.inner, self.recipe, self.chunk = inner, recipe, chunk
        informative = np.ones(len(train), bool) if train.informative is None else train.informative
        self.rankable = np.flatnonzero(inner.ok.numpy() & informative)
        if not len(self.rankable):
            raise ValueError("the ranking term needs informative training windows; there are none")
        self.length = train.x.shape[1]
        self.steps_per_epoch, self.has_val = inner.steps_per_epoch, inner.has_val

    def epoch(self, rng: np.random.Generator) -> Iterator[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
        g = min(self.recipe.rank_windows, len(self.rankable))
        order, pos = rng.permutation(self.rankable), 0
        for batch in self.inner.epoch(rng):
            if pos + g > len(order):
                order, pos = rng.permutation(self.rankable), 0
            sel = order[pos : pos + g]
            pos += g
            starts = _group_starts(len(sel), self.length, self.chunk, self.recipe.centre_chunks, rng)  # clamps k
            tt = group_index(starts, self.chunk)
            yield batch, torch.from_numpy(sel)[:, None], torch.from_numpy(tt)

    def loss(self, net: PIRNN, batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor]) -> torch.Tensor:
        chunks, ti, tt = batch
        inner = self.inner
        rank = rank_loss(net, inner.x[ti, tt], inner.y[ti, tt], inner.labels[ti[:, 0]], inner.weights,
                         self.recipe.rank_margin)
        return inner.loss(net, chunks) + self.recipe.rank_weight * rank

    def val_loss(self, net: PIRNN) -> float:
        return self.inner.val_loss(net)


class _GroupBatches:
    """Residual-centred training: each batch is groups of ``k`` chunks spread over one window; the centred loss.

    The centring mean needs a whole window's spread of samples, hence groups
    instead of single chunks.
    """

    def __init__(self, train: Sequences, val: Sequences | None, norm: Normaliser, weights: torch.Tensor,
                 recipe: Recipe, chunk: int, seed: int, centring: str) -> None:
        self.length = train.x.shape[1]
        self.k = max(1, min(recipe.centre_chunks, self.length // chunk))
        self.x, self.y, ok = _finite_normalised(train, norm)
        self.seq_ok = np.flatnonzero(ok.numpy())
        if not len(self.seq_ok):
            raise ValueError("not enough training data for one batch")
        self.n_train = len(train)
        self.groups = min(max(1, recipe.batch_samples // (self.k * chunk)), len(self.seq_ok))
        self.steps_per_epoch = max(1, len(self.seq_ok) // self.groups)
        self.rot = torch.from_numpy(train.rot)
        self.labels = torch.from_numpy(train.labels)
        self.weights, self.recipe, self.chunk = weights, recipe, chunk
        self.sd = norm.target_std
        self.horizontal = centring == "ned-window-h"
        self.val = self._val_groups(val, norm, seed)
        self.has_val = self.val is not None

    def _val_groups(self, val: Sequences | None, norm: Normaliser, seed: int) -> tuple[torch.Tensor, ...] | None:
        """A fixed group per finite validation window (at most 4000): (x, y, labels, rotations)."""
        if val is None or not len(val):
            return None
        vx, vy, vok = _finite_normalised(val, norm)
        vi = np.flatnonzero(vok.numpy())[:4000]
        if not len(vi):
            return None
        starts = _group_starts(len(vi), val.x.shape[1], self.chunk, self.k, np.random.default_rng(seed + 1))
        tt = torch.from_numpy(group_index(starts, self.chunk))
        ti = torch.from_numpy(vi)[:, None]
        return (vx[ti, tt], vy[ti, tt], torch.from_numpy(val.labels[vi])[:, None].expand(-1, tt.shape[1]),
                torch.from_numpy(val.rot)[ti, tt])

    def _score(self, net: PIRNN, x: torch.Tensor, y: torch.Tensor, c: torch.Tensor, rot: torch.Tensor) -> torch.Tensor:
        r = self.recipe
        return centred_loss(net(x, c), y, rot, self.sd, self.weights, self.chunk, r.data_weight, r.smooth_weight,
                            self.horizontal)[0]

    def epoch(self, rng: np.random.Generator) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        order = self.seq_ok[rng.permutation(len(self.seq_ok))]
        starts = _group_starts(self.n_train, self.length, self.chunk, self.k, rng)
        for lo in range(0, len(order) - self.groups + 1, self.groups):
            sel = order[lo : lo + self.groups]
            yield torch.from_numpy(sel)[:, None], torch.from_numpy(group_index(starts[sel], self.chunk))

    def loss(self, net: PIRNN, batch: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        ti, tt = batch
        cb = self.labels[ti].expand(-1, tt.shape[1])
        return self._score(net, self.x[ti, tt], self.y[ti, tt], cb, self.rot[ti, tt])

    def val_loss(self, net: PIRNN) -> float:
        assert self.val is not None
        with torch.inference_mode():
            tot, n = 0.0, 0
            for lo in range(0, self.val[0].shape[0], 512):
                xb, yb, cb, rb = (t[lo : lo + 512] for t in self.val)
                tot += float(self._score(net, xb, yb, cb, rb)) * xb.shape[0]
                n += xb.shape[0]
            return tot / max(n, 1)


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


def _starting_point(train: Sequences, val: Sequences | None, recipe: Recipe, class_names: list[str],
                    init: ModelBundle | None) -> tuple[PIRNN, Normaliser, torch.Tensor, str]:
    """Network, normaliser, target weights and centring: fresh from the recipe, or those of ``init``."""
    fs = get_feature_set(recipe.feature_key)
    if train.x.shape[-1] != fs.n_inputs:
        raise ValueError(f"training inputs have {train.x.shape[-1]} features, {fs.key} has {fs.n_inputs}")
    if init is not None:
        if list(init.class_names) != list(class_names) or init.feature_key != fs.key:
            raise ValueError(
                f"--init model has classes {init.class_names} / features {init.feature_key}, "
                f"this data has {class_names} / {fs.key}"
            )
        net, norm, weights = init.network, init.normaliser, init.target_weights.clone()
    else:
        net = PIRNN(fs.n_inputs, len(class_names), fs.n_targets, skip=recipe.skip)
        norm = fit_normaliser(train, recipe.normaliser)
        weights = target_weights(recipe.targets)
    centring = recipe.centring if init is None else init.centring
    if centring not in CENTRINGS:
        raise ValueError(f"centring must be one of {CENTRINGS}, got {centring!r}")
    if centring != "none":
        if norm.kind != "standard":
            raise ValueError(f"residual centring needs the standard normaliser, not {norm.kind!r}")
        if train.rot is None or (val is not None and len(val) and val.rot is None):
            raise ValueError("residual centring needs Sequences built with_rotations=True")
    return net, norm, weights, centring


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
    ``recipe.epochs`` epochs. Early stopping (``recipe.patience``) applies to
    plain and residual-centred training alike.
    """
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net, norm, weights, centring = _starting_point(train, val, recipe, class_names, init)
    net.train()
    chunk = min(recipe.chunk_len, train.x.shape[1])
    batches: _Batches
    if recipe.rank_weight > 0 and centring != "none":
        raise ValueError("the ranking term (rank_weight) works with plain training only (centring none)")
    if centring == "none":
        batches = _ChunkBatches(train, val, norm, weights, recipe, chunk, seed)
        desc = f"train {recipe.name}"
        if recipe.rank_weight > 0:
            batches = _RankedBatches(batches, train, recipe, chunk)
            desc += f" (ranking x{recipe.rank_weight:g})"
    else:
        batches = _GroupBatches(train, val, norm, weights, recipe, chunk, seed, centring)
        desc = f"train {recipe.name} ({centring})"
    hist = _fit(net, batches, recipe, rng, budget, progress, desc)
    bundle = ModelBundle(
        network=net, normaliser=norm, target_weights=weights, class_names=list(class_names),
        feature_key=get_feature_set(recipe.feature_key).key, window_seconds=float(window_seconds),
        rate=float(train.rate), max_points=recipe.max_points,
        smoothing_seconds=recipe.smoothing_seconds if init is None else init.smoothing_seconds, centring=centring,
    )
    return bundle, hist
