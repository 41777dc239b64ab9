"""``mavclass label``: aggregation over windows (unit, with small fakes) and the real logs in logs/."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from mavclass import labelling
from mavclass.labelling import (
    AMBIGUOUS,
    find_logs,
    label_file,
    summarise_track,
)
from mavclass.windowbatch import WindowBatch

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
REPO = Path(__file__).resolve().parents[1]
LOGS = REPO / "logs"


# --- fakes ------------------------------------------------------------------------------------


@dataclass
class FakeClassification:
    probabilities: np.ndarray
    labels: list[str]
    informative: np.ndarray
    losses: np.ndarray = None
    reasons: list[str] = field(default_factory=list)


def fake_windows(n: int, s: int = 10) -> WindowBatch:
    states = np.zeros((n, s, 12))
    states[..., 0] = np.arange(s)  # moving north
    return WindowBatch(states, np.zeros((n, s, 12)), rate=10.0, t_start=np.arange(n) * 1.0, motion=np.full(n, 5.0))


def fake_cls(labels: list[str], probs: list[list[float]], informative: list[bool]) -> FakeClassification:
    return FakeClassification(np.array(probs, dtype=float), labels, np.array(informative))


class FakeClassifier:
    """Labels a window by the sign of its mean north position (what the fake read_log encodes)."""

    class_names = CLASSES
    window_seconds = 1.0
    rate = 10.0

    def classify(self, windows: WindowBatch) -> FakeClassification:
        idx = np.clip(np.round(windows.states[:, :, 0].mean(axis=1)).astype(int), 0, 2)
        probs = np.full((len(windows), 3), 0.025)
        probs[np.arange(len(windows)), idx] = 0.95
        return fake_cls([CLASSES[i] for i in idx], probs.tolist(), [True] * len(windows))


def fake_read_log(path: Path) -> dict:
    """A 'log' is a text file: one line per vehicle, 'sysid class_index windows declared'."""
    out = {}
    for line in Path(path).read_text().splitlines():
        sysid, cls_index, n, declared = line.split()
        out[(int(sysid), 1)] = (int(cls_index), int(n), None if declared == "-" else declared)
    if not out:
        raise ValueError("empty log")
    return out


def fake_build_windows(track, seconds, rate, hop=None) -> WindowBatch:
    cls_index, n, _ = track
    w = WindowBatch(np.full((n, 10, 12), float(cls_index)), np.zeros((n, 10, 12)), rate, np.arange(n) * seconds, np.full(n, 5.0))
    return w


class _Declared(tuple):
    @property
    def declared(self):
        return self[2]


def _reader(path):
    return {k: _Declared(v) for k, v in fake_read_log(path).items()}


@pytest.fixture
def fake_model(monkeypatch):
    """Registers the fake classifier under a model name in the per-process cache."""
    monkeypatch.setitem(labelling._CLASSIFIERS, "fake-model", FakeClassifier())
    return "fake-model"


# --- aggregation (unit) -------------------------------------------------------------------------


def test_majority_over_informative_windows_and_shares():
    labels = ["quadcopter", "quadcopter", "helicopter", AMBIGUOUS, "helicopter", "helicopter"]
    probs = [[0.9, 0.05, 0.05], [0.8, 0.1, 0.1], [0.2, 0.1, 0.7], [1 / 3] * 3, [0.1, 0.1, 0.8], [0.1, 0.1, 0.8]]
    informative = [True, True, True, False, True, False]  # last helicopter window not informative
    row, timeline, _ = summarise_track("a.tlog", (3, 1), "quadcopter", fake_windows(6), fake_cls(labels, probs, informative), CLASSES)
    # informative votes: quad 2, heli 2 -> tie broken by mean p over informative windows
    # (quad (0.9+0.8+0.2+0.1)/4 = 0.5 > heli (0.05+0.1+0.7+0.8)/4)
    assert row["label"] == "quadcopter"
    assert row["confidence"] == pytest.approx(0.5)
    assert row["windows"] == 6 and row["informative"] == 4
    assert row["share_helicopter"] == pytest.approx(3 / 6)
    assert row["share_ambiguous"] == pytest.approx(1 / 6)
    assert sum(row[f"share_{c}"] for c in [*CLASSES, AMBIGUOUS]) == pytest.approx(1.0)
    assert row["mismatch"] is False
    assert len(timeline) == 6 and timeline[3]["label"] == AMBIGUOUS and timeline[0]["p_quadcopter"] == 0.9


def test_mismatch_needs_a_known_declared_class_and_confidence():
    probs = [[0.02, 0.96, 0.02]] * 3
    cls = fake_cls(["fixed-wing"] * 3, probs, [True] * 3)
    assert summarise_track("f", (1, 1), "quadcopter", fake_windows(3), cls, CLASSES)[0]["mismatch"] is True
    assert summarise_track("f", (1, 1), "fixed-wing", fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    assert summarise_track("f", (1, 1), "generic", fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    assert summarise_track("f", (1, 1), None, fake_windows(3), cls, CLASSES)[0]["mismatch"] is False
    unsure = fake_cls(["fixed-wing"] * 3, [[0.3, 0.6, 0.1]] * 3, [True] * 3)
    assert summarise_track("f", (1, 1), "quadcopter", fake_windows(3), unsure, CLASSES)[0]["mismatch"] is False


def test_only_static_windows_give_ambiguous_and_no_confidence():
    cls = fake_cls([AMBIGUOUS] * 2, [[1 / 3] * 3] * 2, [False, False])
    row, _, _ = summarise_track("f", (1, 1), "quadcopter", fake_windows(2), cls, CLASSES)
    assert row["label"] == AMBIGUOUS and math.isnan(row["confidence"]) and row["mismatch"] is False


def test_find_logs_expands_folders_and_keeps_missing(tmp_path):
    (tmp_path / "sub").mkdir()
    for name in ["b.tlog", "a.BIN", "sub/c.tlog", "notes.txt"]:
        (tmp_path / name).write_bytes(b"x")
    found = find_logs([tmp_path, tmp_path / "missing.tlog", tmp_path / "b.tlog"])
    names = [p.name for p in found]
    assert names == ["a.BIN", "b.tlog", "c.tlog", "missing.tlog"]


def test_files_are_labelled_and_a_bad_one_gets_its_error_row(tmp_path, fake_model):
    good = tmp_path / "good.tlog"
    good.write_text("1 0 4 quadcopter\n2 1 3 quadcopter\n")
    empty = tmp_path / "empty.tlog"
    empty.write_text("")
    res = label_file(good, model=fake_model, read_log=_reader, build_windows=fake_build_windows)
    assert [(r["system_id"], r["label"], r["mismatch"]) for r in res.rows] == [(1, "quadcopter", False), (2, "fixed-wing", True)]
    bad = label_file(empty, model=fake_model, read_log=_reader, build_windows=fake_build_windows)
    assert bad.rows[0]["error"].startswith("unreadable: ValueError: empty log")


# --- real sample logs -------------------------------------------------------------------------
