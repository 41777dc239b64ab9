"""The Python API: read a log, load a model, label a log's vehicles, in three lines.

    import mavclass
    for v in mavclass.label_log("flight.tlog"):
        print(v.system_id, v.declared, v.label, v.confidence, v.reason)

Everything goes through the same readers, window builder, classifier and
verdict layer as ``mavclass label`` (one path: :func:`mavclass.labelling.fleet.label_file`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class VehicleLabel:
    """One vehicle of one log: what it declares, the verdict, and why."""

    file: str
    system_id: int | None
    component_id: int | None
    declared: str | None  # declared class (any multirotor: quadcopter), None when not a class
    declared_name: str | None  # what it declares ("hexarotor", "submarine"...)
    label: str | None  # a class, rotorcraft, ambiguous, invalid, unfamiliar, vtol (None: not an aircraft / unreadable)
    confidence: float | None
    probabilities: dict[str, float] = field(default_factory=dict)  # calibrated, over the evidence windows
    mismatch: bool = False
    reason: str | None = None  # why the label is not a class (as in label's JSON: None or text)
    windows: int = 0
    evidence: int = 0
    error: str | None = None  # why the file could not be labelled (then label is None), as in the JSON
    note: str | None = None  # e.g. why a system is not classified (a ground station, a rover)


def load_model(path: str | os.PathLike | None = None, threads: int | None = None) -> Any:
    """The classifier of a model file (default: the shipped model); see ``Classifier.predict``."""
    from mavclass.model.classifier import Classifier

    return Classifier.load(path, threads)


def read_log(path: str | os.PathLike) -> dict:
    """``{(system id, component id): Track}`` of a .tlog, DataFlash .bin or PX4 .ulg file."""
    from mavclass.telemetry.logfile import read_log as _read

    return _read(path)


def label_log(path: str | os.PathLike, model: str | os.PathLike | None = None) -> list[VehicleLabel]:
    """The verdict of every vehicle of one log, or of every log in a folder (its .tlog / .bin / .ulg
    files, as ``mavclass label`` finds them). Never raises for a bad log: its row carries the error."""
    from mavclass.labelling.fleet import error_row, find_logs, label_file

    model_path = None if model is None else str(model)
    files = find_logs([path]) if os.path.isdir(path) else [path]
    rows = [row for f in files for row in label_file(f, model=model_path).rows]
    if not files:
        rows = [error_row(str(path), "a folder with no .tlog / .bin / .ulg files")]
    out = []
    for row in rows:
        conf = row.get("confidence")
        names = [k[2:] for k in row if k.startswith("p_")]
        probs = {c: float(row[f"p_{c}"]) for c in names
                 if isinstance(row[f"p_{c}"], float) and math.isfinite(row[f"p_{c}"])}
        out.append(VehicleLabel(
            file=str(row["file"]), system_id=row.get("system_id"), component_id=row.get("component_id"),
            declared=row.get("declared"), declared_name=row.get("declared_name"), label=row.get("label"),
            confidence=float(conf) if isinstance(conf, float) and math.isfinite(conf) else None,
            probabilities=probs, mismatch=bool(row.get("mismatch")),
            reason=_text(row.get("reason")), error=_text(row.get("error")), note=_text(row.get("note")),
            windows=int(row.get("windows") or 0), evidence=int(row.get("evidence") or 0)))
    return out


def _text(value: Any) -> str | None:
    """A row's text field as label's JSON has it: None for missing or empty, else the text."""
    return value if isinstance(value, str) and value else None
