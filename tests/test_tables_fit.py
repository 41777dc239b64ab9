"""Tables that fit: the label and live tables choose their columns by priority to fit the width (80
columns: sys, declared, label, confidence and flag readable), and a full fixed layout for files and pipes."""

from __future__ import annotations

import io
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from rich.console import Console

from mavclass.labelling.fleet import LabelReport, error_row, format_table
from mavclass.labelling.report import shorten_middle, truncate_end
from mavclass.live.status import VehicleStatus
from mavclass.live.table import LiveDisplay, natural_width, render_table

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
ROOT = Path(__file__).resolve().parents[1]
LONG_REASON = "no class's dynamics fit: residuals beyond the calibrated limits in 9 of 10 windows, " * 2


def label_row(file: str, sys_id: int, label: str, conf: float, mismatch: bool = False, reason: str | None = None,
              declared: str = "quadcopter") -> dict:
    row = error_row(file, "", CLASSES)
    row.update({"system_id": sys_id, "component_id": 1, "declared": declared, "declared_name": declared,
                "label": label, "confidence": conf, "windows": 1234, "informative": 1000, "evidence": 999,
                "manoeuvring": 321, "mismatch": mismatch, "reason": reason, "error": None,
                "p_quadcopter": 0.1, "p_fixed-wing": conf, "p_helicopter": 0.0})
    return row


@pytest.fixture
def report() -> LabelReport:
    rows = [label_row("/data/flights/2026-12-16-a-very-long-survey-flight-name-over-the-estuary.tlog", 1,
                      "fixed-wing", 0.99, mismatch=True),
            label_row("short.bin", 254, "unfamiliar", float("nan"), reason=LONG_REASON, declared="helicopter"),
            label_row("q.tlog", 17, "rotorcraft", 1.0)]
    return LabelReport(pd.DataFrame(rows), pd.DataFrame(), CLASSES)


def data_lines(text: str) -> list[str]:
    return text.splitlines()[1:]


def column_text(text: str, header: str, until: str | None = None) -> list[str]:
    """The text of one column of a rendered table, line by line (by the header's character offsets)."""
    lines = text.splitlines()
    start = lines[0].index(header)
    stop = lines[0].index(until) if until else None
    return [line[start:stop].strip() for line in lines[1:]]


def row_starts(text: str) -> list[str]:
    """The first line of each row: the lines whose sys column holds a number or an error row's file."""
    lines = text.splitlines()
    sys_at = lines[0].index("sys")
    return [ln for ln in lines[1:] if ln[sys_at:sys_at + 3].strip().isdigit()]


@pytest.mark.parametrize("width", [80, 200])
def test_label_table_fits_and_keeps_the_key_columns(report: LabelReport, width: int) -> None:
    text = format_table(report, width)
    lines = text.splitlines()
    assert max(map(len, lines)) <= width, text
    assert lines[0].split()[:5] == ["file", "sys", "declared", "label", "conf"] and "flag" in lines[0]
    starts = row_starts(text)
    for line, (sys_id, label) in zip(starts, [(1, "fixed-wing"), (254, "unfamiliar"), (17, "rotorcraft")],
                                     strict=True):
        cells = line.split()
        assert int(cells[1]) == sys_id and cells[3] == label, line
    assert "MISMATCH" in starts[0] and "0.99" in starts[0]
    # issue 22 item 5: nothing cut: the file name wraps in its column, the reason wraps in its own
    assert "…" not in text
    files = "".join(column_text(text, "file", "sys"))
    assert "2026-12-16-a-very-long-survey-flight-name-over-the-estuary.tlog" in files
    why = " ".join(column_text(text, "why"))
    assert " ".join(LONG_REASON.split()) in " ".join(why.split())


def test_label_table_drops_counts_before_probabilities(report: LabelReport) -> None:
    report.rows["file"] = ["a.tlog", "b.bin", "c.tlog"]
    header = format_table(report, 100).splitlines()[0].split()
    assert "manoeuvres" not in header and "p" in header  # "p quad" reads as two words


def test_at_80_columns_the_reason_gets_a_readable_column(report: LabelReport) -> None:
    text = format_table(report, 80)
    assert max(map(len, column_text(text, "why"))) >= 20  # a reason column, not 5 letters cut short


def test_a_narrow_table_puts_reasons_on_lines_of_their_own(report: LabelReport) -> None:
    text = format_table(report, 60)
    assert max(map(len, text.splitlines())) <= 60 and "why" not in text.splitlines()[0]
    below = [ln.strip() for ln in text.splitlines() if ln.startswith("    ")]
    assert " ".join(LONG_REASON.split()) in " ".join(" ".join(below).split())


