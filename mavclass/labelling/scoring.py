"""Scoring a labelled fleet: how the tool does on a user's own logs (``mavclass label DIR --truth FILE.csv``).

The truth file has a row per log: ``file`` (its path in the labelled folder, or a base name that only
one log has) and ``class`` (a class name, ``vtol`` or ``not-aircraft``; anything else is refused with
the accepted list), and optionally ``flight`` (yes / no / partly / unknown). A log's verdict is the one of its vehicle with the most
windows (ground stations, cameras and stray components add rows of their own).

- right: the verdict is the true class, or ``rotorcraft`` for a true multirotor or helicopter
  (right at the coarse level; a fixed-wing or helicopter verdict for a multirotor is wrong);
- confident error: any row whose verdict says something false at >= the confident level (docs/verdicts.md,
  "Confident errors": another class, or ``rotorcraft`` for a true fixed-wing or non-aircraft);
- false MISMATCH: any row flagged while its declared class is the true one;
- no flight: a log marked ``flight = no`` must get no class and no ``rotorcraft`` (it has a reason instead).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from mavclass.verdicts.verdict import (
    DEFAULT_CONFIG,
    ROTORCRAFT,
    VTOL,
    VerdictConfig,
    is_confident_error,
)

TRUTH_COLUMNS = ("file", "class")


class TruthFileError(ValueError):
    """A truth CSV that cannot be used; the message says why."""


TRUTH_CLASSES = ("quadcopter", "fixed-wing", "helicopter", "vtol", "not-aircraft")  # what ``class`` may say
FLIGHT_VALUES = ("yes", "no", "partly", "unknown", "")
# what a true VTOL may honestly declare: a MISMATCH against these is false (ArduPlane 4.0 declares its
# quadplanes fixed-wing; a VTOL hovers as a multirotor)
VTOL_DECLARES = ("fixed-wing", "quadcopter", VTOL)


def truth_key(file: str) -> str:
    """A truth row's ``file`` as a comparable path: forward slashes, no ``./`` or empty parts."""
    parts = [p for p in file.strip().replace("\\", "/").split("/") if p not in ("", ".")]
    return ("/" if file.strip().startswith(("/", "\\")) else "") + "/".join(parts)


