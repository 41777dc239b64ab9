"""The PIRNN of the paper's Table I: five tanh layers of 128 with fixed residual mixes.

Reading of Table I used here (``skip="outside"``, the table taken literally:
the skip terms are added after the activation)::

    h1 = tanh(W1 [x; c])
    h2 = tanh(W2 h1) + h1
    h3 = tanh(W3 h2) + 0.7 h2 + 0.3 h1
    h4 = tanh(W4 h3) + h3
    h5 = tanh(W5 h4) + 0.6 h4 + 0.4 h1
    y  = Wout (0.5 h5 + 0.3 h3 + 0.2 h1)

``skip="inside"`` puts the same terms inside the tanh (as the public reference
code does: h2 = tanh(W2 h1 + h1), ...). Every W has a bias. The reading is
saved in the model file.
"""

from __future__ import annotations

import threading

import torch
from torch import nn

SKIP_MODES = ("outside", "inside")


class PIRNN(nn.Module):
    """f(x, c) -> derivative targets; x are invariant features, c a one-hot class."""

    def __init__(self, n_inputs: int, n_classes: int, n_outputs: int = 12, hidden: int = 128, skip: str = "outside"):
        super().__init__()
        if skip not in SKIP_MODES:
            raise ValueError(f"skip must be one of {SKIP_MODES}, got {skip!r}")
        self.n_inputs, self.n_classes, self.n_outputs, self.hidden, self.skip = n_inputs, n_classes, n_outputs, hidden, skip
        self.layer1 = nn.Linear(n_inputs + n_classes, hidden)
        self.layer2 = nn.Linear(hidden, hidden)
        self.layer3 = nn.Linear(hidden, hidden)
        self.layer4 = nn.Linear(hidden, hidden)
        self.layer5 = nn.Linear(hidden, hidden)
        self.out = nn.Linear(hidden, n_outputs)

    def config(self) -> dict:
        """Constructor arguments, saved in the model file."""
        return {"n_inputs": self.n_inputs, "n_classes": self.n_classes, "n_outputs": self.n_outputs,
                "hidden": self.hidden, "skip": self.skip}

    def _trunk(self, a1: torch.Tensor) -> torch.Tensor:
        """Layers 2..output given the pre-activation of layer 1."""
        if self.skip == "outside" and torch.is_inference_mode_enabled():
            return self._trunk_inplace(a1)
        h1 = torch.tanh(a1)
        if self.skip == "outside":
            h2 = torch.tanh(self.layer2(h1)) + h1
            h3 = torch.tanh(self.layer3(h2)) + 0.7 * h2 + 0.3 * h1
            h4 = torch.tanh(self.layer4(h3)) + h3
            h5 = torch.tanh(self.layer5(h4)) + 0.6 * h4 + 0.4 * h1
        else:
            h2 = torch.tanh(self.layer2(h1) + h1)
            h3 = torch.tanh(self.layer3(h2) + 0.7 * h2 + 0.3 * h1)
            h4 = torch.tanh(self.layer4(h3) + h3)
            h5 = torch.tanh(self.layer5(h4) + 0.6 * h4 + 0.4 * h1)
        return self.out(0.5 * h5 + 0.3 * h3 + 0.2 * h1)

    def _trunk_inplace(self, a1: torch.Tensor) -> torch.Tensor:
        """The same arithmetic as ``_trunk`` ("outside"), with fewer temporaries (inference only)."""
        h1 = torch.tanh(a1)
        h2 = torch.tanh(self.layer2(h1)).add_(h1)
        h3 = torch.tanh(self.layer3(h2)).add_(h2, alpha=0.7).add_(h1, alpha=0.3)
        del h2
        h4 = torch.tanh(self.layer4(h3)).add_(h3)
        mix = h1.mul(0.2).add_(h3, alpha=0.3)
        del h3
        h5 = torch.tanh(self.layer5(h4)).add_(h4, alpha=0.6).add_(h1, alpha=0.4)
        return self.out(mix.add_(h5, alpha=0.5))

    def forward(self, x: torch.Tensor, class_index: torch.Tensor) -> torch.Tensor:
        """Predictions (..., n_outputs) for features x (..., n_inputs) and integer classes (...)."""
        onehot = nn.functional.one_hot(class_index.long(), self.n_classes).to(x.dtype)
        return self._trunk(self.layer1(torch.cat([x, onehot], dim=-1)))

    def forward_all_classes(self, x: torch.Tensor) -> torch.Tensor:
        """Predictions (..., n_classes, n_outputs) for every class in one pass.

        The one-hot part of layer 1 is a column of W1 per class, so the state
        part is computed once and the class columns are added to it.
        """
        w = self.layer1.weight
        a_state = nn.functional.linear(x, w[:, : self.n_inputs], self.layer1.bias)  # (..., H)
        a = a_state.unsqueeze(-2) + w[:, self.n_inputs :].T  # (..., C, H)
        return self._trunk(a)


