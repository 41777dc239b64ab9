"""The ``label`` report: rows and timeline as DataFrames, JSON records, the terminal table, the plot.

Kept apart from the labelling work (:mod:`mavclass.labelling.fleet`), which makes the rows.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from mavclass.outputs.atomic import save_figure_atomic
from mavclass.outputs.classnames import short_name
from mavclass.outputs.jsonable import to_jsonable
from mavclass.verdicts.evidence import AMBIGUOUS

MAX_PLOT_VEHICLES = 12


@dataclass
class LabelReport:
    """All files: ``rows`` (one per log and vehicle) and ``timeline`` (one per window) as DataFrames."""

    rows: pd.DataFrame
    timeline: pd.DataFrame
    class_names: list[str]
    paths: list[dict[str, Any]] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return bool(self.rows["error"].notna().any()) if len(self.rows) else False


# --- output ------------------------------------------------------------------------------------


def report_records(report: LabelReport) -> list[dict[str, Any]]:
    """JSON-ready rows: NaN -> None, shares nested under ``shares`` as well as flat."""
    out = []
    for rec in report.rows.to_dict(orient="records"):
        clean = {k: to_jsonable(v) for k, v in rec.items()}
        clean["shares"] = {k[len("share_"):]: clean[k] for k in rec if k.startswith("share_")}
        out.append(clean)
    return out


CSV_DIGITS = 4  # significant digits of CSV numbers (a confidence of 0.9999999999999998 reads 1)


def _sig(value: float) -> str:
    """``value`` to CSV_DIGITS significant digits, but never cut above the unit: a time of 12345.6 s reads
    12346, not 1.235e+04 (tiny values keep their exponent: 5.503e-14)."""
    if abs(value) >= 10 ** CSV_DIGITS:
        return f"{value:.0f}"
    return f"{value:.{CSV_DIGITS}g}"


def csv_text(df: pd.DataFrame) -> str:
    """The CSV of ``df`` with its floats rounded (:func:`_sig`); JSON keeps its own rounding."""
    return df.to_csv(index=False, float_format=_sig)


# Narrow headers for the terminal table (CSV and JSON keep every column with its full name).
# Plain words, no abbreviations a new user must decode: windows, the windows used as evidence (a class
# or rotorcraft), the windows with manoeuvres (climbs, turn entries, speed changes).
TABLE_HEADERS = {"system_id": "sys", "component_id": "comp", "confidence": "conf", "windows": "windows",
                 "evidence": "used", "manoeuvring": "manoeuvres", "mismatch": "flag"}
REASON_WIDTH = 24  # the narrowest reason column: below it the reasons go on lines of their own
PIPE_REASON_WIDTH = 60  # a file or a pipe: reasons wrap at this width (nothing cut, no 370-column lines)
FILE_WIDTHS = (24, 16, 12)  # a long file path wraps in a column this wide (in steps) before columns go
ELLIPSIS = "…"
ERROR_LABEL = "error"  # the table's label of a file that could not be read (JSON / CSV: label null, error)
NO_CLASS_LABELS = ("ambiguous", "invalid", "unfamiliar")

# ANSI styles of the table's cells on a colour terminal (the live table's colours, without rich)
STYLE = {"class": "1;32", "mismatch": "1;31", "no_class": "33", "error": "1;31", "flag": "1;37;41"}


@dataclass
class TableColumn:
    """One column of the terminal table: header, cells as text (lines split by newlines), right-aligned
    or not, and an optional ANSI style per cell."""

    header: str
    cells: list[str]
    right: bool = False
    styles: list[str] | None = None

    @property
    def width(self) -> int:
        return max([len(self.header), *(len(line) for cell in self.cells for line in cell.split("\n"))])


def shorten_middle(text: str, width: int) -> str:
    """``text`` cut in the middle to ``width`` characters (the start and the suffix of a file name stay)."""
    if len(text) <= width:
        return text
    if width <= 1:
        return ELLIPSIS[:width]
    tail = (width - 1) // 2
    return text[:width - 1 - tail] + ELLIPSIS + (text[-tail:] if tail else "")


def truncate_end(text: str, width: int) -> str:
    """``text`` cut at the end to ``width`` characters, with an ellipsis when anything is lost."""
    return text if len(text) <= width else text[:max(0, width - 1)] + ELLIPSIS[:width]


def wrap_text(text: str, width: int) -> str:
    """``text`` on lines of at most ``width`` characters, broken at spaces (long words split): nothing lost."""
    import textwrap

    return "\n".join(textwrap.wrap(text, max(1, width), break_long_words=True, break_on_hyphens=False)) or text


def wrap_path(text: str, width: int) -> str:
    """A file path on lines of at most ``width`` characters, broken after a ``/`` where it can be."""
    width = max(1, width)
    lines, line = [], ""
    for part in [p + "/" for p in text.split("/")[:-1]] + [text.split("/")[-1]]:
        if len(line) + len(part) > width and line:
            lines.append(line)
            line = ""
        while len(part) > width:
            lines.append(part[:width])
            part = part[width:]
        line += part
    return "\n".join([*lines, line] if line else lines)


def unique_suffixes(files: Sequence[str]) -> dict[str, str]:
    """Each file's shortest path suffix no other file shares (``flight1/mav.tlog``, ``a.tlog``): the table
    says which log a row is, without the folder every log shares."""
    parts = {f: Path(os.path.abspath(f)).parts for f in dict.fromkeys(map(str, files))}
    out = {}
    for f, mine in parts.items():
        for k in range(1, len(mine) + 1):
            tail = mine[-k:]
            if not any(o != f and other[-k:] == tail for o, other in parts.items()):
                break
        out[f] = "/".join(tail).lstrip("/") or f
    return out


def _cell_2f(v: Any) -> str:
    return "" if pd.isna(v) else f"{v:.2f}"


def _cell_int(v: Any) -> str:
    return "" if pd.isna(v) else str(int(v))


def _label_style(label: str, mismatch: bool, error: bool) -> str:
    if error:
        return STYLE["error"]
    if not label:
        return ""
    if label in NO_CLASS_LABELS:
        return STYLE["no_class"]
    return STYLE["mismatch"] if mismatch else STYLE["class"]


def _table_columns(report: LabelReport) -> list[TableColumn]:
    """Every column of the terminal table in display order, cells as full text (nothing cut yet)."""
    df = report.rows
    num, whole = _cell_2f, _cell_int
    declared = df["declared_name"].fillna(df["declared"]).fillna("?")
    why = df["error"].fillna(df["reason"]).fillna(df["phases"]).fillna(df["note"]).fillna("")
    errors = [isinstance(e, str) and bool(e) for e in df["error"]]
    labels = [ERROR_LABEL if err else ("" if pd.isna(v) else str(v)) for v, err in zip(df["label"], errors, strict=True)]
    mismatch = [bool(v) for v in df["mismatch"]]
    names = unique_suffixes([str(f) for f in df["file"]])
    cols = [TableColumn("file", [names[str(f)] for f in df["file"]]),
            TableColumn("sys", [whole(v) for v in df["system_id"]], right=True),
            TableColumn("declared", [str(v) for v in declared]),
            TableColumn("label", labels, styles=[_label_style(lab, mm, err) for lab, mm, err
                                                 in zip(labels, mismatch, errors, strict=True)]),
            TableColumn("conf", [num(v) for v in df["confidence"]], right=True)]
    cols += [TableColumn(f"p {short_name(c)}", [num(v) for v in df[f"p_{c}"]], right=True) for c in report.class_names]
    cols += [TableColumn(TABLE_HEADERS[k], [whole(v) for v in df[k]], right=True)
             for k in ("windows", "evidence", "manoeuvring")]
    cols.append(TableColumn("flag", ["MISMATCH" if v else "" for v in mismatch],
                            styles=[STYLE["flag"] if v else "" for v in mismatch]))
    if any(why):
        cols.append(TableColumn("why", [str(v) for v in why]))
    return cols


def _table_width(cols: Sequence[TableColumn]) -> int:
    return sum(c.width for c in cols) + max(0, len(cols) - 1)


def _cut(col: TableColumn, width: int, how: Callable[[str, int], str]) -> TableColumn:
    return TableColumn(col.header, [how(v, width) for v in col.cells], col.right, col.styles)


def _fit_columns(cols: list[TableColumn], width: int) -> tuple[list[TableColumn], TableColumn | None]:
    """Columns chosen by priority to fit ``width``: the counts go first, then the class probabilities,
    then the file path wraps in narrower columns; sys, declared, label, conf and flag always stay.
    The reason then wraps in whatever room is left, or, with less than REASON_WIDTH, is returned to go
    on lines of its own under each row. Nothing is cut: a file name or a reason only wraps."""
    why = next((c for c in cols if c.header == "why"), None)
    rest = [c for c in cols if c is not why]
    min_why = min(REASON_WIDTH, why.width) + 1 if why else 0
    drops = [["manoeuvres"], ["used"], ["windows"], *[[c.header] for c in reversed(rest) if c.header.startswith("p ")],
             *[[w] for w in FILE_WIDTHS]]
    full = rest
    for step in [[], *drops]:
        for item in step:
            if isinstance(item, int):  # wrapped from the full names, not from an earlier wrap
                names = next(c for c in full if c.header == "file")
                rest = [_cut(names, item, wrap_path) if c.header == "file" else c for c in rest]
            else:
                rest = [c for c in rest if c.header != item]
        if _table_width(rest) + min_why <= width:
            break
    room = width - _table_width(rest) - 1
    if why is None:
        return rest, None
    if room >= min(REASON_WIDTH, why.width):
        return [*rest, _cut(why, room, wrap_text)], None
    return rest, _cut(why, max(1, width - 4), wrap_text)


def _paint(text: str, style: str, color: bool) -> str:
    return f"\x1b[{style}m{text}\x1b[0m" if color and style and text.strip() else text


def _render_columns(cols: Sequence[TableColumn], below: TableColumn | None = None, color: bool = False) -> str:
    """Header and rows, one space between columns; numbers right-aligned, text left-aligned (last: no pad).
    A cell of several lines makes its row that tall; ``below``: a reason per row on indented lines."""
    def line(cells: Sequence[str], styles: Sequence[str]) -> str:
        parts = [v.rjust(c.width) if c.right else v.ljust(c.width) for c, v in zip(cols, cells, strict=True)]
        if not color:
            return " ".join(parts).rstrip()
        parts = [_paint(p.rstrip() if i == len(parts) - 1 else p, st, color)
                 for i, (p, st) in enumerate(zip(parts, styles, strict=True))]
        return " ".join(parts).rstrip()

    lines = [line([c.header for c in cols], [""] * len(cols))]
    for i in range(len(cols[0].cells)):
        split = [c.cells[i].split("\n") for c in cols]
        styles = [c.styles[i] if c.styles else "" for c in cols]
        for k in range(max(map(len, split))):
            lines.append(line([s[k] if k < len(s) else "" for s in split], styles if k == 0 else [""] * len(cols)))
        if below is not None and below.cells[i]:
            lines += ["    " + part for part in below.cells[i].split("\n")]
    return "\n".join(lines)


def format_table(report: LabelReport, width: int | None = None, color: bool = False) -> str:
    """The terminal table: the verdict, the class probabilities, the flag, why.

    With ``width`` (a terminal's columns) the columns are chosen by priority to fit it (sys, declared,
    label, conf, flag and the reason always readable, long paths and reasons wrapped); without, every
    column for files and pipes, reasons wrapped at PIPE_REASON_WIDTH. Files show as the shortest path
    suffix no other row shares; a file that could not be read reads ``error``. ``color``: ANSI colours
    for the verdicts and MISMATCH (the caller decides: a terminal, and NO_COLOR unset).
    """
    if report.rows.empty:
        return "(no logs)"
    cols = _table_columns(report)
    if width is None:
        return _render_columns([_cut(c, PIPE_REASON_WIDTH, wrap_text) if c.header == "why" else c
                                for c in cols], color=color)
    fitted, below = _fit_columns(cols, width)
    return _render_columns(fitted, below, color=color)


def failed_files(report: LabelReport) -> list[tuple[str, str]]:
    """(file as the table names it, error) of every file that could not be read."""
    if report.rows.empty:
        return []
    names = unique_suffixes([str(f) for f in report.rows["file"]])
    bad = report.rows[report.rows["error"].map(lambda e: isinstance(e, str) and bool(e))]
    return [(names[str(f)], str(e)) for f, e in zip(bad["file"], bad["error"], strict=True)]


OTHER_VERDICTS = "invalid / unfamiliar"  # the legend's name of the path windows with no class verdict
NO_MOTION_SHADE = "0.9"  # the confidence panel's shading of windows without motion


def plot_palette(class_names: Sequence[str]) -> dict[str, str]:
    """The flight paths' colour of every window verdict, as the legend names them: each class,
    ``rotorcraft``, ``ambiguous``, and one for the rest (every colour drawn is in the legend)."""
    palette = {c: f"C{i}" for i, c in enumerate(class_names)}
    palette["rotorcraft"] = "k"
    palette[AMBIGUOUS] = "0.6"
    palette[OTHER_VERDICTS] = "C8"
    return palette


def plot_report(report: LabelReport, path: str | os.PathLike) -> None:
    """Flight path coloured by window label, and confidences over time, one row per vehicle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    vehicles = report.paths[:MAX_PLOT_VEHICLES]  # a figure, not an archive: bounded size
    n = max(1, len(vehicles))
    fig, axes = plt.subplots(n, 2, figsize=(11, 3.6 * n), squeeze=False)
    palette = plot_palette(report.class_names)
    for (ax_path, ax_conf), veh in zip(axes, vehicles, strict=False):
        for lab, north, east in zip(veh["label"], veh["north"], veh["east"], strict=False):
            ax_path.plot(east, north, color=palette.get(lab, palette[OTHER_VERDICTS]), lw=1.5)
        ax_path.set_xlabel("east (m)")
        ax_path.set_ylabel("north (m)")
        ax_path.set_aspect("equal", adjustable="datalim")
        name = f"{Path(veh['file']).name} sys {veh['system_id']}/{veh['component_id']}"
        ax_path.set_title(name, fontsize=9)
        tl = report.timeline[(report.timeline["file"] == veh["file"])
                             & (report.timeline["system_id"] == veh["system_id"])
                             & (report.timeline["component_id"] == veh["component_id"])]
        mid = (tl["t_start"] + tl["t_end"]) / 2
        for c in report.class_names:  # each window drawn over the time it covers, joined at the middles
            ax_conf.hlines(tl[f"p_{c}"], tl["t_start"], tl["t_end"], color=palette[c], lw=2, alpha=0.5)
            ax_conf.plot(mid, tl[f"p_{c}"], color=palette[c], label=c, marker=".", lw=1)
        amb = tl[~tl["informative"].astype(bool)]
        for t0, t1 in zip(amb["t_start"], amb["t_end"], strict=False):
            ax_conf.axvspan(t0, t1, color=NO_MOTION_SHADE, lw=0)
        ax_conf.set_ylim(-0.02, 1.02)
        ax_conf.set_xlabel("time (s, vehicle clock); bars: each window's span")
        ax_conf.set_ylabel("confidence")
        ax_conf.legend(fontsize=8, loc="center right")
    if not vehicles:
        axes[0][0].text(0.5, 0.5, "no labelled vehicles", ha="center", va="center")
    handles = [plt.Line2D([], [], color=col, lw=2) for col in palette.values()]
    handles.append(Patch(color=NO_MOTION_SHADE, lw=0))
    names = [*palette, "window without motion (shaded)"]
    fig.legend(handles, names, loc="upper center", ncol=len(names), fontsize=8)
    if len(report.paths) > len(vehicles):
        fig.suptitle(f"first {len(vehicles)} of {len(report.paths)} vehicles", x=0.02, ha="left", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    try:
        save_figure_atomic(fig, path, dpi=110)
    finally:
        plt.close(fig)
