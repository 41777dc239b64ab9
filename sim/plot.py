"""Figures of simulated trajectories, like the paper's trajectory figure (3-D paths per class).

One row per class: the 3-D path (north, east, altitude up) of a few sample
trajectories, then altitude, speed and attitude against time. matplotlib runs
on the Agg backend, so no display is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import save_figure_atomic
from .dataset import Dataset


def _wrapped_deg(angle: np.ndarray) -> np.ndarray:
    """Angles in degrees wrapped to [-180, 180) (tumbling paper runs wind up without bound)."""
    return np.degrees((angle + np.pi) % (2 * np.pi) - np.pi)


def pick_samples(ds: Dataset, per_class: int = 4) -> dict[str, list[int]]:
    """Indices of up to ``per_class`` trajectories per class, distinct scenarios first (deterministic)."""
    picks: dict[str, list[int]] = {}
    for ci, name in enumerate(ds.class_names):
        idx = np.flatnonzero(ds.labels == ci)
        first: dict[str, int] = {}
        for i in idx:
            first.setdefault(ds.scenarios[i], int(i))
        chosen = list(first.values())[:per_class]
        chosen += [int(i) for i in idx if int(i) not in chosen][: per_class - len(chosen)]
        picks[name] = chosen
    return picks


def plot_dataset(ds: Dataset, path: str | Path, per_class: int = 4) -> Path:
    """Draw sample trajectories of every class in ``ds`` into a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = pick_samples(ds, per_class)
    rows = len(picks)
    fig = plt.figure(figsize=(18, 4.2 * rows))
    t = ds.time
    for r, (name, idx) in enumerate(picks.items()):
        ax3 = fig.add_subplot(rows, 4, 4 * r + 1, projection="3d")
        ax_alt = fig.add_subplot(rows, 4, 4 * r + 2)
        ax_spd = fig.add_subplot(rows, 4, 4 * r + 3)
        ax_att = fig.add_subplot(rows, 4, 4 * r + 4)
        for k, i in enumerate(idx):
            s = np.asarray(ds.states[i], dtype=float)
            color = f"C{k % 10}"
            label = ds.scenarios[i]
            ax3.plot(s[:, 0], s[:, 1], -s[:, 2], color=color, label=label)
            ax3.scatter(s[0, 0], s[0, 1], -s[0, 2], color=color, s=12)
            ax_alt.plot(t, -s[:, 2], color=color, label=label)
            ax_spd.plot(t, np.linalg.norm(s[:, 3:6], axis=1), color=color)
            ax_att.plot(t, _wrapped_deg(s[:, 6]), color=color, linestyle="-")
            ax_att.plot(t, _wrapped_deg(s[:, 7]), color=color, linestyle="--")
        ax3.set_title(f"{name}: 3-D paths")
        ax3.set_xlabel("north (m)")
        ax3.set_ylabel("east (m)")
        ax3.set_zlabel("altitude (m)")
        ax3.legend(fontsize=7, loc="upper left")
        ax_alt.set_title(f"{name}: altitude")
        ax_spd.set_title(f"{name}: ground speed")
        ax_att.set_title(f"{name}: roll (solid), pitch (dashed), wrapped")
        ax_alt.set_ylabel("m")
        ax_spd.set_ylabel("m/s")
        ax_att.set_ylabel("deg")
        for ax in (ax_alt, ax_spd, ax_att):
            ax.set_xlabel("time (s)")
            ax.grid(True, alpha=0.3)
    fig.suptitle(f"mavclass simulated trajectories: family {ds.family!r}, seed {ds.seed}")
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path, dpi=90)  # a failed save leaves the previous PNG in place
    finally:
        plt.close(fig)