# Table I's residual mixes ("outside"): h_k = tanh(W_k h_{k-1} + b_k) + sum(coef * h_j), and the output's mix.
_OUTSIDE_SKIPS = ((), ((1.0, 0),), ((0.7, 1), (0.3, 0)), ((1.0, 2),), ((0.6, 3), (0.4, 0)))
_OUTPUT_MIX = ((0.5, 4), (0.3, 2), (0.2, 0))


class AllClassInference:
    """Every class's predictions at once, for inference only, from weights folded once.

    Computes what :meth:`PIRNN.forward_all_classes` computes (to float32
    rounding: ~1e-6 relative), at about two thirds of its cost on a CPU:

    - tanh(z) = 2 sigmoid(2 z) - 1; torch's float32 sigmoid costs half its
      tanh. Each layer stores g_k with h_k = 2 g_k + beta_k (beta_k a
      scalar): the factors 2 and the offsets go into the next layer's weights
      and bias (W h + b = 2W g + (b + beta W 1)), so no pass over the
      activations is added, and the skip mixes are the same additions on g;
    - the class-independent part of layer 1 is one matmul per point; each
      class's one-hot column is added to it;
    - only the ``outputs`` asked for are computed (a loss whose target weight
      is 0 needs no prediction);
    - every activation goes into per-thread buffers reused from call to call
      (no allocation, no page faults), sized by the largest call seen.

    ``skip="inside"`` networks are passed to ``forward_all_classes``. The
    weights are read when the object is built: rebuild it after training.
    """

    def __init__(self, net: PIRNN, outputs: list[int] | None = None):
        self.n_inputs, self.n_classes, self.hidden = net.n_inputs, net.n_classes, net.hidden
        self.outputs = list(range(net.n_outputs)) if outputs is None else [int(i) for i in outputs]
        self.fallback = net if net.skip != "outside" else None
        self._local = threading.local()
        if self.fallback is not None:
            return
        with torch.no_grad():
            lin = [net.layer1, net.layer2, net.layer3, net.layer4, net.layer5]
            w1 = lin[0].weight.double()
            n = self.n_inputs
            # u = sigmoid(2 z) - 1/2 = tanh(z) / 2: every layer reads 2 z, made by doubling its weights
            # (exact), and h = 2 u, made by doubling the next layer's weights again (exact too).
            self.w1 = (2 * w1[:, :n]).T.float().contiguous()  # (F, H)
            self.b1 = (2 * lin[0].bias.double()).float()
            self.class_columns = (2 * w1[:, n:]).T.float().contiguous()  # (C, H)
            self.w = [(4 * layer.weight.double()).T.float().contiguous() for layer in lin[1:]]
            self.b = [(2 * layer.bias.double()).float() for layer in lin[1:]]
            wo, bo = net.out.weight.double()[self.outputs], net.out.bias.double()[self.outputs]
            # mix = 0.5 h5 + 0.3 h3 + 0.2 h1 = 0.6 (u3 + 2/3 u1 + 5/3 u5)
            self.wo = (0.6 * wo).T.float().contiguous()  # (H, K)
            self.bo = bo.float()

    def _buffers(self, rows: int) -> list[torch.Tensor]:
        bufs = getattr(self._local, "bufs", None)
        if bufs is None or bufs[0].shape[0] < rows:
            bufs = self._local.bufs = [torch.empty(rows, self.hidden) for _ in range(4)]
        return [b[:rows] for b in bufs]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Predictions (n, C, K) of the ``outputs`` for normalised float32 inputs x (n, F)."""
        if self.fallback is not None:
            return self.fallback.forward_all_classes(x)[..., self.outputs]
        n, c = x.shape[0], self.n_classes
        rows = n * c
        b0, b1, b2, b3 = self._buffers(rows)
        a = torch.addmm(self.b1, x, self.w1)  # (n, H): the state part of layer 1, once per point
        torch.add(a.unsqueeze(1), self.class_columns, out=b0.view(n, c, self.hidden))
        u1 = b0.sigmoid_().sub_(0.5)
        w2, w3, w4, w5 = self.w
        bb2, bb3, bb4, bb5 = self.b
        u2 = torch.addmm(bb2, u1, w2, out=b1).sigmoid_().sub_(0.5).add_(u1)
        u3 = torch.addmm(bb3, u2, w3, out=b2).sigmoid_().sub_(0.5).add_(u2, alpha=0.7).add_(u1, alpha=0.3)
        u4 = torch.addmm(bb4, u3, w4, out=b1).sigmoid_().sub_(0.5).add_(u3)  # u2 is no longer needed
        u3.add_(u1, alpha=2 / 3)  # only the output mix reads u3 now
        u5 = torch.addmm(bb5, u4, w5, out=b3).sigmoid_().sub_(0.5).add_(u4, alpha=0.6).add_(u1, alpha=0.4)
        mix = u3.add_(u5, alpha=5 / 3)
        return torch.addmm(self.bo, mix, self.wo).view(n, c, len(self.outputs))
