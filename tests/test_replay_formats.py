"""``listen --replay`` (and a log file as the connection) plays .tlog telemetry and refuses any other
file clearly, saying what it is and that ``label`` reads it (issue 22 item 8); ``--speed 0`` is as fast
as possible, as for ``sim`` (item 11)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli

LOGS = Path(__file__).resolve().parents[1] / "logs"
needs_logs = pytest.mark.skipif(not (LOGS / "fixed-wing.bin").exists(), reason="sample logs not generated")


@needs_logs
@pytest.mark.parametrize("as_replay", [True, False])
def test_a_dataflash_log_is_refused_as_a_replay_or_a_connection_naming_label(as_replay):
    log = str(LOGS / "fixed-wing.bin")
    args = ["listen", "--replay", log] if as_replay else ["listen", log]
    res = CliRunner().invoke(cli, [*args, "--json", "--duration", "1"])
    assert res.exit_code == 2, res.output
    assert "is an ArduPilot DataFlash log" in res.stderr and f"mavclass label {log}" in res.stderr
    assert res.stdout == "" and "Traceback" not in res.output


def test_a_ulog_and_random_bytes_are_refused(tmp_path):
    ulg = tmp_path / "flight.ulg"
    ulg.write_bytes(b"ULog\x01\x12\x35" + bytes(64))
    noise = tmp_path / "noise.bin"
    noise.write_bytes(bytes(range(7, 250)) * 8)
    for path, says in ((ulg, "is a PX4 ULog"), (noise, "not a log this tool reads")):
        for args in (["listen", "--replay", str(path)], ["listen", str(path)]):
            res = CliRunner().invoke(cli, [*args, "--duration", "1"])
            assert res.exit_code == 2 and says in res.stderr, (args, res.output)


@needs_logs
def test_replay_at_speed_zero_runs_unpaced_and_labels_every_vehicle():
    res = CliRunner().invoke(cli, ["listen", "--replay", str(LOGS / "three-vehicles-spoof.tlog"), "--speed", "0",
                                   "--json"])
    assert res.exit_code == 0, res.output
    last = {}
    for line in res.stdout.splitlines():
        rec = json.loads(line)
        last[rec["system_id"]] = rec
    assert sorted(last) == [1, 2, 3] and all(r["flight_label"] for r in last.values())
    assert CliRunner().invoke(cli, ["listen", "--replay", str(LOGS / "fixed-wing.tlog"), "--speed", "-1"]).exit_code == 2


@needs_logs
def test_a_fast_replay_is_judged_on_the_logs_own_clock():
    # issue 22 item 16: --refresh was wall-clock, so --speed 100 gave a few JSON lines in all
    log = LOGS / "three-vehicles-spoof.tlog"  # 60 s of three vehicles, 10-s windows
    res = CliRunner().invoke(cli, ["listen", "--replay", str(log), "--speed", "100", "--json", "--refresh", "0.5"])
    assert res.exit_code == 0, res.output
    per_vehicle: dict[int, int] = {}
    for line in res.stdout.splitlines():
        sys_id = json.loads(line)["system_id"]
        per_vehicle[sys_id] = per_vehicle.get(sys_id, 0) + 1
    expected = (60 - 10) / 0.5  # one verdict per refresh of the log's time once a window is full
    assert sorted(per_vehicle) == [1, 2, 3]
    assert all(0.8 * expected <= n <= 1.3 * expected for n in per_vehicle.values()), per_vehicle
