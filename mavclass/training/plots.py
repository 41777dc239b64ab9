"""PNG figures: loss curves, confusion matrix, accuracy sweeps (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from mavclass.outputs.atomic import save_figure_atomic  # noqa: E402


def plot_loss_curves(history: dict, path: str | Path) -> Path:
    """Training and validation loss per epoch, and the learning rate, like the paper's Fig. 5."""
    path = Path(path)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(history["epoch"], history["train_loss"], label="train")
    a.plot(history["epoch"], history["val_loss"], label="validation")
    a.set_yscale("log")
    a.set_xlabel("epoch")
    a.set_ylabel("hybrid loss (standardised)")
    a.legend()
    a.set_title("(a) loss")
    b.plot(history["epoch"], history["lr"])
    b.set_yscale("log")
    b.set_xlabel("epoch")
    b.set_ylabel("learning rate")
    b.set_title("(b) learning rate")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)
    return path


def plot_confusion(matrix: pd.DataFrame, path: str | Path, title: str = "confusion matrix") -> Path:
    """Counts with true classes as rows."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    ax.imshow(matrix.values, cmap="Blues")
    ax.set_xticks(range(matrix.shape[1]), matrix.columns, rotation=30, ha="right")
    ax.set_yticks(range(matrix.shape[0]), matrix.index)
    top = matrix.values.max() or 1
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            v = matrix.values[i, j]
            ax.text(j, i, str(v), ha="center", va="center", color="white" if v > top / 2 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)
    return path


def plot_sweep(table: pd.DataFrame, x: str, path: str | Path, xlabel: str, title: str) -> Path:
    """Accuracy (informative and paper-style) against one swept setting."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(table[x], 100 * table["accuracy_informative"], "o-", label="informative windows")
    ax.plot(table[x], 100 * table["accuracy_paper_style"], "s--", label="paper-style (all labelled)")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("accuracy (%)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)
    return path


def plot_reliability(tables: dict[str, dict], path: str | Path, title: str = "reliability") -> Path:
    """Reliability diagram: accuracy against mean confidence per confidence bin, one line per table
    (``mavclass.verdicts.calibration.reliability`` output, e.g. windows and whole flights), the diagonal for reference."""
    fig, ax = plt.subplots(figsize=(5.2, 5))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfectly calibrated")
    for i, (name, rel) in enumerate(tables.items()):
        bins = rel.get("bins", [])
        if not bins:
            continue
        conf = [b["confidence"] for b in bins]
        acc = [b["accuracy"] for b in bins]
        size = [20 + 200 * b["count"] / max(rel.get("count", 1), 1) for b in bins]
        ece = rel.get("expected_calibration_error")
        ax.plot(conf, acc, color=f"C{i}", lw=1.5, label=f"{name} (ECE {ece:.3f}, n {rel.get('count', 0)})")
        ax.scatter(conf, acc, s=size, color=f"C{i}", alpha=0.6)
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("confidence (best class, calibrated)")
    ax.set_ylabel("share right")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path, dpi=110)
    finally:
        plt.close(fig)
