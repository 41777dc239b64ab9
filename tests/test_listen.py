"""``mavclass listen``: the monitor loop and JSON lines (unit, fake link) and over loopback UDP."""

from __future__ import annotations

import io
import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rich.console import Console

from mavclass.live.monitor import JsonLineSink, Monitor, VehicleStatus, is_mismatch
from mavclass.live.table import render_table
from mavclass.telemetry.declared import MAV_TYPE_CLASS
from mavclass.telemetry.track import Track
from mavclass.telemetry.windowbatch import WindowBatch

CLASSES = ["quadcopter", "fixed-wing", "helicopter"]
REPO = Path(__file__).resolve().parents[1]


# --- unit: mismatch rule, JSON schema, table ----------------------------------------------------


def test_mismatch_rule():
    assert is_mismatch("quadcopter", "fixed-wing", 0.95, CLASSES)
    assert not is_mismatch("quadcopter", "fixed-wing", 0.85, CLASSES)  # not confident enough
    assert not is_mismatch("quadcopter", "quadcopter", 0.99, CLASSES)
    assert not is_mismatch("generic", "fixed-wing", 0.99, CLASSES)  # generic never mismatches
    assert not is_mismatch(None, "fixed-wing", 0.99, CLASSES)
    assert not is_mismatch("quadcopter", "ambiguous", 0.99, CLASSES)
    assert not is_mismatch("quadcopter", "fixed-wing", float("nan"), CLASSES)
    # certainly no fixed-wing, though unsure which rotorcraft: a fixed-wing claim is contradicted
    assert is_mismatch("fixed-wing", "rotorcraft", 0.99, CLASSES)
    assert not is_mismatch("fixed-wing", "rotorcraft", 0.6, CLASSES)
    assert not is_mismatch("helicopter", "rotorcraft", 0.99, CLASSES)  # rotorcraft includes it
    assert not is_mismatch("fixed-wing", "ambiguous", 0.99, CLASSES)
    assert not is_mismatch("fixed-wing", "invalid", 0.99, CLASSES)
    assert not is_mismatch("vtol", "fixed-wing", 0.99, CLASSES)  # a VTOL flies both ways


def test_json_line_has_the_contract_keys_and_no_nan():
    st = VehicleStatus(time=1.5, system_id=7, component_id=1, declared=None, label="ambiguous",
                       confidences={c: 1 / 3 for c in CLASSES}, motion=float("nan"), age=float("inf"))
    buf, buf2 = io.StringIO(), io.StringIO()
    sink = JsonLineSink([buf, buf2])
    sink.write(st, {"crc": 3})
    doc = json.loads(buf.getvalue())
    assert buf.getvalue() == buf2.getvalue() and buf.getvalue().endswith("\n")
    for key in ("time", "system_id", "component_id", "declared", "label", "confidences", "mismatch"):
        assert key in doc
    assert doc["declared"] is None and doc["mismatch"] is False and doc["motion"] is None and doc["age"] is None
    assert set(doc["confidences"]) == set(CLASSES) and doc["bad_packets"] == {"crc": 3}


