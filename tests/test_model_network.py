"""PIRNN shapes, the residual mixes of Table I, and the hybrid loss on true temporal neighbours."""

import numpy as np
import pytest
import torch

from mavclass.model.network import PIRNN
from mavclass.training.loop import _chunk_starts, hybrid_loss

torch.set_num_threads(1)


def _manual(net: PIRNN, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Table I written out by hand."""
    z = torch.cat([x, torch.nn.functional.one_hot(c, net.n_classes).float()], -1)
    lin = [net.layer1, net.layer2, net.layer3, net.layer4, net.layer5]
    h1 = torch.tanh(lin[0](z))
    if net.skip == "outside":
        h2 = torch.tanh(lin[1](h1)) + h1
        h3 = torch.tanh(lin[2](h2)) + 0.7 * h2 + 0.3 * h1
        h4 = torch.tanh(lin[3](h3)) + h3
        h5 = torch.tanh(lin[4](h4)) + 0.6 * h4 + 0.4 * h1
    else:
        h2 = torch.tanh(lin[1](h1) + h1)
        h3 = torch.tanh(lin[2](h2) + 0.7 * h2 + 0.3 * h1)
        h4 = torch.tanh(lin[3](h3) + h3)
        h5 = torch.tanh(lin[4](h4) + 0.6 * h4 + 0.4 * h1)
    return net.out(0.5 * h5 + 0.3 * h3 + 0.2 * h1)


@pytest.mark.parametrize("skip", ["outside", "inside"])
def test_shapes_and_residual_structure(skip):
    torch.manual_seed(0)
    net = PIRNN(10, 3, 12, skip=skip)
    assert [p.shape for p in net.parameters()][:2] == [torch.Size([128, 13]), torch.Size([128])]
    assert sum(isinstance(m, torch.nn.Linear) for m in net.modules()) == 6
    x = torch.randn(7, 5, 10)
    c = torch.randint(0, 3, (7, 5))
    y = net(x, c)
    assert y.shape == (7, 5, 12)
    torch.testing.assert_close(y, _manual(net, x, c))
    with torch.inference_mode():  # the in-place inference path computes the same
        torch.testing.assert_close(net(x, c), y)
    # all classes in one pass equals one pass per class
    allc = net.forward_all_classes(x)
    assert allc.shape == (7, 5, 3, 12)
    for k in range(3):
        torch.testing.assert_close(allc[..., k, :], net(x, torch.full((7, 5), k)), rtol=1e-5, atol=1e-5)


def test_skip_terms_matter():
    """Removing the mixes changes the output: the residual terms are really there."""
    torch.manual_seed(1)
    net = PIRNN(10, 3)
    x = torch.randn(4, 10)
    c = torch.zeros(4, dtype=torch.long)
    z = torch.cat([x, torch.nn.functional.one_hot(c, 3).float()], -1)
    h = torch.tanh(net.layer1(z))
    for layer in (net.layer2, net.layer3, net.layer4, net.layer5):
        h = torch.tanh(layer(h))
    plain = net.out(h)
    assert not torch.allclose(plain, net(x, c), atol=1e-3)


def test_bad_skip_mode():
    with pytest.raises(ValueError):
        PIRNN(10, 3, skip="sideways")


def test_smoothness_term_uses_temporal_neighbours():
    t = torch.linspace(0, 1, 50)
    pred = torch.stack([torch.sin(2 * t + k) for k in range(12)], -1)[None]  # (1, 50, 12), smooth in time
    target = pred + 0.1
    w = torch.ones(12)
    total, data, smooth = hybrid_loss(pred, target, w)
    perm = torch.randperm(50, generator=torch.Generator().manual_seed(0))
    total_s, data_s, smooth_s = hybrid_loss(pred[:, perm], target[:, perm], w)
    torch.testing.assert_close(data, data_s)  # same samples, same data term
    assert smooth < 0.05 * smooth_s  # neighbours in time differ little; shuffled ones a lot
    torch.testing.assert_close(total, data + 0.2 * smooth)
    assert total_s > total


def test_chunks_are_consecutive_steps_of_one_sequence():
    rng = np.random.default_rng(0)
    starts = _chunk_starts(n_seq=5, length=40, chunk=8, rng=rng)
    assert len(starts) >= 5 * 4
    assert (starts[:, 1] + 8 <= 40).all() and (starts[:, 1] >= 0).all()
    # every sequence is covered by non-overlapping chunks
    for s in range(5):
        t0 = np.sort(starts[starts[:, 0] == s, 1])
        assert (np.diff(t0) == 8).all()


def test_paper_recipe_schedule():
    from mavclass.training.loop import _lr_factor
    from mavclass.training.recipes import get_recipe

    paper = get_recipe("paper")
    assert (paper.batch_samples, paper.epochs, paper.patience, paper.threshold, paper.split) == (256, 100, 30, 1e-5, (0.8, 0.1, 0.1))
    assert [_lr_factor(paper, f) for f in (0.0, 0.49, 0.5, 0.74, 0.75, 0.99)] == [1.0, 1.0, 0.1, 0.1, 0.01, 0.01]
    cos = get_recipe("default")
    assert _lr_factor(cos, 0.5) < _lr_factor(cos, 0.1) and _lr_factor(cos, 1.0) > 0
