"""Labelled windows from flight logs (.tlog / .bin) for training.

A vehicle's label is, in order: the manifest's label for its file (CSV rows
``file,label``), else what the vehicle declares (HEARTBEAT type in a .tlog,
firmware / frame messages in a .bin, as read by the telemetry readers).
Vehicles whose label is not one of the model's classes are skipped and
counted. Logs go through the same window builder as live data.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from mavclass.telemetry.tlog import read_log
from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.telemetry.windows import build_windows
from mavclass.training.sources import LabelledWindows, default_class_names

LOG_SUFFIXES = (".tlog", ".bin")


def read_manifest(path: str | Path) -> dict[Path, str]:
    """``file,label`` rows (a header row is allowed); file paths are relative to the manifest."""
    path = Path(path)
    out: dict[Path, str] = {}
    with open(path, newline="") as fh:
        for n, row in enumerate(csv.reader(fh), 1):
            if not row or not row[0].strip() or row[0].strip().startswith("#"):
                continue
            if len(row) < 2:
                raise ValueError(f"{path}:{n}: expected file,label")
            file, label = row[0].strip(), row[1].strip()
            if n == 1 and file.lower() == "file" and label.lower() == "label":
                continue
            fp = Path(file)
            out[(fp if fp.is_absolute() else path.parent / fp).resolve()] = label
    return out


def _log_files(paths: list[str]) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(f for f in p.rglob("*") if f.suffix.lower() in LOG_SUFFIXES)
        else:
            files.append(p)
    return files


def labelled_log_windows(paths: list[str], manifest: str | None, window_seconds: float, rate: float,
                         class_names: list[str] | None = None) -> LabelledWindows:
    """Windows of every labelled vehicle in the logs (one group per vehicle)."""
    names = list(class_names or default_class_names())
    labels_of = read_manifest(manifest) if manifest else {}
    files = _log_files(paths) + [f for f in labels_of if f not in {p.resolve() for p in _log_files(paths)}]
    batches: list[WindowBatch] = []
    labels: list[np.ndarray] = []
    groups: list[np.ndarray] = []
    skipped: dict[str, int] = {}
    group = 0
    for f in files:
        tracks = read_log(f)
        for track in tracks.values():
            label = labels_of.get(f.resolve()) or getattr(track, "declared", None)
            if label not in names:
                skipped[str(label)] = skipped.get(str(label), 0) + 1
                continue
            wb = build_windows(track, window_seconds, rate)
            if len(wb):
                batches.append(wb)
                labels.append(np.full(len(wb), names.index(label)))
                groups.append(np.full(len(wb), group))
            group += 1
    if not batches:
        raise ValueError(f"no labelled windows of {window_seconds:g} s in {len(files)} log file(s)"
                         + (f" (skipped labels: {skipped})" if skipped else ""))
    return LabelledWindows(WindowBatch.concat(batches), np.concatenate(labels), np.concatenate(groups), names,
                           {"logs": [str(f) for f in files], "skipped_vehicles": skipped})