def test_table_shows_rows_flags_and_bad_packets():
    rows = [
        VehicleStatus(time=0, system_id=1, component_id=1, declared="quadcopter", label="quadcopter",
                      confidences={"quadcopter": 0.97, "fixed-wing": 0.02, "helicopter": 0.01},
                      window_fill=1.0, rates={"position": 25.0, "attitude": 25.0}, age=0.1),
        VehicleStatus(time=0, system_id=2, component_id=1, declared="quadcopter", label="fixed-wing",
                      confidences={"quadcopter": 0.01, "fixed-wing": 0.98, "helicopter": 0.01},
                      mismatch=True, window_fill=1.0, age=5.0),
        VehicleStatus(time=0, system_id=3, component_id=1, declared=None, mav_type=0, window_fill=0.4),
        VehicleStatus(time=0, system_id=4, component_id=1, declared="helicopter", label="quadcopter",
                      confidences={"quadcopter": 0.6, "fixed-wing": 0.0, "helicopter": 0.4}, window_fill=1.0,
                      flight_label="quadcopter", flight_confidence=0.97, flight_windows=40, flight_mismatch=True),
    ]
    console = Console(file=io.StringIO(), width=220, color_system=None)
    console.print(render_table(rows, CLASSES, {"crc": 2, "unknown": 1}))
    text = console.file.getvalue()
    assert "MISMATCH" in text and "filling 40%" in text and "type 0" in text
    assert "bad packets 3" in text and "crc 2" in text and "0.98" in text
    row4 = next(line for line in text.splitlines() if line.strip("│ ").startswith("4 "))
    assert "MISMATCH (seen)" in row4 and "quadcopter 0.97" in row4
    assert "(seen)" not in next(line for line in text.splitlines() if line.strip("│ ").startswith("2 "))
    assert "quadcopter?" not in text and "no horizontal manoeuvre" not in text  # row 4 is sure: 0.97


def test_live_table_shows_the_rotorcraft_verdict_instead_of_a_guess_mark():
    """The old '?' mark on an unsure rotorcraft class is gone: the verdict itself is 'rotorcraft',
    with both rotorcraft classes' probability together; invalid verdicts show no confidence."""
    def row(sys_id: int, label: str, confidence: float | None, manoeuvring: int) -> VehicleStatus:
        return VehicleStatus(time=0, system_id=sys_id, component_id=1, declared="helicopter", label=label,
                             confidences={"quadcopter": 0.55, "fixed-wing": 0.0, "helicopter": 0.45},
                             label_confidence=confidence, window_fill=1.0, flight_label=label,
                             flight_confidence=confidence, flight_windows=6, flight_manoeuvring=manoeuvring)

    console = Console(file=io.StringIO(), width=220, color_system=None)
    console.print(render_table([row(7, "rotorcraft", 1.0, 0), row(8, "helicopter", 0.93, 2),
                                row(9, "invalid", float("nan"), 0)], CLASSES, {}))
    text = console.file.getvalue()
    lines = text.splitlines()
    row7 = next(line for line in lines if line.strip().startswith("7 "))
    assert row7.count("rotorcraft 1.00") == 2 and "?" not in row7  # this window and since seen
    row8 = next(line for line in lines if line.strip().startswith("8 "))
    assert row8.count("helicopter 0.93") == 2 and "?" not in row8
    row9 = next(line for line in lines if line.strip().startswith("9 "))
    assert "invalid" in row9 and "nan" not in row9
    assert "guess" not in text and "no horizontal manoeuvre" not in text
    assert row(7, "rotorcraft", 1.0, 0).to_json()["confidence"] == 1.0
    assert row(7, "rotorcraft", 1.0, 0).to_json()["flight_manoeuvring"] == 0


# --- unit: the monitor loop over real Tracks and the real window builder, fake classifier ---------


class FakeClassifier:
    """Calls a window 'fixed-wing' when it moves faster than 10 m/s, else 'quadcopter'."""

    class_names = CLASSES
    window_seconds = 2.0
    rate = 25.0
    gamma = 10.0

    def __init__(self):
        self.calls = []

    def classify(self, windows: WindowBatch):
        self.calls.append(len(windows))
        speed = np.linalg.norm(windows.states[:, :, 3:6], axis=-1).mean(axis=1)
        idx = np.where(speed > 10, 1, 0)
        probs = np.full((len(windows), 3), 0.02)
        probs[np.arange(len(windows)), idx] = 0.96

        class C:
            pass

        c = C()
        c.probabilities, c.labels = probs, [CLASSES[i] for i in idx]
        c.informative, c.reasons, c.losses = np.ones(len(windows), bool), [""] * len(windows), -probs
        return c