def read_truth(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """``{file as written (see truth_key): row}`` from a CSV with at least the columns ``file`` and ``class``.

    Rejected with the reason (TruthFileError): a missing column, an unknown class or flight value (the
    accepted ones are named), a file listed twice; a typo must not silently score as a wrong verdict.
    """
    rows: dict[str, dict[str, str]] = {}
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in TRUTH_COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise TruthFileError(f"{path}: needs the columns {', '.join(TRUTH_COLUMNS)} "
                                     f"(missing {', '.join(missing)})")
            for r in reader:
                row = {k: (v or "").strip() for k, v in r.items() if isinstance(k, str) and k}
                where = f"{path}, line {reader.line_num}"
                key = truth_key(row["file"])
                if not key:
                    raise TruthFileError(f"{where}: no file name")
                if row["class"] not in TRUTH_CLASSES:
                    raise TruthFileError(f"{where}: unknown class {row['class']!r} "
                                         f"(accepted: {', '.join(TRUTH_CLASSES)})")
                if row.setdefault("flight", "").lower() not in FLIGHT_VALUES:
                    raise TruthFileError(f"{where}: unknown flight {row['flight']!r} "
                                         f"(accepted: {', '.join(v for v in FLIGHT_VALUES if v)} or empty)")
                if key in rows:
                    raise TruthFileError(f"{where}: {row['file']} is listed twice")
                rows[key] = row
    except OSError as exc:
        raise TruthFileError(f"{path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise TruthFileError(f"{path}: not a readable CSV ({exc})") from None
    return rows


@dataclass
class TruthMatch:
    """Which labelled log each truth row names (``{log file: truth key}``), and what matched nothing."""

    by_file: dict[str, str]
    rows_without_log: list[str]  # truth keys, each with why when it named several logs
    logs_without_row: list[str]  # labelled files (as in the report)


def _relative(file: str, roots: Sequence[str]) -> str | None:
    """``file`` relative to the labelled folder it was found in (None when given as a file)."""
    path = os.path.abspath(file)
    for root in roots:
        base = os.path.abspath(root)
        if base != path and os.path.commonpath([base, path]) == base:
            return Path(os.path.relpath(path, base)).as_posix()
    return None


def match_truth(files: Sequence[str], truth: dict[str, dict[str, str]],
                roots: Sequence[str] = ()) -> TruthMatch:
    """Match truth rows to labelled logs by path, never by a base name that two logs share.

    A row names the log whose path relative to its labelled folder (``roots``) is the row's ``file``;
    else the one log whose path ends with it (a base name, ``flight1/mav.tlog``, an absolute path).
    A row that fits several logs matches none and is reported, as is a log that two rows name.
    """
    files = list(dict.fromkeys(str(f) for f in files))
    rel = {f: _relative(f, roots) for f in files}
    parts = {f: Path(os.path.abspath(f)).parts for f in files}
    claims: dict[str, list[str]] = {}
    unmatched: list[str] = []
    for key in truth:
        exact = [f for f in files if rel[f] == key]
        if not exact:
            want = Path(key).parts
            exact = [f for f in files if len(parts[f]) >= len(want) and parts[f][-len(want):] == want]
        if len(exact) == 1:
            claims.setdefault(exact[0], []).append(key)
        elif exact:
            unmatched.append(f"{key} (names {len(exact)} logs: give its path in the folder)")
        else:
            unmatched.append(key)
    by_file = {}
    for f, keys in claims.items():
        best = max(keys, key=lambda k: (k == rel[f], len(Path(k).parts)))
        by_file[f] = best
        unmatched += [f"{k} (the log {best} names)" for k in keys if k != best]
    without = [rel[f] or f for f in files if f not in by_file]
    return TruthMatch(by_file, unmatched, without)


def _text(value: Any) -> str | None:
    """A report cell as text, None for empty cells (pandas stores them as NaN)."""
    return value if isinstance(value, str) and value else None


def _right(label: Any, truth: str, class_names: list[str], config: VerdictConfig) -> bool:
    if label == truth:
        return True
    return label == ROTORCRAFT and truth in config.rotorcraft


def score_report(rows: pd.DataFrame, truth: dict[str, dict[str, str]], class_names: list[str],
                 config: VerdictConfig = DEFAULT_CONFIG, roots: Sequence[str] = ()) -> dict[str, Any]:
    """The fleet's scores (see the module docstring) and one line per scored log.

    ``roots``: the folders that were labelled, so that a row's ``file`` is matched on the path relative to
    them (:func:`match_truth`); rows and logs that matched nothing are listed, not silently dropped.
    """
    per_log, false_mm, confident_err = [], [], []
    files = [str(f) for f in rows["file"]]
    match = match_truth(files, truth, roots)
    for path, group in rows.groupby(rows["file"].map(str), sort=False):
        file = match.by_file.get(path)
        if file is None:
            continue
        t = truth[file]
        true_class = t.get("class", "")
        main = group.sort_values("windows", ascending=False, kind="stable").iloc[0]
        label = main["label"] if isinstance(main["label"], str) else None
        for _, r in group.iterrows():
            lab, conf = r["label"], r["confidence"]
            if is_confident_error(_text(lab), conf if isinstance(conf, float) else None, true_class, config):
                confident_err.append(file)
            if bool(r["mismatch"]) and (r["declared"] == true_class
                                        or (true_class == VTOL and r["declared"] in VTOL_DECLARES)):
                false_mm.append(file)
        flight = t.get("flight", "").lower()
        gives_class = label in class_names or label == ROTORCRAFT
        per_log.append({"file": file, "path": path, "class": true_class, "flight": flight, "label": label,
                        "confidence": None if pd.isna(main["confidence"]) else float(main["confidence"]),
                        "right": _right(label, true_class, class_names, config),
                        "no_class_without_flight": (not gives_class) if flight == "no" else None,
                        "reason": _text(main.get("error")) or _text(main.get("reason"))})
    logs = pd.DataFrame(per_log)
    flown = logs[logs["flight"] == "yes"] if len(logs) else logs
    no_flight = logs[logs["flight"] == "no"] if len(logs) else logs
    other = logs[~logs["flight"].isin(["yes", "no"])] if len(logs) else logs
    labels = logs["label"] if len(logs) else pd.Series(dtype=object)

    def share(v: str) -> float:
        return float((labels == v).mean()) if len(labels) else math.nan

    return {
        "logs_scored": int(len(logs)),
        "accuracy": float(logs["right"].mean()) if len(logs) else math.nan,
        "flown_logs": int(len(flown)),
        "flown_right": int(flown["right"].sum()) if len(flown) else 0,
        "accuracy_flown": float(flown["right"].mean()) if len(flown) else math.nan,
        "no_flight_logs": int(len(no_flight)),
        "no_flight_without_class": int(no_flight["no_class_without_flight"].sum()) if len(no_flight) else 0,
        "other_logs": int(len(other)),
        "other_right": int(other["right"].sum()) if len(other) else 0,
        "confident_errors": sorted(set(confident_err)),
        "truth_rows_without_log": match.rows_without_log,
        "logs_without_truth_row": match.logs_without_row,
        "false_mismatch": sorted(set(false_mm)),
        "share_invalid": share("invalid"),
        "share_unfamiliar": share("unfamiliar"),
        "share_rotorcraft": share(ROTORCRAFT),
        "share_ambiguous": share("ambiguous"),
        "confident": config.confident,
        "logs": sorted(per_log, key=lambda r: r["file"]),
    }


def format_score(score: dict[str, Any]) -> str:
    """The fleet's scores as a few lines for a terminal."""
    def pct(v: float) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.0%}"

    def names(items: list[str], most: int = 8) -> str:
        more = f", ... {len(items) - most} more" if len(items) > most else ""
        return f" ({', '.join(items[:most])}{more})" if items else ""

    # what the figures mean first: a no-flight log left without a class is right, not a miss
    lines = [
        f"flown logs right: {score['flown_right']} of {score['flown_logs']} ({pct(score['accuracy_flown'])}; "
        "a rotorcraft verdict counts as right for a multirotor or helicopter)",
        f"confident errors (a false verdict at >= {score['confident']:g}, docs/verdicts.md): "
        f"{len(score['confident_errors'])}{names(score['confident_errors'])}",
        f"false MISMATCH: {len(score['false_mismatch'])}{names(score['false_mismatch'])}",
        f"logs without a flight given no class: {score['no_flight_without_class']} of {score['no_flight_logs']}",
    ]
    if score.get("other_logs"):
        lines.append(f"logs whose flight is partly / unknown, right: {score['other_right']} of {score['other_logs']}")
    lines += [
        f"verdicts: invalid {pct(score['share_invalid'])}, unfamiliar {pct(score['share_unfamiliar'])}, "
        f"rotorcraft {pct(score['share_rotorcraft'])}, ambiguous {pct(score['share_ambiguous'])}",
        f"scored logs: {score['logs_scored']}",
    ]
    if score.get("truth_rows_without_log"):
        rows = score["truth_rows_without_log"]
        lines.append(f"truth rows that matched no log: {len(rows)}{names(rows)}")
    if score.get("logs_without_truth_row"):
        logs = score["logs_without_truth_row"]
        lines.append(f"labelled logs without a truth row (not scored): {len(logs)}{names(logs)}")
    return "\n".join(lines)
