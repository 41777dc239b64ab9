"""The emitter: telemetry schedule, MAVLink 2 packets of several vehicles, paced UDP streaming, ``mavclass sim``."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sim.airframes import CLASS_NAMES, MAV_TYPES
from sim.mavlink.encoder import EmittedVehicle, count_messages, declared_mav_type, encode_stream
from sim.mavlink.fleet import fly_fleet, parse_vehicles
from sim.mavlink.schedule import interpolate_states, vehicle_telemetry, wrap_pi
from sim.mavlink.streamer import start_streaming, stream_vehicles


def synthetic_flight(seconds: float = 10.0, rate: float = 100.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth trajectory with every state moving and yaw crossing +-pi several times."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate) + 1) / rate
    a = rng.uniform(0.5, 2.0, size=12)
    w = rng.uniform(0.2, 1.5, size=12)
    a[7] = min(a[7], 1.2)  # pitch stays inside +-90 deg, as ATTITUDE reports it
    x = a * np.sin(w * t[:, None] + rng.uniform(0, 6, size=12))
    x[:, 8] = wrap_pi(1.3 * t + 3.0)  # yaw sweeps through +-pi
    return t, x


def decode(packets: list[bytes]) -> list:
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = False
    out = []
    for p in packets:
        msgs = parser.parse_buffer(p)
        assert msgs is not None and len(msgs) == 1, "each packet is exactly one MAVLink message"
        out.extend(msgs)
    return out


def make_vehicles(declare: str = "true", seconds: float = 10.0, seed: int = 1) -> list[EmittedVehicle]:
    rng = np.random.default_rng(seed)
    vehicles = []
    for i, kind in enumerate(CLASS_NAMES):
        t, x = synthetic_flight(seconds, seed=seed + i)
        tel = vehicle_telemetry(t, x, position_rate=25 if i != 1 else 10, attitude_rate=25 if i != 2 else 50,
                                rng=rng)
        vehicles.append(EmittedVehicle(i + 1, kind, declared_mav_type(kind, declare, rng), tel))
    return vehicles


def test_schedule_rates_jitter_and_values() -> None:
    t, x = synthetic_flight(20.0)
    tel = vehicle_telemetry(t, x, position_rate=25, attitude_rate=40, jitter=0.1,
                            rng=np.random.default_rng(3), boot_ms=123_456)
    for ms, rate in ((tel.position_time_ms, 25), (tel.attitude_time_ms, 40), (tel.heartbeat_time_ms, 1)):
        assert ms.dtype == np.int64
        d = np.diff(ms)
        assert d.min() > 0, "a stream never reorders"
        period = 1000.0 / rate
        assert d.min() >= np.floor(period * 0.9) - 1 and d.max() <= np.ceil(period * 1.1) + 1
        assert d.std() > 0.5 if rate > 1 else True, "send times jitter"
        assert abs(len(ms) - 20 * rate) <= 2
        assert ms[0] >= 123_456 and ms[-1] <= 123_456 + 20_000
    assert tel.position.dtype == np.float32 and tel.attitude.dtype == np.float32
    tp = (tel.position_time_ms - 123_456) / 1000.0
    np.testing.assert_array_equal(tel.position, interpolate_states(t, x, tp, slice(0, 6)).astype(np.float32))
    # against a plain per-column np.interp, independently of the helper
    np.testing.assert_allclose(tel.position[:, 0], np.interp(tp, t, x[:, 0]), atol=1e-5)
    ta = (tel.attitude_time_ms - 123_456) / 1000.0
    yaw_true = wrap_pi(1.3 * ta + 3.0)
    err = wrap_pi(tel.attitude[:, 2].astype(np.float64) - yaw_true)
    assert np.abs(err).max() < 1e-5, "yaw interpolated unwrapped, then wrapped (no sweep back at +-pi)"
    assert tel.attitude[:, 2].min() >= -np.pi - 1e-6 and tel.attitude[:, 2].max() <= np.pi + 1e-6
    np.testing.assert_allclose(tel.attitude[:, 3], np.interp(ta, t, x[:, 9]), atol=1e-5)


def test_schedule_is_seeded_and_rejects_bad_rates() -> None:
    t, x = synthetic_flight(5.0)
    a = vehicle_telemetry(t, x, rng=np.random.default_rng(7))
    b = vehicle_telemetry(t, x, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.attitude_time_ms, b.attitude_time_ms)
    assert a.boot_ms == b.boot_ms
    with pytest.raises(ValueError):
        vehicle_telemetry(t, x, position_rate=0, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        vehicle_telemetry(t, x, jitter=1.5, rng=np.random.default_rng(0))
    with pytest.raises(ValueError):
        vehicle_telemetry(t, x[:, :6], rng=np.random.default_rng(0))


def test_declared_types() -> None:
    rng = np.random.default_rng(0)
    for kind in CLASS_NAMES:
        assert declared_mav_type(kind, "true", rng) == MAV_TYPES[kind]
        assert declared_mav_type(kind, "generic", rng) == mavlink2.MAV_TYPE_GENERIC
        spoofed = {declared_mav_type(kind, "spoof", rng) for _ in range(30)}
        others = {MAV_TYPES[k] for k in CLASS_NAMES if k != kind}
        assert spoofed == others, "spoof picks among the other classes' types, never its own"
    with pytest.raises(ValueError):
        declared_mav_type("quadcopter", "lie", rng)


@pytest.mark.parametrize("declare", ["true", "generic", "spoof"])
def test_encoded_packets_decode_to_what_was_scheduled(declare: str) -> None:
    vehicles = make_vehicles(declare)
    stream = list(encode_stream(vehicles))
    assert len(stream) == count_messages(vehicles)
    times = [t for t, _ in stream]
    assert times == sorted(times), "one time-ordered stream"
    assert all(p[0] == 0xFD for _, p in stream), "MAVLink 2"
    msgs = decode([p for _, p in stream])
    by = {v.sysid: v for v in vehicles}
    seen: dict[tuple[int, str], list] = {}
    for m in msgs:
        assert m.get_srcComponent() == 1
        seen.setdefault((m.get_srcSystem(), m.get_type()), []).append(m)
    assert {s for s, _ in seen} == set(by)
    for sysid, v in by.items():
        tel = v.telemetry
        hb = seen[(sysid, "HEARTBEAT")]
        assert {m.type for m in hb} == {v.declared_type}
        if declare == "true":
            assert hb[0].type == MAV_TYPES[v.kind]
        elif declare == "generic":
            assert hb[0].type == mavlink2.MAV_TYPE_GENERIC
        else:
            assert hb[0].type != MAV_TYPES[v.kind] and hb[0].type in MAV_TYPES.values()
        assert hb[0].autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb[0].base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb[0].base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb[0].custom_mode == (10 if hb[0].type == mavlink2.MAV_TYPE_FIXED_WING else 3), "ArduPilot AUTO"
        assert hb[0].system_status == mavlink2.MAV_STATE_ACTIVE
        assert abs(len(hb) - 10) <= 1, "HEARTBEAT at 1 Hz"
        pos = seen[(sysid, "LOCAL_POSITION_NED")]
        att = seen[(sysid, "ATTITUDE")]
        pos_ms = np.array([m.time_boot_ms for m in pos])
        att_ms = np.array([m.time_boot_ms for m in att])
        assert np.all(np.diff(pos_ms) > 0) and np.all(np.diff(att_ms) > 0)
        np.testing.assert_array_equal(pos_ms, tel.position_time_ms)
        np.testing.assert_array_equal(att_ms, tel.attitude_time_ms)
        got_pos = np.array([[m.x, m.y, m.z, m.vx, m.vy, m.vz] for m in pos], dtype=np.float32)
        got_att = np.array([[m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed] for m in att],
                           dtype=np.float32)
        np.testing.assert_array_equal(got_pos, tel.position)
        np.testing.assert_array_equal(got_att, tel.attitude)
        pos_rate = (len(pos_ms) - 1) / ((pos_ms[-1] - pos_ms[0]) / 1000.0)
        att_rate = (len(att_ms) - 1) / ((att_ms[-1] - att_ms[0]) / 1000.0)
        want_pos = 10 if v.kind == CLASS_NAMES[1] else 25
        want_att = 50 if v.kind == CLASS_NAMES[2] else 25
        assert abs(pos_rate - want_pos) / want_pos < 0.05 and abs(att_rate - want_att) / want_att < 0.05
        seqs = np.array([m.get_seq() for m in msgs if m.get_srcSystem() == sysid])
        assert np.array_equal(seqs, np.arange(len(seqs)) % 256), "each system keeps its own packet sequence"


def test_duplicate_system_ids_rejected() -> None:
    v = make_vehicles()
    v[1].sysid = v[0].sysid
    with pytest.raises(ValueError):
        list(encode_stream(v))


def test_fleet_ids_and_values_follow_the_simulation() -> None:
    fleet = fly_fleet(parse_vehicles("quadcopter:2,fixed-wing:1,helicopter:1"), family="paper",
                      duration=4.0, declare="true", seed=5)
    assert [f.vehicle.sysid for f in fleet] == [1, 2, 3, 4]
    assert [f.vehicle.kind for f in fleet] == ["quadcopter", "quadcopter", "fixed-wing", "helicopter"]
    assert len({f.vehicle.telemetry.boot_ms for f in fleet}) == 4, "own time_boot_ms per vehicle"
    for f in fleet:
        tel = f.vehicle.telemetry
        tp = tel.seconds(tel.position_time_ms)
        for k in range(6):
            np.testing.assert_allclose(tel.position[:, k], np.interp(tp, f.time, f.states[:, k]).astype(np.float32),
                                       rtol=1e-6, atol=1e-5)
    again = fly_fleet(parse_vehicles("quadcopter:2,fixed-wing:1,helicopter:1"), family="paper",
                      duration=4.0, seed=5)
    np.testing.assert_array_equal(again[3].vehicle.telemetry.attitude, fleet[3].vehicle.telemetry.attitude)
    with pytest.raises(ValueError):
        parse_vehicles("boat:1")
    with pytest.raises(ValueError):
        parse_vehicles("quadcopter:0")


def udp_receiver() -> tuple[socket.socket, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(1.0)
    return sock, sock.getsockname()[1]


def receive_all(sock: socket.socket, until: threading.Event, out: list[bytes]) -> None:
    while True:
        try:
            out.append(sock.recv(65535))
        except TimeoutError:
            if until.is_set():
                return


def test_udp_streaming_as_fast_as_possible_delivers_everything(tmp_path) -> None:
    vehicles = make_vehicles("spoof")
    sock, port = udp_receiver()
    done, got = threading.Event(), []
    rx = threading.Thread(target=receive_all, args=(sock, done, got))
    rx.start()
    try:
        stats = stream_vehicles(vehicles, f"udpout:127.0.0.1:{port}", speed=0, record=tmp_path / "sent.tlog")
    finally:
        done.set()
        rx.join(5)
        sock.close()
    sent = [p for _, p in encode_stream(vehicles)]
    assert stats.packets == len(sent) and not stats.stopped
    assert sorted(got) == sorted(sent), "every packet arrives over loopback, unchanged"
    assert stats.per_sysid == {1: sum(p[5] == 1 for p in sent), 2: sum(p[5] == 2 for p in sent),
                               3: sum(p[5] == 3 for p in sent)}
    # the recording holds the same packets
    conn = mavutil.mavlink_connection(str(tmp_path / "sent.tlog"))
    recorded = []
    while (m := conn.recv_match()) is not None:
        recorded.append(bytes(m.get_msgbuf()))
    assert recorded == sent


def test_pacing_follows_speed_and_stop_event() -> None:
    vehicles = make_vehicles(seconds=4.0)
    sent = []

    class Sink:
        def write(self, buf: bytes) -> None:
            sent.append(time.monotonic())

    stats = stream_vehicles(vehicles, Sink(), speed=10.0)
    assert 0.35 <= stats.wall_seconds <= 2.5, f"4 s of flight at 10x took {stats.wall_seconds:.2f} s"
    assert sent[-1] - sent[0] >= 0.35
    sent.clear()
    thread, stop, result = start_streaming(vehicles, Sink(), speed=1.0)
    time.sleep(0.5)
    stop.set()
    thread.join(2.0)
    assert not thread.is_alive() and result[0].stopped
    assert 0 < result[0].packets < count_messages(vehicles) / 2


def test_sim_cli_records_and_rejects_bad_options(tmp_path) -> None:
    from mavclass.cli.main import cli

    sock, port = udp_receiver()
    done, got = threading.Event(), []
    rx = threading.Thread(target=receive_all, args=(sock, done, got))
    rx.start()
    rec = tmp_path / "cli.tlog"
    runner = CliRunner()
    try:
        res = runner.invoke(cli, ["sim", "--vehicles", "quadcopter:2,helicopter:1", "--family", "paper",
                                  "--duration", "3", "--speed", "0", "--to", f"udpout:127.0.0.1:{port}",
                                  "--record", str(rec), "--declare", "generic", "--seed", "3",
                                  "--autopilot", "generic"])
    finally:
        done.set()
        rx.join(5)
        sock.close()
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split()[:3] == ["sysid", "1", "quadcopter"] and "MAV_TYPE_GENERIC" in lines[0]
    assert lines[2].split()[:3] == ["sysid", "3", "helicopter"]
    assert lines[-1].startswith("sent ")
    n_sent = int(lines[-1].split()[1])
    assert len(got) == n_sent
    conn = mavutil.mavlink_connection(str(rec))
    ids = set()
    while (m := conn.recv_match(type="HEARTBEAT")) is not None:
        ids.add(m.get_srcSystem())
        assert m.type == mavlink2.MAV_TYPE_GENERIC and m.autopilot == mavlink2.MAV_AUTOPILOT_GENERIC
        assert m.custom_mode == 0 and not m.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert ids == {1, 2, 3}
    for bad in (["--vehicles", "boat:2"], ["--speed", "-1"], ["--duration", "0"], ["--declare", "maybe"],
                ["--family", "nope"], ["--autopilot", "px4"], ["--to", "udpout:127.0.0.1:notaport"], ["--position-rate", "-5"]):
        r = runner.invoke(cli, ["sim", *bad])
        assert r.exit_code == 2, (bad, r.output)
        assert "Invalid value" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sim_cli_stops_cleanly_on_signal(tmp_path, sig: int) -> None:
    rec = tmp_path / "stopped.tlog"
    port = udp_receiver()  # nobody reads it: packets only need somewhere to go
    proc = subprocess.Popen(
        [sys.executable, "-c", "from mavclass.cli.main import cli; cli()", "sim", "--family", "paper",  # no --duration: endless
         "--vehicles", "quadcopter:1,helicopter:1", "--position-rate", "50", "--attitude-rate", "50", "--to", f"udpout:127.0.0.1:{port[1]}", "--record", str(rec)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while not (rec.exists() and rec.stat().st_size > 0):  # streaming has started
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        port[0].close()
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    lines = out.splitlines()
    assert "until Ctrl-C" in lines[-3] and lines[-2] == "stopped" and lines[-1].startswith("sent ")
    n_sent = int(lines[-1].split()[1])
    conn = mavutil.mavlink_connection(str(rec))
    n = 0
    while conn.recv_match() is not None:
        n += 1
    assert 0 < n == n_sent, "the recording is complete up to the stop"


def test_tumbling_attitudes_are_sent_in_attitude_ranges_with_the_same_orientation():
    """Roll/pitch integrated far past +-pi (tumbling paper runs) go out as the same rotation in range."""
    from scipy.spatial.transform import Rotation

    from sim.mavlink.schedule import vehicle_telemetry

    t = np.linspace(0.0, 10.0, 1001)
    states = np.zeros((t.size, 12))
    states[:, 6] = 3.0 * t  # roll winds up to 30 rad
    states[:, 7] = 0.4 * t  # pitch passes +90 deg
    states[:, 8] = -0.7 * t
    tel = vehicle_telemetry(t, states, 25.0, 25.0, 0.0, np.random.default_rng(3), boot_ms=1000)
    att = tel.attitude.astype(np.float64)
    assert np.all(np.abs(att[:, 0]) <= np.pi + 1e-6) and np.all(np.abs(att[:, 1]) <= np.pi / 2 + 1e-6)
    ts = tel.seconds(tel.attitude_time_ms)
    truth = np.stack([np.interp(ts, t, states[:, k]) for k in (8, 7, 6)], axis=1)
    r_sent = Rotation.from_euler("ZYX", att[:, [2, 1, 0]])
    r_true = Rotation.from_euler("ZYX", truth)
    assert np.max((r_sent.inv() * r_true).magnitude()) < 1e-5