def moving_track(sysid: int, speed: float, seconds: float, mav_type: int) -> Track:
    t = np.arange(0, seconds * 1000, 40.0) + 5000
    pos = np.zeros((len(t), 6))
    pos[:, 0] = speed * (t - t[0]) / 1000.0
    pos[:, 3] = speed
    att = np.zeros((len(t), 6))
    att[:, 2] = 0.01 * np.arange(len(t))
    att[:, 5] = 0.25
    tr = Track.from_arrays(t, pos, t + 7, att, key=(sysid, 1), mav_type=mav_type, autopilot=3, ring=True, capacity=4096)
    tr.last_seen = 1000.0
    return tr


class FakeLink:
    def __init__(self, tracks):
        self.tracks = {tr.key: tr for tr in tracks}
        self.requests = []

    def snapshot(self, last_seconds=None):
        return {k: t.copy(last_seconds) for k, t in self.tracks.items()}

    def track(self, key, last_seconds=None, since_ms=None):
        t = self.tracks.get(key)
        return None if t is None else t.copy(last_seconds)

    def request_message_interval(self, sysid, compid, rate):
        self.requests.append((sysid, compid, rate))


def test_monitor_batches_vehicles_flags_spoof_and_waits_for_a_full_window():
    link = FakeLink([moving_track(1, 2.0, 3, 2), moving_track(2, 20.0, 3, 2), moving_track(3, 20.0, 3, 1),
                     moving_track(4, 2.0, 1.0, 2)])
    clf = FakeClassifier()
    mon = Monitor(link, clf, refresh=0.5)
    fresh = mon.poll(now=1000.5)
    assert clf.calls == [3]  # one batched call; vehicle 4 has only 1 s of a 2 s window
    by = {st.system_id: st for st in fresh}
    assert by[1].label == "quadcopter" and not by[1].mismatch
    assert by[2].label == "fixed-wing" and by[2].mismatch  # declares a quadrotor, flies like a plane
    assert by[3].label == "fixed-wing" and not by[3].mismatch
    assert 4 not in by and mon.status[(4, 1)].label is None and 0.4 < mon.status[(4, 1)].window_fill < 0.6
    assert by[1].latency is not None and by[1].latency > 0  # wall time from last receipt to label
    assert sorted(r[0] for r in link.requests) == [1, 2, 3, 4]  # autopilots asked for the streams, once
    # the evidence since first seen is label's grid: a window counts once the data after it are in
    assert by[2].flight_label is None and by[2].flight_windows == 0
    # no new data: nothing re-evaluated, the label is kept
    assert mon.poll(now=1002.0) == [] and mon.status[(2, 1)].mismatch
    # the last pass closes the spans: every grid window counts, as in label (2 s windows every 1 s)
    from mavclass.telemetry.windows import build_windows

    n_grid = len(build_windows(link.tracks[(2, 1)], 2.0, 25.0, hop=1.0))
    by = {st.system_id: st for st in mon.poll(now=1002.5, force=True)}
    assert sorted(by) == [1, 2, 3]
    assert by[2].flight_label == "fixed-wing" and by[2].flight_windows == n_grid >= 1
    assert by[2].flight_confidence > 0.9
    assert by[2].flight_mismatch and not by[1].flight_mismatch and not by[3].flight_mismatch
    doc = by[1].to_json()
    assert doc["flight_label"] == "quadcopter" and doc["flight_windows"] == n_grid and doc["flight_mismatch"] is False
    # a vehicle evicted by the link is forgotten
    del link.tracks[(3, 1)]
    mon.poll(now=1003.0)
    assert (3, 1) not in mon.status
    assert math.isclose(mon.status[(1, 1)].window_fill, 1.0)
    # streams at the wanted 25 Hz: not asked again, even after REQUEST_AGAIN
    mon.poll(now=1100.0)
    assert sorted(r[0] for r in link.requests) == [1, 2, 3, 4]
    mon.rate = 50.0  # now they are too slow: asked again, then not before REQUEST_AGAIN s
    mon.poll(now=1110.0)
    assert sorted(r[0] for r in link.requests[4:]) == [1, 2, 4] and link.requests[-1][2] == 50.0
    mon.poll(now=1120.0)
    assert len(link.requests) == 7
    mon.poll(now=1141.0)
    assert len(link.requests) == 10


