"""The Python API (mavclass.label_log): a folder is labelled, not called empty (issue 22 item 9), and
an unreadable file carries its error in its own field, with ``reason`` as label's JSON has it (item 20)."""

from __future__ import annotations

from pathlib import Path

import pytest

import mavclass
from mavclass.labelling.fleet import label_logs, report_records

LOGS = Path(__file__).resolve().parents[1] / "logs"
needs_logs = pytest.mark.skipif(not (LOGS / "fixed-wing.tlog").exists(), reason="sample logs not generated")


@needs_logs
def test_label_log_of_a_folder_labels_every_log_in_it(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "mav.tlog").symlink_to(LOGS / "fixed-wing.tlog")
    (tmp_path / "b.bin").symlink_to(LOGS / "quadcopter.bin")
    rows = mavclass.label_log(tmp_path)
    assert sorted(Path(r.file).name for r in rows) == ["b.bin", "mav.tlog"]
    assert all(r.error is None and r.label is not None for r in rows)


def test_label_log_of_an_empty_folder_says_which_files_it_looks_for(tmp_path):
    (row,) = mavclass.label_log(tmp_path)
    assert row.label is None and row.error == "a folder with no .tlog / .bin / .ulg files"


def test_an_unreadable_file_has_its_error_in_its_own_field_and_the_same_reason_as_json(tmp_path):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\x00" * 64)
    (row,) = mavclass.label_log(junk)
    (record,) = report_records(label_logs([junk]))
    assert row.error and row.error == record["error"]
    assert row.reason is None and record["reason"] is None  # the error is not a verdict's reason


@needs_logs
def test_reason_is_the_same_in_the_api_and_the_json():
    api = {(r.system_id, r.component_id): r for r in mavclass.label_log(LOGS / "three-vehicles-spoof.tlog")}
    for rec in report_records(label_logs([LOGS / "three-vehicles-spoof.tlog"])):
        r = api[(rec["system_id"], rec["component_id"])]
        assert r.reason == rec["reason"] and r.note == rec["note"] and r.error == rec["error"]
