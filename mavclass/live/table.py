"""The live terminal table of ``mavclass listen`` / ``demo`` (rich), built from VehicleStatus rows.

Rendering only: no I/O, no classification, so it can be tested on plain data.
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import Any

from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.measure import Measurement
from rich.table import Table
from rich.text import Text

from mavclass.live.status import VehicleStatus
from mavclass.outputs.classnames import short_name
from mavclass.verdicts.evidence import AMBIGUOUS
from mavclass.verdicts.verdict import INVALID, UNFAMILIAR

NO_CLASS = (AMBIGUOUS, INVALID, UNFAMILIAR)  # verdicts shown without a confidence

STALE_AFTER = 3.0  # seconds without a message before the age turns red


RATE_KEYS = (("position", "LOCAL_POSITION_NED"), ("attitude", "ATTITUDE"))  # the "pos/att Hz" column


def _fmt_rate(rates: dict[str, float]) -> str:
    """'25/25': LOCAL_POSITION_NED and ATTITUDE rates, '-' for a stream not seen."""
    if not rates:
        return "-"
    cells = []
    for keys in RATE_KEYS:
        v = next((rates[k] for k in keys if k in rates), None)
        cells.append("-" if v is None else f"{v:.0f}")
    return "/".join(cells)


def _label_cell(st: VehicleStatus) -> Text:
    if st.label is None:
        return Text(f"filling {st.window_fill:.0%}", style="dim")
    if st.label in NO_CLASS:
        return Text(st.label, style="yellow")
    conf = st.confidence
    return Text(f"{st.label} {conf:.2f}" if conf is not None else st.label, style="bold green" if not st.mismatch else "bold red")


def _flight_cell(st: VehicleStatus) -> Text:
    """The verdict over every window seen so far (JSON lines also say why and how many windows)."""
    if st.flight_label is None:
        return Text("-", style="dim")
    if st.flight_label in NO_CLASS:
        return Text(st.flight_label, style="dim")
    conf = "" if st.flight_confidence is None else f" {st.flight_confidence:.2f}"
    return Text(f"{st.flight_label}{conf}")


def _confidence_cells(st: VehicleStatus, class_names: Sequence[str]) -> list[Text]:
    cells = []
    for name in class_names:
        p = st.confidences.get(name)
        if p is None:
            cells.append(Text("-", style="dim"))
        else:
            cells.append(Text(f"{p:.2f}", style="bold" if p >= 0.5 else "dim"))
    return cells


# Columns dropped, in this order, until the table fits the terminal (sys, declared, observed and flag stay).
DROP_ORDER = ("Hz", "fill", "comp", "age", "p *", "since seen")
FULL_WIDTH = 10_000  # "no limit" when measuring the full layout


def _flag_cell(st: VehicleStatus) -> Text:
    if st.mismatch:
        return Text("MISMATCH", style="bold white on red")
    if st.flight_mismatch:  # the latest window is unsure, but everything seen so far contradicts it
        return Text("MISMATCH (seen)", style="bold red")
    return Text("")


def _row_cells(st: VehicleStatus, class_names: Sequence[str]) -> dict[str, Text | str]:
    """Every cell of one vehicle's row, by column header."""
    age = "-" if st.age is None else f"{st.age:.1f}s"
    declared = st.declared or st.declared_name or (f"type {st.mav_type}" if st.mav_type is not None else "?")
    cells: dict[str, Text | str] = {"sys": str(st.system_id), "comp": str(st.component_id), "declared": declared,
                                    "observed": _label_cell(st)}
    for name, cell in zip(class_names, _confidence_cells(st, class_names), strict=True):
        cells[f"p {short_name(name)}"] = cell
    cells.update({"since seen": _flight_cell(st), "flag": _flag_cell(st), "Hz": _fmt_rate(st.rates),
                  "fill": f"{st.window_fill:.0%}",
                  "age": Text(age, style="red" if st.age is not None and st.age > STALE_AFTER else "")})
    return cells


def _headers(class_names: Sequence[str]) -> list[str]:
    return ["sys", "comp", "declared", "observed", *[f"p {short_name(n)}" for n in class_names], "since seen",
            "flag", "Hz", "fill", "age"]


RIGHT = {"sys", "comp", "Hz", "fill", "age"}  # the p columns too


def _build(headers: Sequence[str], rows: Sequence[dict[str, Text | str]], title: str) -> Table:
    table = Table(title=title, expand=False, header_style="bold", box=box.SIMPLE_HEAD, collapse_padding=True)
    for h in headers:
        table.add_column(h, justify="right" if h in RIGHT or h.startswith("p ") else "left", no_wrap=True,
                         overflow="ellipsis")
    for cells in rows:
        table.add_row(*(cells[h] for h in headers))
    return table


def natural_width(table: Table) -> int:
    """Columns ``table`` takes when nothing is cut."""
    console = Console(width=FULL_WIDTH, file=io.StringIO(), color_system=None)
    return Measurement.get(console, console.options, table).maximum


