"""The one training loop: early stopping, the best validation weights kept, and seeded determinism."""

import numpy as np
import pytest
import torch

from mavclass.training.batches import _ChunkBatches
from mavclass.training.loop import Sequences, train_network
from mavclass.training.recipes import get_recipe
from mavclass.training.sources import analytic_windows, simulate

torch.set_num_threads(1)
NAMES = ["quadcopter", "fixed-wing", "helicopter"]


@pytest.fixture(scope="module")
def split() -> tuple[Sequences, Sequences]:
    flights = simulate("missions", 3, 4.0, 20.0, 1, NAMES)
    lw = analytic_windows(flights, NAMES)
    seqs = Sequences.from_states(lw.windows.states, lw.windows.derivatives, lw.labels, 20.0, "body-v1")
    half = len(seqs) // 2
    return seqs.subset(np.arange(half)), seqs.subset(np.arange(half, len(seqs)))


def _weights(bundle) -> list[torch.Tensor]:
    return [t.detach().clone() for t in bundle.network.state_dict().values()]


def test_training_stops_early_when_validation_stops_improving(split):
    train, val = split
    # lr 0: the validation loss is flat from the first pass, so patience 2 ends the run at epoch 3 of 50
    recipe = get_recipe("default").with_(batch_samples=256, epochs=50, lr=0.0, patience=2, validate_every=1.0)
    _, hist = train_network(train, val, recipe, NAMES, 4.0, 0, progress=False, threads=1)
    assert hist.stopped == "early stop at epoch 3.0"
    assert len(hist.val_loss) == 3 and hist.val_loss[0] == hist.val_loss[-1]


def test_training_returns_the_best_validation_weights(split):
    train, val = split
    # a far too large learning rate: validation gets worse after the first passes
    recipe = get_recipe("default").with_(batch_samples=256, epochs=12, lr=0.3, patience=3, validate_every=1.0,
                                         schedule="three-phase")
    bundle, hist = train_network(train, val, recipe, NAMES, 4.0, 0, progress=False, threads=1)
    assert min(hist.val_loss) < hist.val_loss[-1]  # the last weights are not the best ones
    chunk = min(recipe.chunk_len, train.x.shape[1])
    scorer = _ChunkBatches(train, val, bundle.normaliser, bundle.target_weights, recipe, chunk, 0)
    assert scorer.val_loss(bundle.network) == pytest.approx(min(hist.val_loss), rel=1e-5)


def test_plain_training_is_deterministic_for_a_seed(split):
    train, val = split
    recipe = get_recipe("default").with_(batch_samples=64, epochs=2, validate_every=0.5)
    runs = [train_network(train, val, recipe, NAMES, 4.0, seed, progress=False, threads=1) for seed in (5, 5, 6)]
    (a, ha), (b, hb), (c, _) = runs
    for wa, wb in zip(_weights(a), _weights(b), strict=True):
        torch.testing.assert_close(wa, wb, rtol=0, atol=0)
    assert ha.train_loss == hb.train_loss and ha.val_loss == hb.val_loss
    assert any(not torch.equal(wa, wc) for wa, wc in zip(_weights(a), _weights(c), strict=True))
