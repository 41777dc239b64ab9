"""``mavclass label`` scores the shared folder of real logs against its manifest (only where that folder exists).

The figures themselves are for the project's notes; this checks that the run completes and the score
file has every key. Slow (minutes): it labels every real log.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "reallogs"
MANIFEST = REAL / "MANIFEST.csv"
SCORE_KEYS = {"logs_scored", "accuracy", "flown_logs", "flown_right", "accuracy_flown", "no_flight_logs",
              "no_flight_without_class", "confident_errors", "false_mismatch", "share_invalid", "share_unfamiliar",
              "share_rotorcraft", "share_ambiguous", "confident", "logs"}


@pytest.mark.skipif(not MANIFEST.is_file(), reason="../shared/reallogs (real logs and MANIFEST.csv) not present")
@pytest.mark.xfail(strict=True, reason="library bug: --score-json dies on a NaN per-log reason (see "
                   "tests/test_scoring.py::test_score_json_is_valid_when_some_rows_have_errors_and_others_no_reason); "
                   "the real fleet has error rows, so the score file is never written")
def test_real_logs_are_scored_against_the_manifest(tmp_path):
    out = tmp_path / "score.json"
    res = CliRunner().invoke(cli, ["label", str(REAL), "--truth", str(MANIFEST), "--score-json", str(out),
                                   "--format", "csv"])
    # exit 1 only says some file could not be read (its row has the error); anything else is a failure
    assert res.exit_code in (0, 1) and res.exception is None or isinstance(res.exception, SystemExit), res.output
    assert "Traceback" not in res.output
    score = json.loads(out.read_text())
    assert SCORE_KEYS <= set(score)
    with open(MANIFEST, encoding="utf-8") as fh:
        listed = sum(1 for line in fh if line.strip()) - 1
    present = {p.name for p in REAL.rglob("*") if p.is_file()}
    assert 0 < score["logs_scored"] <= listed
    assert {r["file"] for r in score["logs"]} <= present
    for r in score["logs"]:
        assert {"file", "class", "flight", "label", "confidence", "right"} <= set(r)
