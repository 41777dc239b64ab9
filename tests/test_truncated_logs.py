"""A log cut mid-record is called truncated in every label output (table, CSV, JSON); a whole log is not."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

LOGS = Path(__file__).resolve().parents[1] / "logs"
BIN, TLOG = LOGS / "helicopter.bin", LOGS / "quadcopter.tlog"
pytestmark = pytest.mark.skipif(not (BIN.exists() and TLOG.exists()), reason="sample logs not generated")


def _cut(src: Path, dst: Path, share: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * share)])
    return dst


def test_the_readers_say_whether_a_file_ends_mid_record(tmp_path):
    from mavclass.telemetry.logfile import read_log

    for log in (BIN, TLOG, LOGS / "fixed-wing-ekf1-timems.bin"):
        stats: dict = {}
        tracks = read_log(log, stats=stats)
        assert stats["truncated"] is False and not any(t.truncated for t in tracks.values()), log
    data = TLOG.read_bytes()
    for n in (len(data) - 3, len(data) - 20):  # inside the last packet, or in its 8-byte time stamp
        cut = tmp_path / f"cut{n}.tlog"
        cut.write_bytes(data[:n])
        stats = {}
        assert all(t.truncated for t in read_log(cut, stats=stats).values()) and stats["truncated"], n
    stats = {}
    read_log(_cut(BIN, tmp_path / "cut.bin", 0.6), stats=stats)
    assert stats["truncated"] is True


def test_label_calls_a_cut_log_truncated_in_the_table_csv_and_json(tmp_path):
    """One labelling run, written the three ways ``label`` writes it (the same functions as the CLI)."""
    from mavclass.labelling.fleet import format_table, label_logs, report_records
    from mavclass.labelling.report import csv_text

    files = [_cut(BIN, tmp_path / "cut.bin", 0.6), _cut(TLOG, tmp_path / "cut.tlog", 0.6),
             _cut(BIN, tmp_path / "short.bin", 0.1)]
    report = label_logs(files)
    rows = {Path(r["file"]).name: r for r in json.loads(json.dumps(report_records(report), allow_nan=False))}
    assert set(rows) == {"cut.bin", "cut.tlog", "short.bin"}
    assert all(r["note"].startswith("truncated") for r in rows.values()), rows
    assert rows["cut.bin"]["label"] not in ("invalid", None)  # what was read before the cut is still judged
    assert rows["short.bin"]["label"] == "invalid" and rows["short.bin"]["reason"].startswith("truncated")
    notes = {Path(r["file"]).name: r["note"] for r in csv.DictReader(io.StringIO(csv_text(report.rows)))}
    assert notes == {name: r["note"] for name, r in rows.items()}
    lines = [ln for ln in format_table(report, 200).splitlines() if ln.startswith(("cut", "short"))]
    assert len(lines) == 3 and all("truncated" in ln for ln in lines), lines
