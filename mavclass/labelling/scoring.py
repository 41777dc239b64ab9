"""Scoring a labelled fleet: how the tool does on a user's own logs (``mavclass label DIR --truth FILE.csv``).

The truth file has a row per log: ``file`` (name or path) and ``class`` (a class name, ``vtol``, or
anything else for a system that is not one of the classes, e.g. ``not-aircraft``), and optionally
``flight`` (yes / no / partly / unknown). A log's verdict is the one of its vehicle with the most
windows (ground stations, cameras and stray components add rows of their own).

- right: the verdict is the true class, or ``rotorcraft`` for a true multirotor or helicopter
  (right at the coarse level; a fixed-wing or helicopter verdict for a multirotor is wrong);
- confident error: any row whose class verdict is not the true class at >= the confident level;
- false MISMATCH: any row flagged while its declared class is the true one;
- no flight: a log marked ``flight = no`` must get no class and no ``rotorcraft`` (it has a reason instead).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import pandas as pd

from mavclass.verdicts.verdict import DEFAULT_CONFIG, ROTORCRAFT, VerdictConfig

TRUTH_COLUMNS = ("file", "class")


class TruthFileError(ValueError):
    """A truth CSV that cannot be used; the message says why."""


def read_truth(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """``{file name: row}`` from a CSV with at least the columns ``file`` and ``class``."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in TRUTH_COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise TruthFileError(f"{path}: needs the columns {', '.join(TRUTH_COLUMNS)} "
                                     f"(missing {', '.join(missing)})")
            rows = {Path(r["file"]).name: {k: (v or "").strip() for k, v in r.items() if k} for r in reader}
    except OSError as exc:
        raise TruthFileError(f"{path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise TruthFileError(f"{path}: not a readable CSV ({exc})") from None
    return rows


def _text(value: Any) -> str | None:
    """A report cell as text, None for empty cells (pandas stores them as NaN)."""
    return value if isinstance(value, str) and value else None


def _right(label: Any, truth: str, class_names: list[str], config: VerdictConfig) -> bool:
    if label == truth:
        return True
    return label == ROTORCRAFT and truth in config.rotorcraft


def score_report(rows: pd.DataFrame, truth: dict[str, dict[str, str]], class_names: list[str],
                 config: VerdictConfig = DEFAULT_CONFIG) -> dict[str, Any]:
    """The fleet's scores (see the module docstring) and one line per scored log."""
    per_log, false_mm, confident_err = [], [], []
    for file, group in rows.groupby(rows["file"].map(lambda f: Path(str(f)).name), sort=True):
        t = truth.get(file)
        if t is None:
            continue
        true_class = t.get("class", "")
        main = group.sort_values("windows", ascending=False, kind="stable").iloc[0]
        label = main["label"] if isinstance(main["label"], str) else None
        for _, r in group.iterrows():
            lab, conf = r["label"], r["confidence"]
            if (lab in class_names and lab != true_class and isinstance(conf, float) and math.isfinite(conf)
                    and conf >= config.confident):
                confident_err.append(file)
            if bool(r["mismatch"]) and r["declared"] == true_class:
                false_mm.append(file)
        flight = t.get("flight", "").lower()
        gives_class = label in class_names or label == ROTORCRAFT
        per_log.append({"file": file, "class": true_class, "flight": flight, "label": label,
                        "confidence": None if pd.isna(main["confidence"]) else float(main["confidence"]),
                        "right": _right(label, true_class, class_names, config),
                        "no_class_without_flight": (not gives_class) if flight == "no" else None,
                        "reason": _text(main.get("error")) or _text(main.get("reason"))})
    logs = pd.DataFrame(per_log)
    flown = logs[logs["flight"] == "yes"] if len(logs) else logs
    no_flight = logs[logs["flight"] == "no"] if len(logs) else logs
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
        "confident_errors": sorted(set(confident_err)),
        "false_mismatch": sorted(set(false_mm)),
        "share_invalid": share("invalid"),
        "share_unfamiliar": share("unfamiliar"),
        "share_rotorcraft": share(ROTORCRAFT),
        "share_ambiguous": share("ambiguous"),
        "confident": config.confident,
        "logs": per_log,
    }


def format_score(score: dict[str, Any]) -> str:
    """The fleet's scores as a few lines for a terminal."""
    def pct(v: float) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.0%}"

    lines = [
        f"scored logs: {score['logs_scored']}; right: {pct(score['accuracy'])}",
        f"flown logs right: {score['flown_right']} of {score['flown_logs']} ({pct(score['accuracy_flown'])}; "
        "a rotorcraft verdict counts as right for a multirotor or helicopter)",
        f"logs without a flight given no class: {score['no_flight_without_class']} of {score['no_flight_logs']}",
        f"confident errors (a wrong class at >= {score['confident']:g}): {len(score['confident_errors'])}"
        + (f" ({', '.join(score['confident_errors'])})" if score["confident_errors"] else ""),
        f"false MISMATCH: {len(score['false_mismatch'])}"
        + (f" ({', '.join(score['false_mismatch'])})" if score["false_mismatch"] else ""),
        f"verdicts: invalid {pct(score['share_invalid'])}, unfamiliar {pct(score['share_unfamiliar'])}, "
        f"rotorcraft {pct(score['share_rotorcraft'])}, ambiguous {pct(score['share_ambiguous'])}",
    ]
    return "\n".join(lines)
