"""Ctrl-C during ``mavclass label`` keeps the logs already labelled: they are written as usual, and the
exit status is 130 (issue 22 item 17)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.labelling import fleet

LOGS = Path(__file__).resolve().parents[1] / "logs"
needs_logs = pytest.mark.skipif(not (LOGS / "fixed-wing.tlog").exists(), reason="sample logs not generated")


@needs_logs
def test_ctrl_c_writes_the_logs_done_and_exits_130(tmp_path, monkeypatch):
    names = ["a.tlog", "b.tlog", "c.tlog"]
    for name in names:
        (tmp_path / name).symlink_to(LOGS / "fixed-wing.tlog")
    real = fleet.label_file

    def interrupted_at_b(path, **kw):
        if Path(path).name == "b.tlog":
            raise KeyboardInterrupt
        return real(path, **kw)

    monkeypatch.setattr(fleet, "label_file", interrupted_at_b)
    res = CliRunner().invoke(cli, ["label", str(tmp_path), "--format", "csv", "--jobs", "1"])
    assert res.exit_code == 130, res.output
    rows = res.stdout.strip().splitlines()[1:]
    assert len(rows) == 1 and "a.tlog" in rows[0] and "fixed-wing" in rows[0]
    assert "interrupted: 1 of 3 log(s) labelled" in res.stderr


@needs_logs
def test_sigint_to_a_pool_run_keeps_what_is_done(tmp_path):
    psutil = pytest.importorskip("psutil")
    n = 400  # a few seconds of work for two workers: labelling a small log takes ~0.05 s on a quiet machine
    for i in range(n):
        (tmp_path / f"f{i:03d}.tlog").symlink_to(LOGS / "three-vehicles-spoof.tlog")
    code = "from mavclass.cli.main import cli; cli()"
    proc = subprocess.Popen([sys.executable, "-c", code, "label", str(tmp_path), "--jobs", "2", "--format", "csv",
                             "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while len(psutil.Process(proc.pid).children()) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)  # until the pool's two workers run
        time.sleep(1.5)  # a few logs done, most still queued
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C reaches the whole process group
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    if proc.returncode == 0:  # the machine was fast enough to finish every log first
        assert len(out.strip().splitlines()) == 1 + n * 3
        return
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted:" in err and "Traceback" not in err, err[-2000:]
    assert out.startswith("file,")  # the CSV of the logs done, header first
    assert 0 < len(out.strip().splitlines()) - 1 < n * 3


def _dies_on_b(path: str) -> fleet.LogResult:
    """A unit of work whose worker dies (as out of memory would kill it) on the file named b."""
    if Path(path).stem == "b":
        os._exit(3)
    time.sleep(0.05)
    return fleet.LogResult([fleet.error_row(path, "done")])


def test_a_worker_that_dies_costs_error_rows_not_the_run():
    files = [f"/nonexistent/{name}.tlog" for name in "abcdefghij"]
    results = fleet._run_pool(_dies_on_b, files, 2, False)
    assert len(results) == len(files)  # every file has its row, in order
    rows = [r.rows[0] for r in results]
    assert [r["file"] for r in rows] == files
    assert "worker failed" in rows[1]["error"], rows[1]
