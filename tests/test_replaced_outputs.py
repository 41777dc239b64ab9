"""An output file that already exists is replaced and the command says so on stderr, never silently
(issue 22 item 15); ``listen --out`` appends and says nothing of the kind."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli

LOGS = Path(__file__).resolve().parents[1] / "logs"


@pytest.mark.skipif(not (LOGS / "fixed-wing.tlog").exists(), reason="sample logs not generated")
def test_label_timeline_says_it_replaced_an_existing_file(tmp_path):
    timeline = tmp_path / "windows.csv"
    args = ["label", str(LOGS / "fixed-wing.tlog"), "--format", "csv", "--timeline", str(timeline)]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0 and "replaced" not in first.stderr, first.stderr
    second = CliRunner().invoke(cli, args)
    assert second.exit_code == 0
    assert f"{timeline} (replaced the file that was there)" in second.stderr, second.stderr


def test_sim_record_says_it_replaced_an_existing_tlog(tmp_path):
    rec = tmp_path / "flight.tlog"
    rec.write_bytes(b"old")
    res = CliRunner().invoke(cli, ["sim", "--vehicles", "quadcopter:1", "--duration", "1", "--speed", "0",
                                   "--to", str(tmp_path / "raw.bin"), "--record", str(rec)])
    assert res.exit_code == 0, res.output
    assert "replaced the file that was there" in res.stderr and rec.read_bytes() != b"old"