def test_label_table_without_a_width_is_every_column_nothing_cut_reasons_wrapped(report: LabelReport) -> None:
    text = format_table(report)
    assert "2026-12-16-a-very-long-survey-flight-name-over-the-estuary.tlog" in text and "…" not in text
    why = " ".join(column_text(text, "why"))
    assert " ".join(LONG_REASON.split()) in " ".join(why.split())
    assert max(map(len, text.splitlines())) <= 230  # was the reason's full length on one line
    assert text.splitlines()[0].split() == ["file", "sys", "declared", "label", "conf", "p", "quad", "p", "fw",
                                            "p", "heli", "windows", "used", "manoeuvres", "flag", "why"]


def test_the_file_column_shows_the_shortest_unique_path(report: LabelReport) -> None:
    report.rows["file"] = ["/d/fleet/flight1/mav.tlog", "/d/fleet/flight2/mav.tlog", "/d/fleet/solo.bin"]
    assert [ln.split()[0] for ln in row_starts(format_table(report))] == \
        ["flight1/mav.tlog", "flight2/mav.tlog", "solo.bin"]


def test_colours_only_when_asked_and_error_rows_are_marked(report: LabelReport) -> None:
    plain = format_table(report, 200)
    assert "\x1b[" not in plain
    painted = format_table(report, 200, color=True)
    assert "\x1b[1;37;41mMISMATCH\x1b[0m" in painted  # the live table's flag colours
    assert "\x1b[1;31mfixed-wing" in painted and "\x1b[33munfamiliar" in painted
    bad = error_row("/d/broken.tlog", "unreadable: ValueError", CLASSES)
    with_error = LabelReport(pd.concat([report.rows, pd.DataFrame([bad])], ignore_index=True), pd.DataFrame(),
                             CLASSES)
    last = format_table(with_error, 200).splitlines()[-1]
    assert last.split()[:3] == ["broken.tlog", "?", "error"] and "unreadable: ValueError" in last


def test_shortening_helpers() -> None:
    assert shorten_middle("abcdefghij.tlog", 9) == "abcd…tlog" and shorten_middle("a.tlog", 9) == "a.tlog"
    assert truncate_end("abcdefgh", 5) == "abcd…" and truncate_end("abc", 5) == "abc"
    assert len(shorten_middle("x" * 50, 10)) == 10


def status(sys_id: int, label: str, conf: float, **kw) -> VehicleStatus:
    return VehicleStatus(time=0, system_id=sys_id, component_id=190, declared=kw.pop("declared", "quadcopter"),
                         label=label, confidences={"quadcopter": 0.01, "fixed-wing": conf, "helicopter": 0.01},
                         label_confidence=conf, window_fill=1.0, rates={"position": 25.0, "attitude": 25.0},
                         age=12.5, flight_label=label, flight_confidence=conf, **kw)


LIVE_ROWS = [status(1, "fixed-wing", 0.98, mismatch=True), status(213, "rotorcraft", 1.0, flight_mismatch=True),
             status(7, "quadcopter", 0.95, declared=None, declared_name="hexarotor"),
             VehicleStatus(time=0, system_id=42, component_id=1, mav_type=0, window_fill=0.4)]
LIVE_EXPECT = [("1", "fixed-wing 0.98", "MISMATCH"), ("213", "rotorcraft 1.00", "MISMATCH (seen)"),
               ("7", "quadcopter 0.95", ""), ("42", "filling 40%", "")]


def printed(group, width: int) -> str:
    console = Console(file=io.StringIO(), width=width, color_system=None)
    console.print(group)
    return console.file.getvalue()


@pytest.mark.parametrize("width", [80, 200])
def test_live_table_fits_and_every_row_shows_sys_label_and_flag(width: int) -> None:
    text = printed(render_table(LIVE_ROWS, CLASSES, {"crc": 1}, width=width), width)
    assert max(map(len, text.splitlines())) <= width
    header = next(line for line in text.splitlines() if "sys" in line)
    assert {"sys", "declared", "observed", "flag"} <= set(header.split())
    for sys_id, label, flag in LIVE_EXPECT:
        line = next(line for line in text.splitlines() if line.split()[:1] == [sys_id])
        assert label in line and flag in line and "…" not in line, line
    assert ("age" in header) == (width >= 200) and ("Hz" in header) == (width >= 200)


