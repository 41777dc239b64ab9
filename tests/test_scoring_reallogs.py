"""``mavclass label`` scores the shared folder of real logs against its manifest (only where that folder exists).

The figures themselves are for the project's notes (`mavclass label ../shared/reallogs --truth
../shared/reallogs/MANIFEST.csv`); this checks that a run over the smallest few completes and the score
file has every key (the whole set takes minutes).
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
def test_real_logs_are_scored_against_the_manifest(tmp_path):
    out = tmp_path / "score.json"
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    logs = sorted((p for p in REAL.iterdir() if p.suffix.lower() in (".tlog", ".bin")), key=lambda p: p.stat().st_size)
    for p in logs[:4]:
        (fleet / p.name).symlink_to(p)
    res = CliRunner().invoke(cli, ["label", str(fleet), "--truth", str(MANIFEST), "--score-json", str(out),
                                   "--format", "csv"])
    # exit 1 only says some file could not be read (its row has the error); anything else is a failure
    assert res.exit_code in (0, 1) and res.exception is None or isinstance(res.exception, SystemExit), res.output
    assert "Traceback" not in res.output
    score = json.loads(out.read_text())
    assert SCORE_KEYS <= set(score)
    with open(MANIFEST, encoding="utf-8") as fh:
        listed = sum(1 for line in fh if line.strip()) - 1
    present = {p.name for p in REAL.rglob("*") if p.is_file()}
    assert score["logs_scored"] == 4 <= listed
    assert {r["file"] for r in score["logs"]} <= present
    for r in score["logs"]:
        assert {"file", "class", "flight", "label", "confidence", "right"} <= set(r)