def test_monitor_caps_the_batch_and_serves_the_longest_waiting_first():
    link = FakeLink([moving_track(i, 2.0, 3, 2) for i in range(1, 11)])
    clf = FakeClassifier()
    mon = Monitor(link, clf, refresh=0.5, max_batch=3)
    first = [st.system_id for st in mon.poll(now=1000.0)]
    for tr in link.tracks.values():  # new data for everyone
        tr.position.extend(np.array([tr.position.last_time + 40.0]), np.zeros((1, 6)))
    second = [st.system_id for st in mon.poll(now=1000.1)]
    assert len(first) == 3 and len(second) == 3 and not set(first) & set(second)
    assert clf.calls == [3, 3]
    for tr in link.tracks.values():
        tr.position.extend(np.array([tr.position.last_time + 40.0]), np.zeros((1, 6)))
    # however often a vehicle is classified, its evidence is label's grid windows, each counted once
    times_classified = {i: int(i in first) + int(i in second) for i in range(1, 11)}
    for k in range(6):
        for st in mon.poll(now=1001.0 + k):
            times_classified[st.system_id] += 1
        for tr in link.tracks.values():
            tr.position.extend(np.array([tr.position.last_time + 40.0]), np.zeros((1, 6)))
    assert max(times_classified.values()) >= 2
    mon.poll(now=1010.0, force=True)
    from mavclass.telemetry.windows import build_windows

    for i in times_classified:
        grid = build_windows(link.tracks[(i, 1)], 2.0, 25.0, hop=1.0)
        assert mon.status[(i, 1)].flight_windows == len(grid) >= 2
        assert mon.status[(i, 1)].flight_label == "quadcopter"


# --- loopback: the simulator streaming to `mavclass listen --json` --------------------------------

SPEED = 3.0


@pytest.fixture(scope="module")
def fleet():
    """Three honest vehicles and a fixed-wing declaring another type, 30 s of missions."""
    from mavclass.cli.demo_cmd import build_demo_fleet

    return build_demo_fleet("quadcopter:1,fixed-wing:1,helicopter:1", "fixed-wing", 30.0, seed=3)


def _lines(text: str) -> list[dict]:
    return [json.loads(line) for line in text.splitlines() if line.strip().startswith("{")]