def _fitting_headers(headers: list[str], rows: Sequence[dict[str, Text | str]], title: str, width: int) -> list[str]:
    """Drop columns in DROP_ORDER until the table fits ``width``. Of the p columns the fixed-wing goes
    first and the rotorcraft pair together: a ``rotorcraft`` verdict shows both or neither."""
    from mavclass.verdicts.verdict import DEFAULT_CONFIG

    pair = {f"p {short_name(c)}" for c in DEFAULT_CONFIG.rotorcraft}
    for group in DROP_ORDER:
        if natural_width(_build(headers, rows, title)) <= width:
            break
        if group == "p *":
            ps = [h for h in reversed(headers) if h.startswith("p ")]
            for drop in [*([h] for h in ps if h not in pair), [h for h in ps if h in pair]]:
                headers = [x for x in headers if x not in drop]
                if natural_width(_build(headers, rows, title)) <= width:
                    return headers
        else:
            headers = [h for h in headers if h != group]
    return headers


def verdict_signature(rows: Sequence[VehicleStatus]) -> tuple:
    """What a printed table says that matters: each vehicle's verdicts (to 2 decimals) and flags."""
    def conf(v: float | None) -> float | None:
        return None if v is None else round(float(v), 2)

    return tuple((st.system_id, st.component_id, st.declared, st.label, conf(st.confidence), st.flight_label,
                  conf(st.flight_confidence), bool(st.mismatch), bool(st.flight_mismatch)) for st in rows)


def render_table(rows: Sequence[VehicleStatus], class_names: Sequence[str],
                 bad_packets: dict[str, int] | None = None, title: str = "mavclass listen",
                 window_seconds: float | None = None, width: int | None = None) -> Group:
    """One row per vehicle, plus a footer line with the link's bad-packet counters.

    With ``width`` (a terminal's columns) the columns are chosen by priority to fit it: sys, declared,
    observed (verdict and confidence) and flag always stay. Without, every column (the full fixed layout
    for files and pipes: print it on a console at least :func:`natural_width` wide)."""
    cells = [_row_cells(st, class_names) for st in rows]
    headers = _headers(class_names)
    if width is not None:
        headers = _fitting_headers(headers, cells, title, width)
    table = _build(headers, cells, title)
    bad = bad_packets or {}
    total = sum(bad.values())
    detail = ", ".join(f"{k} {v}" for k, v in sorted(bad.items()) if v)
    footer = f"{len(rows)} vehicle(s)"
    if window_seconds:
        footer += f" | window {window_seconds:g} s"
    footer += f" | bad packets {total}" + (f" ({detail})" if detail else "")
    return Group(table, Text(footer, style="dim"))


class LiveDisplay:
    """The table redrawn in place (rich Live) each time ``update(monitor)`` is called."""

    def __init__(self, console: Console | None, class_names: Sequence[str], window_seconds: float | None = None,
                 title: str = "mavclass listen") -> None:
        self.console = console or Console()
        self.class_names = list(class_names)
        self.window_seconds = window_seconds
        self.title = title
        self._live: Live | None = None

    def start(self) -> None:
        """A terminal gets one table redrawn in place; a file or a pipe gets a table each time a verdict
        or flag changes (rich's Live would print only the last one there)."""
        self._printed: tuple | None = None
        if not self.console.is_terminal:
            return
        self._live = Live(console=self.console, auto_refresh=False, transient=False,
                          redirect_stdout=False, redirect_stderr=False)
        self._live.start()

    def _width(self) -> int | None:
        """The terminal's columns (rich reads ``COLUMNS``); None for a file or pipe, unless ``COLUMNS`` is set:
        then the full layout, the console widened so that rich's 80-column default cuts nothing."""
        if self.console.is_terminal or os.environ.get("COLUMNS", "").isdigit():
            return self.console.width
        return None

    def update(self, monitor: Any) -> None:
        rows = monitor.rows()
        seen = verdict_signature(rows)
        if self._live is None and seen == getattr(self, "_printed", None):
            self._pending = monitor  # printed at stop: the last state (counters too) ends the output
            return  # not a terminal: nothing a reader would see as new (rates and ages always move)
        self._pending = None
        width = self._width()
        table = render_table(rows, self.class_names, monitor.bad_packets(), self.title, self.window_seconds,
                             width=width)
        if width is None:
            self.console.width = max(self.console.width, natural_width(table.renderables[0]))
        if self._live is not None:
            self._live.update(table, refresh=True)
        else:
            self._printed = seen
            self.console.print(table)

    def stop(self) -> None:
        pending, self._pending = getattr(self, "_pending", None), None
        if pending is not None:
            self._printed = None
            self.update(pending)
        if self._live is not None:
            self._live.stop()
            self._live = None
            if not self.console.is_terminal:
                self.console.line()