def test_live_table_full_layout_on_a_pipe_is_never_cut(monkeypatch) -> None:
    """Not a terminal: every column, on a console widened past rich's 80-column default."""
    monkeypatch.delenv("COLUMNS", raising=False)
    console = Console(file=io.StringIO(), color_system=None, force_terminal=False)
    assert console.width == 80

    class FakeMonitor:
        def rows(self):
            return LIVE_ROWS

        def bad_packets(self):
            return {}

    display = LiveDisplay(console, CLASSES)
    display.update(FakeMonitor())
    text = console.file.getvalue()
    assert console.width == natural_width(render_table(LIVE_ROWS, CLASSES).renderables[0]) > 80
    header = next(line for line in text.splitlines() if "sys" in line)
    assert {"comp", "Hz", "fill", "age", "quad", "heli"} <= set(header.split())
    for sys_id, label, _ in LIVE_EXPECT:
        line = next(line for line in text.splitlines() if line.split()[:1] == [sys_id])
        assert label in line and "…" not in line


@pytest.mark.skipif(not (ROOT / "logs" / "three-vehicles-spoof.tlog").exists(), reason="sample logs not shipped")
def test_label_cli_at_80_columns(monkeypatch) -> None:
    from mavclass.cli.main import cli

    monkeypatch.setenv("COLUMNS", "80")
    logs = ROOT / "logs"
    res = CliRunner().invoke(cli, ["label", str(logs / "three-vehicles-spoof.tlog"), str(logs / "fixed-wing.bin")])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert max(map(len, lines)) <= 80 and lines[0].split()[:5] == ["file", "sys", "declared", "label", "conf"]
    assert "flag" in lines[0] and len(lines) == 5
    assert sorted(line.split()[1] for line in lines[1:]) == ["1", "1", "2", "3"]
    assert [line.split()[1] for line in lines[1:] if "MISMATCH" in line] == ["2"]  # the spoofing helicopter
    assert "\x1b[" not in res.stdout  # not a terminal: no colour codes


def test_label_cli_names_the_files_it_could_not_read(tmp_path) -> None:
    from mavclass.cli.main import cli

    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "junk.tlog").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "ok.tlog").symlink_to(ROOT / "logs" / "fixed-wing.tlog")
    res = CliRunner().invoke(cli, ["label", str(tmp_path)])
    assert res.exit_code == 1
    assert "1 of 2 file(s) could not be read" in res.stderr and "  junk.tlog: no usable telemetry" in res.stderr
    assert "junk.tlog" in res.stdout and " error " in res.stdout
    assert "tlog log" not in res.stderr and "in this telemetry log (.tlog)" in res.stderr


def test_a_file_of_no_known_format_names_every_format_read(tmp_path) -> None:
    from mavclass.telemetry.errors import TelemetryFileError
    from mavclass.telemetry.logfile import sniff_log

    junk = tmp_path / "notes.txt"
    junk.write_text("hello")
    with pytest.raises(TelemetryFileError, match=r"\.tlog .*DataFlash \.bin or a PX4 \.ulg"):
        sniff_log(junk)


@pytest.mark.parametrize("width", [70, 80, 90, 100, 110])
def test_live_table_keeps_the_rotorcraft_pair_together(width: int) -> None:
    # issue 22 item 16: never p quad without p heli (a rotorcraft verdict shows both probabilities)
    text = printed(render_table(LIVE_ROWS, CLASSES, {}, width=width), width)
    header = next(line for line in text.splitlines() if "sys" in line).split()
    assert ("quad" in header) == ("heli" in header), (width, header)


def test_the_label_table_headers_are_words_not_abbreviations(report: LabelReport) -> None:
    header = format_table(report).splitlines()[0].split()
    assert not {"evid", "manoeuv", "win"} & set(header)  # issue 22 item 17: jargon
    assert {"windows", "used", "manoeuvres"} <= set(header)


def test_live_display_on_a_pipe_prints_a_table_per_change_not_only_the_last() -> None:
    # issue 22 item 16: not on a terminal, listen printed only the final table
    console = Console(file=io.StringIO(), color_system=None, force_terminal=False, width=200)

    class Fleet:
        def __init__(self):
            self.now = [status(1, "fixed-wing", 0.98)]

        def rows(self):
            return self.now

        def bad_packets(self):
            return {}

    fleet = Fleet()
    display = LiveDisplay(console, CLASSES)
    display.start()
    display.update(fleet)
    display.update(fleet)  # nothing new: not printed again
    fleet.now = [status(1, "fixed-wing", 0.98), status(2, "rotorcraft", 0.99)]
    display.update(fleet)
    display.stop()
    text = console.file.getvalue()
    headers = [line for line in text.splitlines() if line.split()[:2] == ["sys", "comp"]]
    assert len(headers) == 2, text  # the first state, then the change; the last state was printed
    assert "rotorcraft" in text.split(headers[-1])[-1]