def test_listen_json_labels_every_simulated_vehicle_and_flags_the_spoofer(fleet, tmp_path):
    from click.testing import CliRunner

    from mavclass.bench.live_bench import udp_queue
    from mavclass.cli.main import cli
    from mavclass.live.session import free_udp_port
    from sim.mavlink.streamer import start_streaming

    port = free_udp_port()
    out = tmp_path / "out.jsonl"
    streaming: dict = {}

    def stream_once_bound() -> None:
        # the stream starts when the listener's port is bound: on a loaded machine the listener's
        # start-up (torch, the model) took most of its 9 s, and the flight was over before it listened
        deadline = time.monotonic() + 60
        while udp_queue(port) is None and time.monotonic() < deadline:
            time.sleep(0.02)
        streaming["t0"] = time.time()
        streaming["run"] = start_streaming([f.vehicle for f in fleet], f"udpout:127.0.0.1:{port}", SPEED)

    starter = threading.Thread(target=stream_once_bound, daemon=True)
    starter.start()
    try:
        res = CliRunner().invoke(cli, ["listen", f"udpin:127.0.0.1:{port}", "--json", "--duration", "9",
                                       "--out", str(out)])
    finally:
        starter.join(65)
        if "run" in streaming:
            thread, stop, _ = streaming["run"]
            stop.set()
            thread.join(5)
    t0 = streaming["t0"]
    assert res.exit_code == 0, res.output
    lines = _lines(res.output)
    assert lines and out.read_text().splitlines() == [ln for ln in res.output.splitlines() if ln.startswith("{")]
    truth = {f.vehicle.sysid: f.vehicle.kind for f in fleet}
    spoofer = next(f.vehicle.sysid for f in fleet if MAV_TYPE_CLASS.get(f.vehicle.declared_type) != f.vehicle.kind)
    window_wall = 10.0 / SPEED
    problems = []
    for sysid, kind in truth.items():
        mine = [ln for ln in lines if ln["system_id"] == sysid]
        if not mine:
            problems.append(f"no update for vehicle {sysid}")
            continue
        for key in ("time", "component_id", "declared", "label", "confidences", "mismatch"):
            assert key in mine[0]
        if mine[0]["time"] - t0 > window_wall + 3.0:
            problems.append(f"vehicle {sysid}: first label {mine[0]['time'] - t0:.1f} s after start")
        labels = [ln["label"] for ln in mine]
        # a multirotor or helicopter may be the unresolved rotorcraft verdict, never the wrong class
        accepted = {kind, "rotorcraft"} if kind in ("quadcopter", "helicopter") else {kind}
        if labels[0] not in accepted or labels[-1] not in accepted or any(lab in CLASSES and lab != kind
                                                                          for lab in labels):
            problems.append(f"vehicle {sysid} is a {kind}, labelled {labels}")
        if mine[-1]["mismatch"] is not (sysid == spoofer):
            problems.append(f"vehicle {sysid} (spoofer: {sysid == spoofer}) mismatch={mine[-1]['mismatch']} "
                            f"declared {mine[-1]['declared']} confidences {mine[-1]['confidences']}")
    assert not problems, "\n".join(problems)


# --- replay: a .tlog through the live path gives the labels `label` gives -------------------------

SPOOF_LOG = REPO / "logs" / "three-vehicles-spoof.tlog"


def test_replay_of_a_file_without_mavlink_is_an_error_not_an_empty_table(tmp_path):
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    text = tmp_path / "notes.tlog"
    text.write_text("this is not telemetry\n" * 50)
    res = CliRunner().invoke(cli, ["listen", "--replay", str(text), "--json"])
    assert res.exit_code == 2, res.output  # refused before the model loads (issue 22 item 8)
    assert "not a log this tool reads" in res.output and "listen replays .tlog telemetry logs" in res.output
    assert "Traceback" not in res.output
    mid_record = tmp_path / "garbled.tlog"  # MAVLink-like bytes that hold no packet
    mid_record.write_bytes(b"\xfe\x00" * 500)
    res = CliRunner().invoke(cli, ["listen", "--replay", str(mid_record), "--json"])
    assert res.exit_code == 1 and "no MAVLink packets found" in res.output, res.output


