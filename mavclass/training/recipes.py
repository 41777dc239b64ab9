"""Training recipes as plain data: the paper's schedule and the faster default.

``paper`` follows the paper (80/10/10 split by trajectory, batch 256, 100
epochs, learning rate constant for the first half then divided by 10 and by
10 again, early stopping patience 30 / threshold 1e-5). The paper does not
give the optimiser or the starting learning rate; Adam at 1e-3 is used.

``default`` is what trained best per CPU second on this project's 2-core
machine: Adam, large batches of short chunks, a cosine schedule laid over the
time budget (or over the epochs when there is no budget).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace


@dataclass(frozen=True)
class Recipe:
    """Hyper-parameters of one training run."""

    name: str
    lr: float
    batch_samples: int  # samples per optimiser step (chunks x chunk_len)
    chunk_len: int  # consecutive time steps of one trajectory per chunk (smoothness neighbours)
    epochs: int
    schedule: str  # "three-phase" | "cosine"
    patience: int = 0  # early stopping in epochs (0: off)
    threshold: float = 1e-5
    warmup: float = 0.02  # share of the run with a linear warm-up (cosine only)
    weight_decay: float = 0.0
    data_weight: float = 1.0
    smooth_weight: float = 0.2
    targets: str = "all"  # "all" 12 targets, or "dynamic" (forces and angular accelerations only)
    feature_key: str = "body-v1"
    skip: str = "outside"
    max_points: int = 64  # samples per window the classifier uses
    smoothing_seconds: float = 0.1  # moving average on windows before the features (train and classify)
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    validate_every: float = 1.0  # epochs between validation passes

    def as_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> Recipe:
        return replace(self, **changes)


RECIPES: dict[str, Recipe] = {
    "paper": Recipe(
        name="paper", lr=1e-3, batch_samples=256, chunk_len=8, epochs=100, schedule="three-phase",
        patience=30, threshold=1e-5,
    ),
    "default": Recipe(
        name="default", lr=3e-3, batch_samples=4096, chunk_len=8, epochs=8, schedule="cosine",
        validate_every=0.5,
    ),
}


def get_recipe(name: str) -> Recipe:
    """The recipe called ``name``."""
    try:
        return RECIPES[name]
    except KeyError:
        raise ValueError(f"unknown recipe {name!r}; known: {', '.join(RECIPES)}") from None
