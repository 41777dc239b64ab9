"""Fleet scoring (mavclass.labelling.scoring, ``mavclass label DIR --truth FILE.csv``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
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


def test_read_truth_by_file_path_as_written(tmp_path):
    csv = tmp_path / "truth.csv"
    csv.write_text("file,class,flight,note\n./some\\dir/a.tlog,quadcopter, yes ,x\nb.bin,fixed-wing,,\n")
    truth = read_truth(csv)
    assert set(truth) == {"some/dir/a.tlog", "b.bin"}  # the path is kept: two folders may hold an a.tlog
    assert truth["some/dir/a.tlog"]["class"] == "quadcopter" and truth["some/dir/a.tlog"]["flight"] == "yes"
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
    # a wrong class at >= 0.9 (0.6 is not confident), and a confident rotorcraft on a fixed-wing (item 4)
    assert score["confident_errors"] == ["confident_error.tlog", "false_mismatch.tlog"]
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


def test_a_mismatch_against_what_a_vtol_honestly_declares_is_false():
    """A quadplane declared fixed-wing (ArduPlane 4.0) or quadcopter and flagged is a false MISMATCH; one
    declared a helicopter is not (no VTOL is that)."""
    rows = pd.DataFrame([_row("qp_fw.tlog", "rotorcraft", 0.98, "fixed-wing", mismatch=True),
                         _row("qp_quad.tlog", "fixed-wing", 0.98, "quadcopter", mismatch=True),
                         _row("qp_heli.tlog", "fixed-wing", 0.98, "helicopter", mismatch=True)])
    truth = {f: {"class": "vtol", "flight": "yes"} for f in ("qp_fw.tlog", "qp_quad.tlog", "qp_heli.tlog")}
    score = score_report(rows, truth, CLASSES)
    assert score["false_mismatch"] == ["qp_fw.tlog", "qp_quad.tlog"] and score["confident_errors"] == []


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


# --- issue 22 item 2: truth matched on the path in the labelled folder ---------------------------------


def _fleet_rows(files_labels: dict[str, tuple]) -> pd.DataFrame:
    return pd.DataFrame([{**_row("x", lab, conf, declared), "file": f}
                         for f, (lab, conf, declared) in files_labels.items()])


def test_two_logs_with_one_base_name_are_scored_apart(tmp_path):
    fleet = tmp_path / "fleet"
    for sub in ("flight1", "flight2"):
        (fleet / sub).mkdir(parents=True)
        (fleet / sub / "mav.tlog").write_bytes(b"")
    rows = _fleet_rows({str(fleet / "flight1" / "mav.tlog"): ("quadcopter", 0.95, "quadcopter"),
                        str(fleet / "flight2" / "mav.tlog"): ("fixed-wing", 0.99, "quadcopter")})
    truth = {"flight1/mav.tlog": {"class": "quadcopter", "flight": "yes"},
             "flight2/mav.tlog": {"class": "quadcopter", "flight": "yes"},
             "flight3/mav.tlog": {"class": "fixed-wing", "flight": "yes"}}
    score = score_report(rows, truth, CLASSES, roots=[str(fleet)])
    per_log = {r["file"]: r for r in score["logs"]}
    assert set(per_log) == {"flight1/mav.tlog", "flight2/mav.tlog"}
    assert per_log["flight1/mav.tlog"]["right"] and not per_log["flight2/mav.tlog"]["right"]
    assert score["flown_right"] == 1 and score["confident_errors"] == ["flight2/mav.tlog"]
    assert score["truth_rows_without_log"] == ["flight3/mav.tlog"]
    text = format_score(score)
    assert "flown logs right: 1 of 2" in text and "flight3/mav.tlog" in text


def test_a_base_name_two_logs_share_matches_neither_and_says_so(tmp_path):
    fleet = tmp_path / "fleet"
    rows = _fleet_rows({str(fleet / "a" / "mav.tlog"): ("quadcopter", 0.95, "quadcopter"),
                        str(fleet / "b" / "mav.tlog"): ("fixed-wing", 0.99, "quadcopter"),
                        str(fleet / "b" / "only.tlog"): ("fixed-wing", 0.99, "fixed-wing")})
    truth = {"mav.tlog": {"class": "quadcopter", "flight": "yes"},
             "only.tlog": {"class": "fixed-wing", "flight": "yes"}}  # a unique base name still matches
    score = score_report(rows, truth, CLASSES, roots=[str(fleet)])
    assert [r["file"] for r in score["logs"]] == ["only.tlog"]
    assert len(score["truth_rows_without_log"]) == 1 and "names 2 logs" in score["truth_rows_without_log"][0]
    assert sorted(score["logs_without_truth_row"]) == ["a/mav.tlog", "b/mav.tlog"]
    text = format_score(score)
    assert "truth rows that matched no log: 1" in text and "without a truth row (not scored): 2" in text


def test_read_truth_refuses_unknown_classes_and_duplicates_naming_the_accepted_ones(tmp_path):
    typo = tmp_path / "typo.csv"
    typo.write_text("file,class\na.tlog,quadcopter\nb.tlog,quadrotor\n")
    with pytest.raises(TruthFileError, match=r"line 3: unknown class 'quadrotor' \(accepted: quadcopter, "
                                             r"fixed-wing, helicopter, vtol, not-aircraft\)"):
        read_truth(typo)
    twice = tmp_path / "twice.csv"
    twice.write_text("file,class\na/x.tlog,quadcopter\n./a/x.tlog,helicopter\n")
    with pytest.raises(TruthFileError, match="listed twice"):
        read_truth(twice)
    flight = tmp_path / "flight.csv"
    flight.write_text("file,class,flight\na.tlog,quadcopter,maybe\n")
    with pytest.raises(TruthFileError, match="unknown flight 'maybe'"):
        read_truth(flight)


def test_label_cli_refuses_a_truth_file_with_an_unknown_class(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("file,class\nquadcopter.tlog,drone\n")
    res = CliRunner().invoke(cli, ["label", str(tmp_path), "--truth", str(bad)])
    assert res.exit_code == 2 and "unknown class 'drone'" in res.output and "accepted:" in res.output


@needs_logs
def test_label_cli_scores_same_named_logs_in_two_folders_apart(tmp_path):
    fleet = tmp_path / "fleet"
    for sub, src in (("flight1", "quadcopter.tlog"), ("flight2", "fixed-wing.tlog")):
        (fleet / sub).mkdir(parents=True)
        (fleet / sub / "mav.tlog").symlink_to(LOGS / src)
    truth = tmp_path / "truth.csv"
    truth.write_text("file,class,flight\nflight1/mav.tlog,quadcopter,yes\nflight2/mav.tlog,fixed-wing,yes\n")
    out = tmp_path / "score.json"
    res = CliRunner().invoke(cli, ["label", str(fleet), "--truth", str(truth), "--score-json", str(out)])
    assert res.exit_code == 0, res.output
    score = json.loads(out.read_text())
    assert {r["file"] for r in score["logs"]} == {"flight1/mav.tlog", "flight2/mav.tlog"}
    assert score["flown_right"] == 2 and score["logs_without_truth_row"] == []


# --- issue 22 item 4: one definition of a confident error ---------------------------------------------


def test_a_confident_rotorcraft_on_a_fixed_wing_is_a_confident_error_for_the_scorer_and_evaluate():
    from types import SimpleNamespace

    from mavclass.training.evaluation import verdict_scores
    from mavclass.verdicts.verdict import is_confident_error

    assert is_confident_error("rotorcraft", 0.99, "fixed-wing")
    assert not is_confident_error("rotorcraft", 0.99, "helicopter")
    assert not is_confident_error("rotorcraft", 0.8, "fixed-wing")
    assert is_confident_error("helicopter", 0.95, "quadcopter")
    assert not any(is_confident_error(v, 0.99, "quadcopter") for v in ("ambiguous", "invalid", "unfamiliar"))
    # the same verdicts through evaluate's verdict scores: windows whose rotorcraft pair fits far better
    losses = np.array([[0.01, 2.0, 0.01], [0.01, 2.0, 0.01], [2.0, 0.01, 2.0], [0.01, 2.0, 2.0]])
    truth = ["fixed-wing", "quadcopter", "fixed-wing", "helicopter"]  # errors: window 0 (rotorcraft), 3
    result = SimpleNamespace(losses=losses, informative=np.ones(4, bool))
    lw = SimpleNamespace(labels=np.array([CLASSES.index(t) for t in truth]), class_names=CLASSES,
                         windows=SimpleNamespace(states=np.zeros((4, 50, 12))))  # level flight states
    scores = verdict_scores(result, lw, gamma=10.0, calibration=None)
    rows = pd.DataFrame([{**_row(f"w{i}.tlog", lab, conf)} for i, (lab, conf) in enumerate(
        _judged(losses))])
    fleet = score_report(rows, {f"w{i}.tlog": {"class": t, "flight": "yes"} for i, t in enumerate(truth)}, CLASSES)
    assert fleet["confident_errors"] == ["w0.tlog", "w3.tlog"]
    assert scores["confident_error_rate"] == pytest.approx(len(fleet["confident_errors"]) / 4)


def _judged(losses: np.ndarray) -> list[tuple[str, float]]:
    from mavclass.verdicts.verdict import judge_windows

    v = judge_windows(losses, np.ones(len(losses), bool), [""] * len(losses), CLASSES, 10.0)
    return list(zip(v.labels, map(float, v.confidences), strict=True))


def test_nothing_is_a_confident_error_of_a_true_vtol_and_everything_of_a_non_aircraft():
    from mavclass.verdicts.verdict import is_confident_error

    assert not any(is_confident_error(v, 0.99, "vtol") for v in ("fixed-wing", "rotorcraft", "quadcopter"))
    assert all(is_confident_error(v, 0.99, "not-aircraft") for v in ("fixed-wing", "rotorcraft", "helicopter"))


def test_the_score_leads_with_flown_logs_and_errors_not_a_share_that_counts_no_flight_logs_wrong():
    # issue 22 item 6: two no-flight logs rightly left without a class must not read as a 33% score
    rows = pd.DataFrame([_row("flown.tlog", "fixed-wing", 0.99, "fixed-wing"),
                         _row("parked1.tlog", "invalid", reason="not armed"),
                         _row("parked2.tlog", "invalid", reason="not armed")])
    truth = {"flown.tlog": {"class": "fixed-wing", "flight": "yes"},
             "parked1.tlog": {"class": "fixed-wing", "flight": "no"},
             "parked2.tlog": {"class": "quadcopter", "flight": "no"}}
    lines = format_score(score_report(rows, truth, CLASSES)).splitlines()
    assert lines[0].startswith("flown logs right: 1 of 1 (100%")
    assert lines[1].startswith("confident errors") and lines[2].startswith("false MISMATCH")
    assert lines[3] == "logs without a flight given no class: 2 of 2"
    assert not any("33%" in line or "right: " in line and "flown" not in line for line in lines)