@pytest.mark.skipif(not SPOOF_LOG.exists(), reason="sample logs not generated")
def test_replay_gives_the_same_labels_as_label_and_records_the_telemetry(tmp_path):
    from collections import Counter

    from click.testing import CliRunner

    from mavclass.cli.main import cli
    from mavclass.telemetry.tlog import read_tlog

    runner = CliRunner()
    rec = tmp_path / "rec.tlog"
    res = runner.invoke(cli, ["listen", "--replay", str(SPOOF_LOG), "--speed", "10", "--json", "--record", str(rec)])
    assert res.exit_code == 0, res.output
    lines = _lines(res.output)
    lab = runner.invoke(cli, ["label", str(SPOOF_LOG), "--format", "json"])
    assert lab.exit_code == 0, lab.output
    expected = {r["system_id"]: (r["label"], r["mismatch"]) for r in json.loads(lab.output)}
    got, windows = {}, {}
    for sysid in expected:
        votes = Counter(ln["label"] for ln in lines if ln["system_id"] == sysid and ln["label"] != "ambiguous")
        windows[sysid] = votes.most_common(1)[0][0] if votes else None
        got[sysid] = [ln["flight_label"] for ln in lines if ln["system_id"] == sysid][-1]
    # the "since seen" verdict at the end is label's verdict (it pools the flight-level trim evidence
    # too, so it may name a rotorcraft class where the windows say rotorcraft); the windows agree
    # with it at the coarse level
    assert got == {k: v[0] for k, v in expected.items()}, (got, expected)
    # ... from the same trim fit: the last line's roll trim and heading spread are label's, and the
    # heading spread only grows as the flight goes on
    rows = {r["system_id"]: r for r in json.loads(lab.output)}
    for sysid, row in rows.items():
        mine = [ln for ln in lines if ln["system_id"] == sysid]
        for key in ("roll_trim_deg", "roll_trim_se_deg", "heading_spread_deg"):
            live, offline = mine[-1][f"flight_{key}"], row[key]
            assert (live is None) == (offline is None), (sysid, key, live, offline)
            if offline is not None:
                assert live == pytest.approx(offline, abs=0.06), (sysid, key, live, offline)
        spreads = [ln["flight_heading_spread_deg"] for ln in mine if ln["flight_heading_spread_deg"] is not None]
        assert spreads == sorted(spreads), (sysid, spreads)
    assert any(r["roll_trim_deg"] is not None for r in rows.values())
    coarse = {"quadcopter": "rotorcraft", "helicopter": "rotorcraft"}
    assert {k: coarse.get(v, v) for k, v in windows.items()} == {k: coarse.get(v[0], v[0]) for k, v in expected.items()}
    recorded = read_tlog(rec)
    assert sorted(k[0] for k in recorded) == sorted(expected)
    original = read_tlog(SPOOF_LOG)
    for key, tr in original.items():  # loopback UDP: nothing lost
        assert len(recorded[key].position) == len(tr.position)


@pytest.mark.skipif(not SPOOF_LOG.exists(), reason="sample logs not generated")
def test_ctrl_c_exits_cleanly_with_every_line_written(tmp_path):
    import signal
    import subprocess
    import sys

    out = tmp_path / "out.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", "from mavclass.cli.main import cli; cli()", "listen", "--replay", str(SPOOF_LOG),
                             "--speed", "2", "--json", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not (out.exists() and out.read_text().count("\n") >= 3):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr
    lines = out.read_text().splitlines()
    assert len(lines) >= 3 and lines == stdout.splitlines()
    assert all(json.loads(line)["system_id"] in (1, 2, 3) for line in lines)


@pytest.mark.skipif(not SPOOF_LOG.exists(), reason="sample logs not generated")
def test_replay_windows_match_the_label_timeline_window_by_window(tmp_path):
    """The live path and the file path build the same windows: each replayed label agrees with
    the label timeline's window ending at (nearly) the same time, whatever the model's quality."""
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    runner = CliRunner()
    res = runner.invoke(cli, ["listen", "--replay", str(SPOOF_LOG), "--speed", "10", "--json"])
    assert res.exit_code == 0, res.output
    lines = _lines(res.output)
    # the file path at full precision (the --timeline CSV rounds times to 4 significant digits:
    # 1118.747 s reads 1119, too coarse to pair windows 0.1 s apart)
    from mavclass.labelling.fleet import label_logs

    tl = label_logs([SPOOF_LOG], hop=0.1).timeline
    assert len(tl)
    same, diffs = 0, []
    for ln in lines:
        rows = tl[tl["system_id"] == ln["system_id"]]
        row = rows.iloc[int(np.argmin(np.abs(rows["t_end"].to_numpy() - ln["t_window_end"])))]
        assert abs(row["t_end"] - ln["t_window_end"]) <= 0.1
        same += row["label"] == ln["label"]
        diffs.append(max(abs(row[f"p_{c}"] - ln["confidences"][c]) for c in CLASSES))
    assert len(lines) >= 6
    assert same / len(lines) >= 0.9, (same, len(lines))  # a flip allowed right at a decision boundary
    assert float(np.median(diffs)) < 0.02 and max(diffs) < 0.15, diffs


