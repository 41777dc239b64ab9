"""Labelling one log: ``label_file``, the unit of work of ``mavclass label`` (:mod:`mavclass.labelling.fleet`).

``label_file`` is a plain function of picklable arguments that never raises,
so the same code runs in-process, in a process pool or on a Dask cluster; it
makes one row per vehicle and one timeline row per window, through the
validity gate and the verdict layer. Torch is imported only when a classifier
is first needed, so a process pool can fork before any torch thread pool exists.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavclass.telemetry.motion import not_wing_borne
from mavclass.telemetry.trim import trim_rows
from mavclass.verdicts.calibration import Calibration
from mavclass.verdicts.evidence import AMBIGUOUS
from mavclass.verdicts.validity import gate_windows, ground_reference, ground_seen
from mavclass.verdicts.verdict import (
    DEFAULT_CONFIG,
    INVALID,
    NOT_AIRCRAFT,
    ROTORCRAFT,
    UNFAMILIAR,
    VTOL,
    VerdictConfig,
    judge_log,
    judge_windows,
)

LOG_SUFFIXES = (".tlog", ".bin", ".ulg")
CHUNK = 512  # windows per classify call: bounds memory on long logs
PATH_POINTS_PER_WINDOW = 20  # positions kept per window for --plot
DEFAULT_HOP = 0.5  # windows overlap by half: each sample seen twice
DEFAULT_GAMMA = 10.0


@dataclass
class LogResult:
    """What labelling one file produced: summary rows, timeline rows, optional flight paths."""

    rows: list[dict[str, Any]]
    timeline: list[dict[str, Any]] = field(default_factory=list)
    paths: list[dict[str, Any]] = field(default_factory=list)  # for --plot


# --- files -------------------------------------------------------------------------------------


def find_logs(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Files as given, folders expanded recursively to their .tlog / .bin / .ulg files, in sorted order.

    A missing path is kept so that it gets its own error row.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in LOG_SUFFIXES))
        else:
            out.append(p)
    seen: set[Path] = set()
    unique = []
    for p in out:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return unique


# --- summaries ---------------------------------------------------------------------------------


def summarise_track(file: str, key: tuple[int, int], declared: str | None, windows: Any, cls: Any,
                    class_names: Sequence[str], keep_path: bool = False, gamma: float = DEFAULT_GAMMA,
                    calibration: Calibration | None = None, track: Any = None,
                    declared_class: str | None = None, config: VerdictConfig = DEFAULT_CONFIG,
                    ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any] | None]:
    """One vehicle's report row, timeline rows and optional flight path, from its classified windows.

    The windows pass the validity gate (:mod:`mavclass.verdicts.validity`, with the track's status and raw
    sample times when ``track`` is given), get their verdicts, and make the vehicle's verdict through
    the same evidence as the live "since seen" column (:mod:`mavclass.verdicts.verdict`).
    """
    n = len(cls.labels)
    gate = gate_windows(windows, track) if n else []
    wing = not_wing_borne(windows.states) if n else None
    verdicts = judge_windows(cls.losses, cls.informative, gate, class_names, gamma, calibration, config, wing)
    manoeuvring = np.asarray(windows.manoeuvring, dtype=bool) if n else np.zeros(0, bool)
    t_start = np.asarray(windows.t_start, dtype=float) if n else np.zeros(0)
    if declared_class is None and declared in class_names:
        declared_class = declared
    trim = (trim_rows(windows.states, windows.derivatives, windows.rate, ground_reference(track),
                      ground_seen(track) is True) if n else None)
    vv, _ = judge_log(verdicts, t_start, windows.seconds if n else 0.0, manoeuvring, class_names, gamma,
                      calibration, declared_class, config, trim)
    valid = np.array([lab != INVALID for lab in verdicts.labels], dtype=bool)
    informative = np.asarray(cls.informative, dtype=bool).reshape(n) & valid
    row: dict[str, Any] = {"file": file, "system_id": int(key[0]), "component_id": int(key[1]),
                           "declared": declared_class, "declared_name": declared,
                           "label": vv.label if n else None, "confidence": vv.confidence}
    for c in class_names:
        row[f"p_{c}"] = vv.probabilities.get(c, math.nan)
    row.update({"windows": n, "informative": int(informative.sum()), "evidence": vv.evidence_windows,
                "manoeuvring": int((informative & manoeuvring).sum())})
    counts = Counter(verdicts.labels)
    for v in share_names(class_names):
        row[f"share_{v}"] = counts.get(v, 0) / n if n else math.nan
    row["mismatch"] = bool(vv.mismatch)
    row["reason"] = vv.reason or None
    row["phases"] = ", ".join(f"{k} {v}" for k, v in sorted(vv.phases.items())) if vv.label == VTOL else None
    fit = vv.trim
    row["roll_trim_deg"] = fit.roll_trim_deg if fit is not None else math.nan
    row["roll_trim_se_deg"] = fit.se_deg if fit is not None else math.nan
    row["heading_spread_deg"] = fit.heading_spread_deg if fit is not None else math.nan
    row["note"] = None if n else "shorter than one window"
    row["error"] = None

    timeline = []
    motion = np.asarray(windows.motion, dtype=float) if n else np.zeros(0)
    spread = np.asarray(windows.spread, dtype=float) if n else np.zeros(0)
    for i in range(n):
        pos = windows.states[i, :, 0:3]
        rec = {"file": file, "system_id": int(key[0]), "component_id": int(key[1]), "window": i,
               "t_start": float(t_start[i]), "t_end": float(t_start[i] + windows.seconds),
               "label": verdicts.labels[i], "confidence": float(verdicts.confidences[i]),
               "informative": bool(informative[i]), "motion": float(motion[i]),
               "horizontal_spread": float(spread[i])}
        for j, c in enumerate(class_names):
            rec[f"p_{c}"] = float(verdicts.probabilities[i, j])
        rec["north"], rec["east"], rec["down"] = (float(v) for v in np.mean(pos, axis=0))
        rec["reason"] = verdicts.reasons[i]
        timeline.append(rec)
    path = None
    if keep_path and n:
        step = max(1, windows.states.shape[1] // PATH_POINTS_PER_WINDOW)
        path = {"file": file, "system_id": int(key[0]), "component_id": int(key[1]),
                "label": list(verdicts.labels),
                "t": [t_start[i] + np.arange(0, windows.states.shape[1], step) / windows.rate for i in range(n)],
                "north": windows.states[:, ::step, 0], "east": windows.states[:, ::step, 1],
                "down": windows.states[:, ::step, 2],
                "origin": _geodetic_origin(track)}
    return row, timeline, path


GEODETIC_SOURCES = ("GLOBAL_POSITION_INT", "POS", "GPS")  # positions made from fixes about track.origin


def _geodetic_origin(track: Any) -> tuple[float, float, float] | None:
    """(lat, lon, alt) of the frame a track's positions are in, when they were made from geodetic fixes
    (an EKF's local frame has an origin of its own: it is not the first fix)."""
    origin = getattr(track, "origin", None)
    return origin if origin and getattr(track, "position_source", "") in GEODETIC_SOURCES else None


def share_names(class_names: Sequence[str]) -> list[str]:
    """Every verdict a window can get, in report order."""
    return [*class_names, ROTORCRAFT, AMBIGUOUS, INVALID, UNFAMILIAR]


def error_row(file: str, reason: str, class_names: Sequence[str] = ()) -> dict[str, Any]:
    """The report row of a file that could not be labelled."""
    row: dict[str, Any] = {"file": file, "system_id": None, "component_id": None, "declared": None,
                           "declared_name": None,
                           "label": None, "confidence": math.nan, "windows": 0, "informative": 0, "manoeuvring": 0}
    for c in class_names:
        row[f"p_{c}"] = math.nan
    row["evidence"] = 0
    for c in share_names(class_names):
        row[f"share_{c}"] = math.nan
    row.update({"mismatch": False, "reason": None, "phases": None, "roll_trim_deg": math.nan,
                "roll_trim_se_deg": math.nan, "heading_spread_deg": math.nan, "note": None, "error": reason})
    return row


# --- workers -----------------------------------------------------------------------------------

_CLASSIFIERS: dict[str | None, Any] = {}


def _classifier(model: str | None) -> Any:
    """One classifier per process and model path (workers reuse it across files).

    One torch thread: per-log batches are small, parallelism comes from
    ``jobs``, and a second intra-op thread spin-waiting on a busy 2-core
    machine made classification up to 10x slower than one thread.
    """
    if model not in _CLASSIFIERS:
        import torch

        from mavclass.model.classifier import Classifier

        torch.set_num_threads(1)
        _CLASSIFIERS[model] = Classifier.load(model, threads=1)
    return _CLASSIFIERS[model]


def _classify_chunked(classifier: Any, windows: Any) -> Any:
    """Classify in chunks of CHUNK windows and join the results field by field."""
    if len(windows) <= CHUNK:
        return classifier.classify(windows)
    parts = [classifier.classify(windows.subset(np.arange(i, min(i + CHUNK, len(windows)))))
             for i in range(0, len(windows), CHUNK)]
    return _JoinedClassification(parts)


class _JoinedClassification:
    """Classification fields of several chunks, concatenated."""

    def __init__(self, parts: list[Any]) -> None:
        self.losses = np.concatenate([np.asarray(p.losses) for p in parts])
        self.probabilities = np.concatenate([np.asarray(p.probabilities) for p in parts])
        self.labels = [lab for p in parts for lab in p.labels]
        self.informative = np.concatenate([np.asarray(p.informative) for p in parts])
        self.reasons = [r for p in parts for r in (p.reasons or [""] * len(p.labels))]


def _describe(exc: BaseException) -> str:
    """A one-line reason for a report row (never a traceback)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    name = type(exc).__name__
    return f"{name}: {text}" if text else name


def _file_reason(file: str, exc: BaseException) -> str:
    """The reason a file could not be read: the reader's own words, without repeating the path."""
    if type(exc).__name__ == "TelemetryFileError":
        text = str(exc).strip()
        for prefix in (f"{file}: ", f"{Path(file)}: "):
            if text.startswith(prefix):
                text = text[len(prefix):]
        return text
    return f"unreadable: {_describe(exc)}"


def label_file(path: str | os.PathLike, model: str | None = None, window: float | None = None,
               hop: float | None = None, keep_path: bool = False,
               config: VerdictConfig = DEFAULT_CONFIG,
               read_log: Callable | None = None, build_windows: Callable | None = None) -> LogResult:
    """Label every vehicle of one log. Never raises: failures become an error row."""
    file = str(path)
    p = Path(file)
    if not p.exists():
        return LogResult([error_row(file, "no such file")])
    if p.is_dir():
        n = len(find_logs([p]))
        return LogResult([error_row(file, f"a folder of {n} log(s): label each file (mavclass label or "
                                    "label_logs reads folders)" if n else "a folder with no .tlog / .bin / .ulg files")])
    try:
        classifier = _classifier(model)
    except Exception as exc:  # noqa: BLE001 - reported on the row
        return LogResult([error_row(file, f"model: {_describe(exc)}")])
    class_names = list(classifier.class_names)
    try:
        if read_log is None:
            read_log = _import_read_log()
        if build_windows is None:
            from mavclass.telemetry.windows import build_windows as _bw
            build_windows = _bw
        tracks = read_log(p)
    except Exception as exc:  # noqa: BLE001 - damaged files are reported, not raised
        return LogResult([error_row(file, _file_reason(file, exc), class_names)])
    if not tracks:
        return LogResult([error_row(file, "no vehicle telemetry found", class_names)])
    seconds = float(window or classifier.window_seconds)
    result = LogResult([])
    for key in sorted(tracks):
        track = tracks[key]
        declared = getattr(track, "declared", None)
        declared_class = _declared_class(track, class_names)
        if not _is_aircraft(track):
            row = error_row(file, None, class_names)
            row.update({"system_id": int(key[0]), "component_id": int(key[1]), "declared_name": declared,
                        "reason": f"{NOT_AIRCRAFT}: it declares {declared}; not classified"})
            result.rows.append(row)
            continue
        try:
            windows = build_windows(track, seconds, classifier.rate, hop=hop if hop else seconds * DEFAULT_HOP)
            if not len(windows):
                windows = _short_log_window(track, seconds, classifier.rate, build_windows)
            if len(windows):
                cls = _classify_chunked(classifier, windows)
            else:
                cls = _EmptyClassification(len(class_names))
            row, timeline, fpath = summarise_track(file, key, declared, windows, cls, class_names, keep_path,
                                                   classifier.gamma, classifier.calibration, track,
                                                   declared_class, config)
            if not len(windows):
                row["label"] = INVALID
                row["reason"] = _short_track_note(track, seconds)
            if getattr(track, "truncated", False):  # the file ends mid-record (telemetry.errors.mark_truncated)
                row["note"] = "truncated" if not row.get("note") else f"truncated; {row['note']}"
                if row["label"] == INVALID and row.get("reason"):
                    row["reason"] = f"truncated (the log ends mid-record); {row['reason']}"
        except Exception as exc:  # noqa: BLE001
            row = error_row(file, f"vehicle {key[0]}/{key[1]}: {_describe(exc)}", class_names)
            row.update({"system_id": int(key[0]), "component_id": int(key[1]),
                        "declared": declared_class, "declared_name": declared})
            timeline, fpath = [], None
        result.rows.append(row)
        result.timeline.extend(timeline)
        if fpath is not None:
            result.paths.append(fpath)
    return result


SHORT_WINDOW_SHARE = 0.5
"""A log whose telemetry never spans one window, but at least this share of one, is judged on one
window as long as its longest span: the missions accuracy hardly moves with the window length
(models/README.md: v2 82.7% at 1 s, 85.7% at 8 s, 84.3% at 10 s)."""


def _short_log_window(track: Any, seconds: float, rate: float, build_windows: Callable) -> Any:
    """One window over the longest common span of a short log, or the empty batch."""
    from mavclass.telemetry.windows import common_spans

    spans = [(hi - lo) / 1000.0 for _, lo, hi in common_spans(track)]
    longest = max(spans, default=0.0)
    if longest < SHORT_WINDOW_SHARE * seconds:
        return build_windows(track, seconds, rate)
    length = np.floor(longest * rate) / rate
    return build_windows(track, length, rate)


def _declared_class(track: Any, class_names: Sequence[str]) -> str | None:
    """The class a vehicle declares (any multirotor: quadcopter; a quadplane: vtol), or None."""
    value = getattr(track, "declared_class", None)
    if isinstance(value, str):
        return value
    declared = getattr(track, "declared", None)
    return declared if declared in class_names else None


def _is_aircraft(track: Any) -> bool:
    """False only for a vehicle that declares a kind that does not fly (rover, boat, submarine...)."""
    try:
        from mavclass.telemetry.declared import is_aircraft
    except ImportError:
        return True
    declared = getattr(track, "declared", None)
    return declared is None or bool(is_aircraft(declared))


def _short_track_note(track: Any, seconds: float) -> str:
    """Why a vehicle has no window: too little telemetry, or samples the Track rejected."""
    note = f"too short: no complete {seconds:g} s window"
    try:
        from mavclass.verdicts.validity import DEFAULT_LIMITS, SPARSE

        if len(track.attitude) and not len(track.position):
            from mavclass.verdicts.validity import NO_POSITION

            return (f"{NO_POSITION}: {len(track.attitude)} attitude samples but no position with a fix "
                    "(no LOCAL_POSITION_NED / EKF position, no GPS fix)")
        rates = [r for r in track.rates().values() if r > 0]
        if rates and min(rates) < DEFAULT_LIMITS.min_rate:
            note = (f"{SPARSE}: {min(rates):.1f} Hz (< {DEFAULT_LIMITS.min_rate:g} Hz), no complete "
                    f"{seconds:g} s window")
        note += f" ({track.duration():.1f} s of position+attitude)"
        dropped = {k: v for k, v in track.dropped.items() if v}
        if dropped:
            note += "; dropped samples: " + ", ".join(f"{k} {v}" for k, v in sorted(dropped.items()))
    except Exception:  # noqa: BLE001 - a note must never fail the row
        pass
    return note


def _import_read_log() -> Callable:
    from mavclass.telemetry.tlog import read_log as rl

    return rl


class _EmptyClassification:
    def __init__(self, n_classes: int) -> None:
        self.losses = np.zeros((0, n_classes))
        self.probabilities = np.zeros((0, n_classes))
        self.labels: list[str] = []
        self.informative = np.zeros(0, dtype=bool)
        self.reasons: list[str] = []
