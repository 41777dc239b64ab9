"""The live terminal table of ``mavclass listen`` / ``demo`` (rich), built from VehicleStatus rows.

Rendering only: no I/O, no classification, so it can be tested on plain data.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rich import box
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from .classnames import short_name
from .monitor import AMBIGUOUS, VehicleStatus
from .verdict import INVALID, UNFAMILIAR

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


def render_table(rows: Sequence[VehicleStatus], class_names: Sequence[str],
                 bad_packets: dict[str, int] | None = None, title: str = "mavclass listen",
                 window_seconds: float | None = None) -> Group:
    """One row per vehicle, plus a footer line with the link's bad-packet counters."""
    # compact, so that a 120-column terminal shows every cell whole
    table = Table(title=title, expand=False, header_style="bold", box=box.SIMPLE_HEAD, collapse_padding=True)
    table.add_column("sys", justify="right", no_wrap=True)
    table.add_column("comp", justify="right", no_wrap=True)
    table.add_column("declared", no_wrap=True)
    table.add_column("observed", no_wrap=True)
    for name in class_names:
        table.add_column(f"p {short_name(name)}", justify="right", no_wrap=True)
    table.add_column("since seen", no_wrap=True)
    table.add_column("flag", no_wrap=True)
    table.add_column("Hz", justify="right", no_wrap=True)  # LOCAL_POSITION_NED / ATTITUDE
    table.add_column("fill", justify="right", no_wrap=True)  # of the window
    table.add_column("age", justify="right", no_wrap=True)  # since the last message
    for st in rows:
        if st.mismatch:
            flag = Text("MISMATCH", style="bold white on red")
        elif st.flight_mismatch:  # the latest window is unsure, but everything seen so far contradicts it
            flag = Text("MISMATCH (seen)", style="bold red")
        else:
            flag = Text("")
        age = "-" if st.age is None else f"{st.age:.1f}s"
        age_text = Text(age, style="red" if st.age is not None and st.age > STALE_AFTER else "")
        declared = st.declared or st.declared_name or (f"type {st.mav_type}" if st.mav_type is not None else "?")
        table.add_row(
            str(st.system_id), str(st.component_id), declared, _label_cell(st),
            *_confidence_cells(st, class_names), _flight_cell(st), flag, _fmt_rate(st.rates),
            f"{st.window_fill:.0%}", age_text,
        )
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
        self._live = Live(console=self.console, auto_refresh=False, transient=False,
                          redirect_stdout=False, redirect_stderr=False)
        self._live.start()

    def update(self, monitor: Any) -> None:
        table = render_table(monitor.rows(), self.class_names, monitor.bad_packets(), self.title, self.window_seconds)
        if self._live is not None:
            self._live.update(table, refresh=True)
        else:
            self.console.print(table)

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
            if not self.console.is_terminal:
                self.console.line()
