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
