"""Fleet scoring (mavclass.labelling.scoring, ``mavclass label DIR --truth FILE.csv``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.labelling.scoring import TruthFileError, format_score, read_truth, score_report

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
LOGS = Path(__file__).resolve().parents[1] / "logs"
SCORE_KEYS = {"logs_scored", "accuracy", "flown_logs", "flown_right", "accuracy_flown", "no_flight_logs",
              "no_flight_without_class", "confident_errors", "false_mismatch", "share_invalid", "share_unfamiliar",
              "share_rotorcraft", "share_ambiguous", "confident", "logs"}


# --- read_truth -------------------------------------------------------------------------------------


def test_read_truth_by_file_name(tmp_path):
    csv = tmp_path / "truth.csv"
    csv.write_text("file,class,flight,note\nsome/dir/a.tlog,quadcopter, yes ,x\nb.bin,fixed-wing,,\n")
    truth = read_truth(csv)
    assert set(truth) == {"a.tlog", "b.bin"}
    assert truth["a.tlog"]["class"] == "quadcopter" and truth["a.tlog"]["flight"] == "yes"
    assert truth["b.bin"]["flight"] == ""


def test_read_truth_errors(tmp_path):
    with pytest.raises(TruthFileError, match="missing.csv"):
        read_truth(tmp_path / "missing.csv")
    no_class = tmp_path / "no_class.csv"
    no_class.write_text("file,label\na.tlog,quadcopter\n")
    with pytest.raises(TruthFileError, match="missing class"):
        read_truth(no_class)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(TruthFileError, match="missing file, class"):
        read_truth(empty)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"file,class\n\xff\xfe\x00garbage\n")
    with pytest.raises(TruthFileError, match="not a readable CSV"):
        read_truth(binary)


# --- score_report ------------------------------------------------------------------------------------


def _row(file: str, label, confidence: float = math.nan, declared=None, mismatch: bool = False,
         windows: int = 10, reason=None) -> dict:
    return {"file": f"/data/{file}", "system_id": 1, "declared": declared, "label": label, "confidence": confidence,
            "windows": windows, "mismatch": mismatch, "reason": reason, "error": None}


ROWS = pd.DataFrame([
    _row("right.tlog", "quadcopter", 0.95, "quadcopter"),
    _row("coarse.tlog", "rotorcraft", 0.99, "helicopter"),  # rotorcraft is right for a helicopter
    _row("confident_error.tlog", "helicopter", 0.95, "fixed-wing", mismatch=True),  # a spoofer: a true flag
    _row("false_mismatch.tlog", "rotorcraft", 0.99, "fixed-wing", mismatch=True),  # flagged, but it is a fixed-wing
    _row("parked.tlog", "invalid", reason="not armed (3 of 3 windows)"),
    _row("parked_but_labelled.tlog", "quadcopter", 0.6, "quadcopter"),
    _row("two_rows.tlog", "fixed-wing", 0.97, "fixed-wing", windows=20),  # the vehicle with the most windows
    _row("two_rows.tlog", None, windows=0),  # a ground station
    _row("not_in_truth.tlog", "fixed-wing", 0.99, "quadcopter", mismatch=True),
])
TRUTH = {
    "right.tlog": {"class": "quadcopter", "flight": "yes"},
    "coarse.tlog": {"class": "helicopter", "flight": "yes"},
    "confident_error.tlog": {"class": "quadcopter", "flight": "yes"},
    "false_mismatch.tlog": {"class": "fixed-wing", "flight": "yes"},
    "parked.tlog": {"class": "quadcopter", "flight": "no"},
    "parked_but_labelled.tlog": {"class": "quadcopter", "flight": "no"},
    "two_rows.tlog": {"class": "fixed-wing", "flight": "yes"},
}


def test_score_report_on_hand_made_rows():
    score = score_report(ROWS, TRUTH, CLASSES)
    assert SCORE_KEYS <= set(score)
    per_log = {r["file"]: r for r in score["logs"]}
    assert set(per_log) == set(TRUTH)  # a log without truth is not scored
    assert score["logs_scored"] == 7
    # right is the class alone (a parked log labelled with its class is right, but fails the no-flight check)
    assert {f for f, r in per_log.items() if r["right"]} == {"right.tlog", "coarse.tlog", "two_rows.tlog",
                                                             "parked_but_labelled.tlog"}
    assert not per_log["false_mismatch.tlog"]["right"]  # rotorcraft is wrong for a fixed-wing
    assert score["accuracy"] == pytest.approx(4 / 7)
    assert score["flown_logs"] == 5 and score["flown_right"] == 3 and score["accuracy_flown"] == pytest.approx(3 / 5)
    assert score["confident_errors"] == ["confident_error.tlog"]  # a wrong class at >= 0.9; 0.6 is not confident
    assert score["false_mismatch"] == ["false_mismatch.tlog"]  # confident_error's flag is true (declared fixed-wing)
    assert score["no_flight_logs"] == 2 and score["no_flight_without_class"] == 1
    assert per_log["parked.tlog"]["no_class_without_flight"] is True
    assert per_log["parked_but_labelled.tlog"]["no_class_without_flight"] is False
    assert per_log["right.tlog"]["no_class_without_flight"] is None
    assert per_log["parked.tlog"]["reason"] == "not armed (3 of 3 windows)"
    assert per_log["two_rows.tlog"]["label"] == "fixed-wing"
    assert score["share_invalid"] == pytest.approx(1 / 7) and score["share_rotorcraft"] == pytest.approx(2 / 7)
    assert score["share_unfamiliar"] == 0.0 and score["share_ambiguous"] == 0.0
    text = format_score(score)
    assert "scored logs: 7" in text and "confident_error.tlog" in text and "false MISMATCH: 1" in text


def test_score_report_with_no_matching_truth_is_empty_not_an_error():
    score = score_report(ROWS, {"other.tlog": {"class": "quadcopter"}}, CLASSES)
    assert score["logs_scored"] == 0 and math.isnan(score["accuracy"]) and score["logs"] == []
    assert "scored logs: 0" in format_score(score)


# --- the CLI ------------------------------------------------------------------------------------------


needs_logs = pytest.mark.skipif(not (LOGS / "quadcopter.tlog").exists(), reason="sample logs not generated")


@needs_logs
def test_label_dir_with_truth_writes_the_scores(tmp_path):
    folder = tmp_path / "fleet"
    folder.mkdir()
    names = ["quadcopter.tlog", "fixed-wing.tlog", "helicopter.bin"]
    for name in names:  # a small fleet folder (the whole logs/ takes too long for a fast test)
        (folder / name).symlink_to(LOGS / name)
    truth = tmp_path / "truth.csv"
    truth.write_text("file,class,flight\n" + "".join(f"{n},{n.split('.')[0]},yes\n" for n in names)
                     + "absent.tlog,quadcopter,yes\n")
    out = tmp_path / "score.json"
    res = CliRunner().invoke(cli, ["label", str(folder), "--truth", str(truth), "--score-json", str(out)])
    assert res.exit_code == 0, res.output
    assert "scored logs: 3" in res.output
    score = json.loads(out.read_text())
    assert SCORE_KEYS <= set(score)
    assert score["logs_scored"] == 3 and {r["file"] for r in score["logs"]} == set(names)
    assert score["false_mismatch"] == [] and score["confident_errors"] == []
    assert score["flown_right"] == 3  # each is its class or, for a rotorcraft, the rotorcraft verdict


def test_label_score_options_user_errors(tmp_path):
    res = CliRunner().invoke(cli, ["label", str(LOGS), "--score-json", str(tmp_path / "s.json")])
    assert res.exit_code == 2 and "needs --truth" in res.output
    res = CliRunner().invoke(cli, ["label", str(LOGS), "--truth", str(tmp_path / "none.csv")])
    assert res.exit_code == 2 and "none.csv" in res.output and "Traceback" not in res.output
    bad = tmp_path / "bad.csv"
    bad.write_text("name,kind\n")
    res = CliRunner().invoke(cli, ["label", str(LOGS), "--truth", str(bad)])
    assert res.exit_code == 2 and "missing file, class" in res.output


def test_score_json_is_valid_when_some_rows_have_errors_and_others_no_reason():
    from mavclass.labelling.fleet import _report, error_row

    ok = {**_row("clean.tlog", "fixed-wing", 0.99, "fixed-wing"), "component_id": 1}
    bad = error_row("/data/broken.tlog", "unreadable: ValueError", CLASSES)
    report = _report([type("R", (), {"rows": [ok, bad], "timeline": [], "paths": []})()], CLASSES)
    score = score_report(report.rows, {"clean.tlog": {"class": "fixed-wing", "flight": "yes"},
                                       "broken.tlog": {"class": "quadcopter", "flight": "yes"}}, CLASSES)
    assert {r["file"]: r["reason"] for r in score["logs"]} == {"clean.tlog": None, "broken.tlog": "unreadable: ValueError"}
    json.dumps(score, allow_nan=False)
