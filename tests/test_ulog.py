"""PX4 ULog (.ulg) logs into the same Track: values, units, frames, status and declared type from
logs written here at known values (tests/ulog_writer.py), the layouts of several PX4 generations,
damaged and hostile files, and pyulog's own sample logs when ../shared/ulogs is present."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import numpy as np
import pytest
from ulog_writer import ULogWriter

from mavclass.telemetry.tlog import TelemetryFileError
from mavclass.telemetry.ulog import read_ulog

BOOT_US = 10_000_000  # the log starts 10 s after boot
SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "ulogs"


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> Hamilton quaternion w, x, y, z (body FRD to NED)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def truth(t: float) -> dict[str, float]:
    """The flight of the synthetic log, t in s since the log starts: a level 10 deg bank, yaw through 180 deg."""
    return {"x": 2.0 * t, "y": -1.0 * t, "z": -10.0, "vx": 2.0, "vy": -1.0, "vz": 0.0,
            "roll": np.radians(10.0), "pitch": np.radians(-5.0), "yaw": np.radians(170.0 + 10.0 * t),
            "p": 0.1, "q": -0.2, "r": 0.3 + 0.01 * t}


def write_log(path: Path, seconds: float = 4.0, *, start_us: int = BOOT_US, vtol: bool = False,
              old_layout: bool = False, rates: bool = True, local: bool = True, sysid: int = 42) -> int:
    """A .ulg with position (10 Hz), attitude (50 Hz), body rates (100 Hz), status (2 Hz); returns D messages.

    ``old_layout``: PX4 1.6-era topics (rates inside vehicle_attitude, is_rotary_wing, no
    vehicle_type); ``local=False``: only vehicle_global_position (lat, lon, alt).
    """
    w = ULogWriter(start_us)
    w.info("sys_name", "PX4")
    w.param("MAV_SYS_ID", sysid)
    w.param("MAV_TYPE", 22 if vtol else 1)
    att_fields = [("uint64_t", "timestamp")]
    if old_layout:
        att_fields += [("float", "rollspeed"), ("float", "pitchspeed"), ("float", "yawspeed")]
    att_fields += [("float[4]", "q"), ("uint8_t", "quat_reset_counter")]
    att = w.topic("vehicle_attitude", att_fields)
    if local:
        lpos = w.topic("vehicle_local_position", [
            ("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float", "x"), ("float", "y"),
            ("float", "z"), ("float", "vx"), ("float", "vy"), ("float", "vz"), ("bool", "xy_valid")])
    else:
        gpos = w.topic("vehicle_global_position", [
            ("uint64_t", "timestamp"), ("double", "lat"), ("double", "lon"), ("float", "alt")])
    rate = w.topic("vehicle_angular_velocity", [
        ("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz")]) if rates and not old_layout else None
    if old_layout:
        status = w.topic("vehicle_status", [
            ("uint64_t", "timestamp"), ("uint8_t", "arming_state"), ("uint8_t", "system_type"),
            ("bool", "is_rotary_wing"), ("bool", "is_vtol")])
    else:
        status = w.topic("vehicle_status", [
            ("uint64_t", "timestamp"), ("uint8_t", "arming_state"), ("uint8_t", "vehicle_type"),
            ("bool", "is_vtol"), ("uint8_t", "system_type")])
    land = w.topic("vehicle_land_detected", [("uint64_t", "timestamp"), ("bool", "landed")])
    gps = w.topic("vehicle_gps_position", [("uint64_t", "timestamp"), ("uint8_t", "fix_type")])
    outs = w.topic("actuator_outputs", [("uint64_t", "timestamp"), ("float[16]", "output")])  # a topic not read
    rows: list[tuple[int, int, tuple]] = []
    for k in range(int(seconds * 100) + 1):  # 100 Hz base clock, µs exact
        t = k / 100.0
        us = start_us + k * 10_000
        s = truth(t)
        if rate is not None:
            rows.append((us, rate, (us + 50, us, s["p"], s["q"], s["r"])))
        if k % 2 == 0:
            q = euler_to_quaternion(s["roll"], s["pitch"], s["yaw"])
            extra = (s["p"], s["q"], s["r"]) if old_layout else ()
            rows.append((us, att, (us, *extra, *q, 0)))
        if k % 10 == 0:
            if local:
                rows.append((us, lpos, (us + 300, us, s["x"], s["y"], s["z"], s["vx"], s["vy"], s["vz"], t >= 1.0)))
            else:
                # about 1 m north and 1 m west of the first fix per metre of x / y, 10 m up
                rows.append((us, gpos, (us, 47.0 + s["x"] / 111_195.0, 8.0 + s["y"] / 75_842.0, 500.0 - s["z"])))
        if k % 50 == 0:
            armed = 2 if t >= 2.0 else 1
            if old_layout:
                rows.append((us, status, (us, armed, 2, True, False)))
            else:
                rows.append((us, status, (us, armed, 1 if vtol else 2, vtol, 22 if vtol else 1)))
            rows.append((us, land, (us, t < 2.5)))
            rows.append((us, gps, (us, 3 if t >= 0.5 else 0)))
        if k % 25 == 0:
            rows.append((us, outs, (us, *range(16))))
    for _, msg_id, values in sorted(rows, key=lambda r: r[0]):
        w.data(msg_id, *values)
    path.write_bytes(w.bytes())
    return len(rows)


def _status_at(tr, name: str, t_ms: float) -> float:
    return float(tr.status.values_between(name, t_ms, t_ms)[-1])


def test_values_units_frames_status_declared(tmp_path: Path) -> None:
    path = tmp_path / "flight.ulg"
    n = write_log(path)
    stats: dict = {}
    tracks = read_ulog(path, stats=stats)
    assert list(tracks) == [(42, 1)]  # MAV_SYS_ID, component 1
    tr = tracks[(42, 1)]
    assert stats["messages"] == n and stats["warnings"] == []
    assert tr.autopilot == 12 and tr.mav_type == 1 and tr.declared == "fixed-wing"
    assert tr.position_source == "vehicle_local_position"
    assert tr.dropped == {}
    # position: 10 Hz, timestamp_sample (not the later timestamp) in ms since boot, NED metres
    pt, pv = tr.position.time_ms, tr.position.values
    assert len(pt) == 41 and pt[0] == pytest.approx(10_000.0) and pt[-1] == pytest.approx(14_000.0)
    t = (pt - 10_000.0) / 1000.0
    np.testing.assert_allclose(pv[:, 0], 2.0 * t, atol=1e-4)
    np.testing.assert_allclose(pv[:, 1], -t, atol=1e-4)
    np.testing.assert_allclose(pv[:, 2:], np.tile([-10.0, 2.0, -1.0, 0.0], (41, 1)), atol=1e-5)
    # attitude: quaternion -> ZYX Euler in rad, yaw wrapped to [-pi, pi) through 180 deg
    at, av = tr.attitude.time_ms, tr.attitude.values
    assert len(at) == 201 and tr.rates()["attitude"] == pytest.approx(50.0)
    np.testing.assert_allclose(av[:, 0], 0.1745329, atol=1e-5)  # roll 10 deg
    np.testing.assert_allclose(av[:, 1], -0.0872665, atol=1e-5)  # pitch -5 deg
    t = (at - 10_000.0) / 1000.0
    yaw = (np.radians(170.0 + 10.0 * t) + np.pi) % (2 * np.pi) - np.pi
    assert ((av[:, 2] >= np.float32(-np.pi)) & (av[:, 2] <= np.float32(np.pi))).all()  # float32 storage and (av[:, 2] < 0).any() and (av[:, 2] > 3.0).any()
    np.testing.assert_allclose(np.angle(np.exp(1j * (av[:, 2] - yaw))), 0.0, atol=1e-5)
    # body rates FRD rad/s from vehicle_angular_velocity, onto the attitude times
    np.testing.assert_allclose(av[:, 3], 0.1, atol=1e-6)
    np.testing.assert_allclose(av[:, 4], -0.2, atol=1e-6)
    np.testing.assert_allclose(av[:, 5], 0.3 + 0.01 * t, atol=1e-6)
    assert stats["rates_source"] == "vehicle_angular_velocity"
    # status, on the same ms-since-boot clock
    assert set(tr.status.fields()) == {"armed", "landed", "gps_fix", "position_ok"}
    assert _status_at(tr, "armed", 11_900.0) == 0.0 and _status_at(tr, "armed", 12_000.0) == 1.0
    assert _status_at(tr, "landed", 12_400.0) == 1.0 and _status_at(tr, "landed", 12_600.0) == 0.0
    assert _status_at(tr, "gps_fix", 10_000.0) == 0.0 and _status_at(tr, "gps_fix", 10_600.0) == 3.0
    assert _status_at(tr, "position_ok", 10_900.0) == 0.0 and _status_at(tr, "position_ok", 11_000.0) == 1.0
    assert tr.status.share_between("armed", 10_000.0, 14_000.0, 1.0) == pytest.approx(0.5)
    assert tr.message_counts["vehicle_attitude"] == 201
    assert tr.message_counts["vehicle_angular_velocity"] == 401


def test_vtol_is_declared_vtol(tmp_path: Path) -> None:
    path = tmp_path / "vtol.ulg"
    write_log(path, 1.0, vtol=True)
    tr = read_ulog(path)[(42, 1)]
    assert tr.mav_type == 22 and tr.autopilot == 12
    assert tr.declared == "vtol" or tr.declared.startswith("vtol-")  # declared.py's VTOL name, if it has one


def test_older_px4_layout(tmp_path: Path) -> None:
    """PX4 1.6-era: rates inside vehicle_attitude, is_rotary_wing, no vehicle_angular_velocity."""
    path = tmp_path / "old.ulg"
    write_log(path, 2.0, old_layout=True, sysid=300)  # an out-of-range MAV_SYS_ID falls back to 1
    stats: dict = {}
    tr = read_ulog(path, stats=stats)[(1, 1)]
    assert tr.declared == "quadcopter" and tr.mav_type == 2
    assert stats["rates_source"] == "vehicle_attitude" and stats["warnings"] == []
    av = tr.attitude.values
    assert len(av) == 101
    np.testing.assert_allclose(av[:, 3:5], np.tile([0.1, -0.2], (101, 1)), atol=1e-6)


def test_no_measured_rates_derives_them_from_the_angles(tmp_path: Path) -> None:
    path = tmp_path / "norates.ulg"
    write_log(path, 3.0, rates=False)
    stats: dict = {}
    tr = read_ulog(path, stats=stats)[(42, 1)]
    assert any("derived from the attitude" in w for w in stats["warnings"])
    av = tr.attitude.values
    # constant bank and pitch, yaw rate 10 deg/s: r = psi' cos(phi) cos(theta), q = psi' sin(phi) cos(theta)
    psi = np.radians(10.0)
    np.testing.assert_allclose(av[5:-5, 5], psi * np.cos(np.radians(10)) * np.cos(np.radians(-5)), atol=1e-3)
    np.testing.assert_allclose(av[5:-5, 4], psi * np.sin(np.radians(10)) * np.cos(np.radians(-5)), atol=1e-3)


def test_global_position_fallback_is_ned_about_the_first_fix(tmp_path: Path) -> None:
    path = tmp_path / "global.ulg"
    write_log(path, 4.0, local=False)
    stats: dict = {}
    tr = read_ulog(path, stats=stats)[(42, 1)]
    assert tr.position_source == "vehicle_global_position"
    pv = tr.position.values
    t = (tr.position.time_ms - 10_000.0) / 1000.0
    np.testing.assert_allclose(pv[:, 0], 2.0 * t, atol=0.05)  # north
    np.testing.assert_allclose(pv[:, 1], -t, atol=0.05)  # east
    np.testing.assert_allclose(pv[:, 2], 0.0, atol=0.01)  # down, about the first fix
    np.testing.assert_allclose(pv[:, 3], 2.0, atol=0.05)  # velocities from the position's derivative
    assert any("derivative" in w for w in stats["warnings"])
    assert not tr.status.known("position_ok")


def test_wall_clock_timestamps_are_rebased(tmp_path: Path) -> None:
    """SITL logs can stamp wall-clock µs, beyond time_boot_ms's uint32 ms: times restart at the log's start."""
    path = tmp_path / "sitl.ulg"
    write_log(path, 2.0, start_us=1_710_773_350_000_000)
    stats: dict = {}
    tr = read_ulog(path, stats=stats)[(42, 1)]
    assert tr.dropped == {}
    assert tr.position.time_ms[0] == pytest.approx(0.0) and tr.attitude.time_ms[-1] == pytest.approx(2000.0)
    assert _status_at(tr, "armed", 2000.0) == 1.0
    assert any("uint32" in w for w in stats["warnings"])


def test_capacity_bounds_every_stream(tmp_path: Path) -> None:
    path = tmp_path / "long.ulg"
    write_log(path, 4.0)
    stats: dict = {}
    tr = read_ulog(path, capacity=20, stats=stats)[(42, 1)]
    assert len(tr.position) <= 20 and len(tr.attitude) <= 20
    assert any("cap of 20" in w for w in stats["warnings"])


def test_not_ulog_files_raise_clean_errors(tmp_path: Path) -> None:
    with pytest.raises(TelemetryFileError, match="no such file"):
        read_ulog(tmp_path / "missing.ulg")
    (tmp_path / "empty.ulg").write_bytes(b"")
    with pytest.raises(TelemetryFileError, match="empty"):
        read_ulog(tmp_path / "empty.ulg")
    (tmp_path / "text.ulg").write_bytes(b"not a log at all\n" * 10)
    with pytest.raises(TelemetryFileError, match="not a ULog"):
        read_ulog(tmp_path / "text.ulg")
    (tmp_path / "short.ulg").write_bytes(b"ULog\x01\x12\x35")
    with pytest.raises(TelemetryFileError) as err:
        read_ulog(tmp_path / "short.ulg")
    assert "\n" not in str(err.value)


def _read_or_clean_error(path: Path) -> int:
    """Samples read, or -1 for a clean TelemetryFileError; anything else fails the test."""
    try:
        tracks = read_ulog(path)
    except TelemetryFileError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
        return -1
    (tr,) = tracks.values()
    return len(tr.position) + len(tr.attitude)


def test_truncated_synthetic_log_reads_what_came_before(tmp_path: Path, capsys) -> None:
    full = tmp_path / "full.ulg"
    write_log(full, 3.0)
    data = full.read_bytes()
    whole = _read_or_clean_error(full)
    cut = tmp_path / "cut.ulg"
    got = []
    for n in sorted({*range(0, 600, 7), *range(600, len(data), max(1, len(data) // 60))}):
        cut.write_bytes(data[:n])
        got.append(_read_or_clean_error(cut))
    assert got[0] == -1 and max(got) <= whole
    read = [g for g in got if g >= 0]
    assert read == sorted(read) and read[-1] > 0.9 * whole  # longer prefixes never give less
    assert capsys.readouterr().out == ""  # pyulog's corruption prints do not reach stdout
    # a file cut inside a message is called truncated, the whole file is not (a cut exactly between two
    # messages looks like a whole file: nothing in a ULog says how long it is)
    (tr,) = read_ulog(full).values()
    assert tr.truncated is False
    for n in (len(data) - 1, len(data) - 5, int(len(data) * 0.6)):
        cut.write_bytes(data[:n])
        stats: dict = {}
        (tr,) = read_ulog(cut, stats=stats).values()
        assert tr.truncated and stats["truncated"], n


def test_damaged_and_hostile_logs_never_give_a_traceback(tmp_path: Path, capsys) -> None:
    full = tmp_path / "full.ulg"
    write_log(full, 2.0)
    data = bytearray(full.read_bytes())
    rng = random.Random(15)
    bad = tmp_path / "bad.ulg"
    for _ in range(60):  # random byte damage after the header
        d = bytearray(data)
        for _ in range(rng.randint(1, 40)):
            d[rng.randrange(16, len(d))] = rng.randrange(256)
        bad.write_bytes(bytes(d))
        _read_or_clean_error(bad)
    # a self-referencing nested format and an exponential one, subscribed as a topic read here
    w = ULogWriter(BOOT_US)
    w.raw("F", b"loop:uint64_t timestamp;loop inner;", definitions=True)
    w.raw("F", b"e1:float[200] a;", definitions=True)
    w.raw("F", b"e2:e1[200] b;", definitions=True)
    w.raw("F", b"vehicle_attitude:uint64_t timestamp;e2[200] c;loop d;", definitions=True)
    w.raw("A", struct.pack("<BH", 0, 0) + b"vehicle_attitude")
    w.raw("D", struct.pack("<HQ", 0, BOOT_US))
    w.raw("L", b"\x06" + struct.pack("<Q", BOOT_US) + b"hello")
    bad.write_bytes(w.bytes())
    assert _read_or_clean_error(bad) <= 0
    assert capsys.readouterr().out == ""


@pytest.mark.skipif(not SAMPLES.is_dir(), reason="pyulog sample logs (../shared/ulogs) not present")
@pytest.mark.parametrize("name", ["sample.ulg", "sample_log_small.ulg", "sample_px4_events.ulg"])
def test_pyulog_samples(name: str) -> None:
    path = SAMPLES / name
    if not path.is_file():
        pytest.skip(f"{name} not present")
    stats: dict = {}
    (tr,) = read_ulog(path, stats=stats).values()
    assert len(tr.position) > 100 and len(tr.attitude) > 500
    assert tr.position_source == "vehicle_local_position" and tr.autopilot == 12
    assert tr.duration() > 5.0 and tr.status.known("armed")
    assert np.isfinite(tr.attitude.values).all()
    expected = {"sample.ulg": "quadcopter", "sample_log_small.ulg": "vtol", "sample_px4_events.ulg": "quadcopter"}
    assert tr.declared.split("-")[0] == expected[name]  # the VTOL: "vtol" or declared.py's "vtol-fixedrotor"


@pytest.mark.skipif(not (SAMPLES / "sample_log_small.ulg").is_file(), reason="../shared/ulogs not present")
def test_truncated_sample_gives_a_clean_error_or_a_shorter_track(tmp_path: Path) -> None:
    data = (SAMPLES / "sample_log_small.ulg").read_bytes()
    whole = _read_or_clean_error(SAMPLES / "sample_log_small.ulg")
    cut = tmp_path / "cut.ulg"
    for frac in (0.001, 0.01, 0.05, 0.3, 0.6, 0.9, 0.999):
        cut.write_bytes(data[: int(len(data) * frac)])
        assert _read_or_clean_error(cut) <= whole