def test_user_mistakes_give_one_line_errors_not_tracebacks(tmp_path):
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    runner = CliRunner()
    for args in (["udpin:127.0.0.1:99999", "--duration", "1"], ["/dev/ttyNOPE", "--duration", "1"],
                 ["--model", str(tmp_path / "none.pt")], ["--duration", "-1"]):
        res = runner.invoke(cli, ["listen", *args])
        assert res.exit_code != 0 and res.exception is None or isinstance(res.exception, SystemExit), args
        assert "Traceback" not in res.output and "Error" in res.output, (args, res.output)
    bad_model = tmp_path / "bad.pt"
    bad_model.write_bytes(b"not a model")
    res = runner.invoke(cli, ["listen", "--model", str(bad_model), "--duration", "1"])
    assert res.exit_code == 1 and str(bad_model) in res.output, res.output


def test_monitor_survives_a_failing_window_builder_and_classifier():
    link = FakeLink([moving_track(1, 2.0, 3, 2), moving_track(2, 20.0, 3, 2)])

    def bad_window(track, seconds, rate):
        if track.key[0] == 1:
            raise RuntimeError("hostile data")
        from mavclass.telemetry.windows import latest_window

        return latest_window(track, seconds, rate)

    clf = FakeClassifier()
    mon = Monitor(link, clf, latest_window=bad_window)
    assert [st.system_id for st in mon.poll(now=1000.0)] == [2]
    assert mon.errors == {"window:RuntimeError": 1}

    def boom(windows):
        raise FloatingPointError("overflow")

    clf.classify = boom
    tr = link.tracks[(2, 1)]
    tr.position.extend(np.array([tr.position.last_time + 40.0]), np.zeros((1, 6)))
    assert mon.poll(now=1001.0) == []
    assert mon.errors["classify:FloatingPointError"] == 1
    assert mon.bad_packets()["monitor:window:RuntimeError"] == 2


def test_a_generic_declared_type_is_null_in_json_and_never_mismatches():
    link = FakeLink([moving_track(9, 20.0, 3, 0)])  # MAV_TYPE_GENERIC, flies like a plane
    (st,) = Monitor(link, FakeClassifier()).poll(now=1000.0)
    doc = st.to_json()
    assert doc["declared"] is None and doc["declared_name"] == "generic"
    assert doc["label"] == "fixed-wing" and doc["mismatch"] is False


def test_an_autopilot_peer_is_asked_for_both_streams_at_the_model_rate():
    import threading

    from pymavlink import mavutil

    from mavclass.live.session import ListenConfig, free_udp_port, run_listen

    port = free_udp_port()
    cfg = ListenConfig(connection=f"udpin:127.0.0.1:{port}", duration=2.5, table=False)
    runner = threading.Thread(target=run_listen, args=(cfg, FakeClassifier()), kwargs={"stdout": io.StringIO()})
    runner.start()
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=7, source_component=1)
    asked = {}
    deadline = time.time() + 2.5
    while time.time() < deadline and len(asked) < 2:
        peer.mav.heartbeat_send(2, 3, 0, 0, 4)  # quadrotor, ArduPilot
        peer.mav.attitude_send(int(time.time() * 1000) % 100000, 0, 0, 0, 0, 0, 0)
        m = peer.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.2)
        if m is not None and m.command == 511 and m.target_system == 7:
            asked[int(m.param1)] = m.param2
    runner.join(10)
    peer.close()
    assert asked == {32: 1e6 / FakeClassifier.rate, 30: 1e6 / FakeClassifier.rate}


