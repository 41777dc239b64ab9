"""``label --report FILE.html``: one self-contained HTML page of a labelled fleet.

Why one file: a log analyst mails it or opens it on a machine without network. plotly.js (from the
``plotly`` Python package), the page's own script and style and the data are inlined; the page's
Content-Security-Policy allows only those inline scripts (by hash) and no connection at all, so it
makes no network request, and no text from a log (file names, reasons) can run as code: it is
escaped by the templates (Jinja2, autoescape on) or set as text by the script. The data come from
the label report itself (:class:`mavclass.labelling.report.LabelReport`, the same rows as the CSV /
JSON) and, with ``--truth``, the fleet's scores (:func:`mavclass.labelling.scoring.score_report`).
"""

from __future__ import annotations

import base64
import hashlib
import math
import os
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mavclass.labelling.report import LabelReport, report_records
from mavclass.outputs.atomic import write_text_atomic
from mavclass.outputs.jsonable import to_jsonable
from mavclass.web.page import PLOTLY_JS, STATIC, json_for_script, render, script_source

MAX_WINDOWS_PLOTTED = 4000  # per vehicle: the timeline plot is thinned beyond (the reasons count every window)
MAX_TRACK_POINTS = 3000  # per vehicle


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return round(f, 4) if math.isfinite(f) else None


def _timeline_of(tl: pd.DataFrame, class_names: list[str]) -> dict[str, Any]:
    """One vehicle's windows as columns (thinned to MAX_WINDOWS_PLOTTED) and its not-judged windows
    counted by verdict and reason (over every window)."""
    reasons = []
    bad = tl[tl["label"].isin(["invalid", "unfamiliar"])]
    for (label, reason), grp in bad.groupby(["label", bad["reason"].fillna("")], sort=False):
        reasons.append({"label": str(label), "reason": str(reason), "count": int(len(grp)),
                        "t0": _finite(grp["t_start"].min()), "t1": _finite(grp["t_end"].max())})
    reasons.sort(key=lambda r: -r["count"])
    step = max(1, math.ceil(len(tl) / MAX_WINDOWS_PLOTTED))
    part = tl.iloc[::step]
    cols: dict[str, Any] = {"t_start": [_finite(v) for v in part["t_start"]],
                            "t_end": [_finite(v) for v in part["t_end"]],
                            "label": [None if pd.isna(v) else str(v) for v in part["label"]],
                            "confidence": [_finite(v) for v in part["confidence"]],
                            "reason": [None if pd.isna(v) else str(v) for v in part["reason"]]}
    for c in class_names:
        cols[f"p_{c}"] = [_finite(v) for v in part[f"p_{c}"]]
    return {"windows": int(len(tl)), "step": step, "columns": cols, "reasons": reasons}


def _track_of(path: dict[str, Any] | None) -> dict[str, Any] | None:
    """A vehicle's flight path as flat columns: each window's points until the next window starts
    (windows overlap), labelled with that window's verdict, thinned to MAX_TRACK_POINTS."""
    if not path:
        return None
    east, north, labels = [], [], []
    times = path.get("t", [])
    n = len(path.get("label", []))
    for i in range(n):
        t = np.asarray(times[i], dtype=float)
        keep = t < float(np.asarray(times[i + 1], dtype=float)[0]) if i + 1 < n and len(times[i + 1]) else np.ones(len(t), bool)
        e = np.asarray(path["east"][i], dtype=float)[keep]
        nn = np.asarray(path["north"][i], dtype=float)[keep]
        east.extend(e.tolist())
        north.extend(nn.tolist())
        labels.extend([str(path["label"][i])] * int(keep.sum()))
    step = max(1, math.ceil(len(east) / MAX_TRACK_POINTS))
    return {"east": [_finite(v) for v in east[::step]], "north": [_finite(v) for v in north[::step]],
            "label": labels[::step]}


def confusion(score: dict[str, Any]) -> dict[str, Any]:
    """True class -> verdict -> logs, from the per-log scores (rows and columns in a stable order)."""
    counts = Counter((r.get("class") or "?", r.get("label") or "(none)") for r in score.get("logs", []))
    rows = sorted({t for t, _ in counts})
    cols = sorted({v for _, v in counts})
    return {"rows": rows, "columns": cols, "counts": [[counts.get((t, v), 0) for v in cols] for t in rows]}


def report_data(report: LabelReport, score: dict[str, Any] | None = None, title: str = "mavclass label report") -> dict[str, Any]:
    """Everything the report page shows, as plain data: logs -> vehicles with their verdict, why,
    track, windows; the fleet summary; the scores and confusion table with ``--truth``."""
    records = report_records(report)
    tl = report.timeline
    paths = {(p["file"], int(p["system_id"]), int(p["component_id"])): p for p in report.paths}
    logs: dict[str, dict[str, Any]] = {}
    for rec in records:
        file = str(rec.get("file"))
        log = logs.setdefault(file, {"file": file, "name": Path(file).name, "vehicles": []})
        vehicle = {"row": rec, "why": rec.get("error") or rec.get("reason") or rec.get("phases") or rec.get("note") or "",
                   "timeline": None, "track": None}
        sysid, comp = rec.get("system_id"), rec.get("component_id")
        if sysid is not None and comp is not None and len(tl):
            mine = tl[(tl["file"] == rec["file"]) & (tl["system_id"] == sysid) & (tl["component_id"] == comp)]
            vehicle["timeline"] = _timeline_of(mine, report.class_names) if len(mine) else None
            vehicle["track"] = _track_of(paths.get((file, int(sysid), int(comp))))
        log["vehicles"].append(vehicle)
    verdicts = Counter(str(r.get("label") or "(none)") for r in records)
    summary = {"logs": len(logs), "vehicles": len(records), "mismatch": sum(1 for r in records if r.get("mismatch")),
               "errors": sum(1 for r in records if r.get("error")), "verdicts": dict(verdicts.most_common())}
    doc: dict[str, Any] = {"title": title, "generated": time.strftime("%Y-%m-%d %H:%M:%S"),
                           "classes": list(report.class_names), "summary": summary, "logs": list(logs.values())}
    if score is not None:
        doc["score"] = to_jsonable({k: v for k, v in score.items() if k != "logs"})
        doc["score_logs"] = to_jsonable(score.get("logs", []))
        doc["confusion"] = confusion(score)
    return doc


def _sha256(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode("utf-8")).digest()).decode() + "'"


def render_report(report: LabelReport, score: dict[str, Any] | None = None, title: str = "mavclass label report") -> str:
    """The report page as one HTML string (see the module docstring)."""
    data = report_data(report, score, title)
    scripts = [script_source(PLOTLY_JS), script_source(STATIC / "common.js"), script_source(STATIC / "report.js")]
    policy = ("default-src 'none'; script-src " + " ".join(_sha256(str(s)) for s in scripts)
              + "; style-src 'unsafe-inline'; img-src data: blob:; font-src data:; connect-src 'none'; "
              "base-uri 'none'; form-action 'none'")
    return render("report.html.j2", data=data, data_json=json_for_script(data), scripts=scripts, policy=policy,
                  style=(STATIC / "style.css").read_text(encoding="utf-8"), title=title)


def write_report(report: LabelReport, path: str | os.PathLike, score: dict[str, Any] | None = None,
                 title: str = "mavclass label report") -> Path:
    """Write the report page to ``path`` atomically; returns the path."""
    return write_text_atomic(path, render_report(report, score, title))