def test_monitor_counts_the_manoeuvring_windows_of_each_vehicle_since_first_seen():
    steady = moving_track(1, 2.0, 3, 2)  # a straight line at constant speed: no manoeuvre
    t_ms = np.arange(0, 3000, 40.0) + 5000
    t = (t_ms - t_ms[0]) / 1000.0
    pos = np.zeros((len(t), 6))  # a circle at 2 m/s: the ground velocity swings by +-2 m/s
    pos[:, 0], pos[:, 1] = np.sin(2.0 * t), 1.0 - np.cos(2.0 * t)
    pos[:, 3], pos[:, 4] = 2.0 * np.cos(2.0 * t), 2.0 * np.sin(2.0 * t)
    att = np.zeros((len(t), 6))
    att[:, 2], att[:, 5] = 2.0 * t, 2.0
    turning = Track.from_arrays(t_ms, pos, t_ms + 7, att, key=(2, 1), mav_type=2, autopilot=3, ring=True,
                                capacity=4096)
    turning.last_seen = 1000.0
    mon = Monitor(FakeLink([steady, turning]), FakeClassifier(), refresh=0.5)
    by = {st.system_id: st for st in mon.poll(now=1000.0, force=True)}
    from mavclass.telemetry.windows import build_windows

    grid = build_windows(turning, 2.0, 25.0, hop=1.0)
    assert by[1].flight_windows == len(build_windows(steady, 2.0, 25.0, hop=1.0)) >= 1
    assert by[1].flight_manoeuvring == 0
    assert by[2].flight_windows == len(grid) and by[2].flight_manoeuvring == int(grid.manoeuvring.sum()) >= 1
    assert by[2].to_json()["flight_manoeuvring"] == by[2].flight_manoeuvring


def test_json_mode_keeps_stdout_for_json_while_pymavlink_retries_a_tcp_link(fleet, monkeypatch):
    """pymavlink prints "[Errno 111] Connection refused sleeping" on stdout while a tcp: peer is not up:
    in --json mode that goes to stderr, with the "waiting for telemetry" line; stdout is JSON only."""
    import socket
    import threading

    from click.testing import CliRunner

    import mavclass.telemetry.live as live
    from mavclass.cli.main import cli
    from mavclass.live.session import free_udp_port
    from sim.mavlink.encoder import encode_stream

    port = free_udp_port()
    packets = b"".join(p for _, p in encode_stream([f.vehicle for f in fleet[:1]]))
    done, opening = threading.Event(), threading.Event()
    real_open = live.open_connection

    def open_connection(*args, **kwargs):
        opening.set()
        return real_open(*args, **kwargs)

    monkeypatch.setattr(live, "open_connection", open_connection)

    def late_autopilot() -> None:  # a TCP autopilot that comes up after the listener first tried
        opening.wait(30)
        time.sleep(0.4)
        with socket.create_server(("127.0.0.1", port)) as srv:
            srv.settimeout(10)
            conn, _ = srv.accept()
            with conn:
                conn.sendall(packets)
                done.wait(15)

    th = threading.Thread(target=late_autopilot, daemon=True)
    th.start()
    try:
        res = CliRunner().invoke(cli, ["listen", f"tcp:127.0.0.1:{port}", "--json", "--duration", "2.5", "--no-request"])
    finally:
        done.set()
        th.join(5)
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines and all(json.loads(line)["system_id"] == fleet[0].vehicle.sysid for line in lines), res.stdout[:300]
    assert "Connection refused" in res.stderr and f"waiting for telemetry on tcp:127.0.0.1:{port}" in res.stderr


@pytest.mark.parametrize("connection", ["foo:bar", "udpin:host:notaport", "udpin:127.0.0.1:99999",
                                        "missing-file.tlog", "/dev/ttyNOPE"])
def test_a_bad_connection_string_is_one_line_listing_the_accepted_forms(connection):
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    for args, forms in ((["listen", connection], ("udpin:", "udpout:", "tcp:", "tcpin:", "serial", ".tlog")),
                        (["listen", "--forward", connection], ("udpout:", "tcp:", "serial"))):
        res = CliRunner().invoke(cli, [*args, "--duration", "1"])
        assert res.exit_code == 2, (args, res.output)
        assert res.stdout == "" and len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert "accepted forms" in res.stderr and "Traceback" not in res.stderr
        for form in forms:
            assert form in res.stderr, (form, res.stderr)
