"""Log writers: pymavlink reads our ``.tlog`` back, DFReader reads each DataFlash ``.bin`` variant back."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sim.airframes import MAV_TYPES
from sim.mavlink.dataflash_writer import (
    CORE1_POS_OFFSET,
    CORE1_VEL_OFFSET,
    GRAVITY,
    VARIANTS,
    write_dataflash,
)
from sim.mavlink.encoder import EmittedVehicle, encode_stream
from sim.mavlink.schedule import interpolate_states, vehicle_telemetry, wrap_pi
from sim.mavlink.tlog_writer import write_tlog


def flight(seconds: float = 8.0, rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Climbing, turning flight with bank and body rates; yaw crosses +-180 deg."""
    t = np.arange(int(seconds * rate) + 1) / rate
    x = np.zeros((t.size, 12))
    x[:, 0] = 5 * np.sin(0.3 * t)
    x[:, 1] = 2 * t
    x[:, 2] = -3 - 0.5 * t
    x[:, 3] = 1.5 * np.cos(0.3 * t)
    x[:, 4] = 2.0
    x[:, 5] = -0.5
    x[:, 6] = 0.3 * np.sin(0.8 * t)
    x[:, 7] = -0.1 + 0.05 * np.cos(t)
    x[:, 8] = wrap_pi(2.5 + 0.4 * t)
    x[:, 9] = 0.24 * np.cos(0.8 * t)
    x[:, 10] = -0.05 * np.sin(t)
    x[:, 11] = 0.4
    return t, x


def read_all(path) -> dict[str, list]:
    conn = mavutil.mavlink_connection(str(path))
    out: dict[str, list] = {}
    while (m := conn.recv_match()) is not None:
        out.setdefault(m.get_type(), []).append(m)
    out["_conn"] = [conn]
    return out


def test_tlog_round_trip(tmp_path) -> None:
    t, x = flight()
    rng = np.random.default_rng(0)
    vehicles = [EmittedVehicle(s, "quadcopter", 2, vehicle_telemetry(t, x, rng=rng)) for s in (7, 9)]
    stream = list(encode_stream(vehicles))
    path = tmp_path / "f.tlog"
    start = 1_765_000_000.25
    assert write_tlog(path, stream, start_unix=start) == len(stream)
    assert path.stat().st_size == sum(8 + len(p) for _, p in stream)
    conn = mavutil.mavlink_connection(str(path))
    got = []
    while (m := conn.recv_match()) is not None:
        got.append((m._timestamp, bytes(m.get_msgbuf()), m.get_srcSystem()))
    assert [g[1] for g in got] == [p for _, p in stream], "same packets, same order"
    stamps = np.array([g[0] for g in got])
    np.testing.assert_allclose(stamps, start + np.array([s for s, _ in stream]), atol=2e-6)
    assert {g[2] for g in got} == {7, 9}


def imu_units(logs: dict) -> list[str]:
    fmt = logs["IMU"][0].fmt
    return [fmt.units[fmt.colhash[c]] for c in ("GyrX", "GyrY", "GyrZ")]


def check_record_times(msgs: list, field: str, start_us: int, t_grid: np.ndarray) -> np.ndarray:
    """The trajectory time of each record, checking the time field against the writer's contract."""
    stamp = np.array([getattr(m, field) for m in msgs], dtype=np.int64)
    assert np.all(np.diff(stamp) >= 0)
    if field == "TimeUS":
        return (stamp - start_us) / 1e6
    return (stamp * 1000 - start_us) / 1e6


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize("kind", ["quadcopter", "fixed-wing", "helicopter"])
def test_dataflash_variants_read_back(tmp_path, variant: str, kind: str) -> None:
    t, x = flight()
    path = tmp_path / f"{kind}-{variant}.bin"
    info = write_dataflash(path, t, x, kind, variant, ground_before=3.0, ground_after=2.0)
    v = VARIANTS[variant]
    logs = read_all(path)
    conn = logs.pop("_conn")[0]
    expected = {"FMT", "MSG", "ATT", v.ekf, "IMU"} | ({"RATE"} if v.rate_msg else set())
    assert expected <= set(logs), sorted(logs)
    assert not ({"XKF1", "NKF1", "EKF1"} - {v.ekf}) & set(logs), "one EKF message type per variant"
    for name, n in info.messages.items():
        assert len(logs[name]) == n
    # firmware text and frame; DFReader's own vehicle detection agrees
    texts = [m.Message for m in logs["MSG"]]
    family = "Plane" if kind == "fixed-wing" else "Copter"
    assert family in texts[0]
    if kind == "quadcopter":
        assert "Frame: QUAD" in texts
    if kind == "helicopter":
        assert "Frame: HELI" in texts
    want_type = mavutil.mavlink.MAV_TYPE_FIXED_WING if kind == "fixed-wing" else mavutil.mavlink.MAV_TYPE_QUADROTOR
    assert conn.mav_type == want_type
    tf = v.time_field
    other = "TimeMS" if tf == "TimeUS" else "TimeUS"
    for name in ("ATT", v.ekf, "IMU"):
        assert logs[name][0].get_fieldnames()[0] == tf and other not in logs[name][0].get_fieldnames()
    ang_tol = 1e-3 if v.float_att else 0.006  # float degrees vs centidegrees
    time_tol = 1e-6 if tf == "TimeUS" else 1e-3

    # ATT: degrees, yaw 0..360
    att = logs["ATT"]
    ta = check_record_times(att, tf, info.start_us, t)
    rate = (len(ta) - 1) / (ta[-1] - ta[0])
    assert 10 <= rate <= 25.5
    truth = interpolate_states(info.time, info.states, ta, slice(6, 9))
    got = np.array([[m.Roll, m.Pitch, m.Yaw] for m in att])
    assert got[:, 2].min() >= 0 and got[:, 2].max() <= 360
    np.testing.assert_allclose(got[:, :2], np.degrees(truth[:, :2]), atol=ang_tol + 0.02 * (tf == "TimeMS"))
    yaw_err = (got[:, 2] - np.degrees(truth[:, 2]) + 180) % 360 - 180
    assert np.abs(yaw_err).max() < ang_tol + 0.3 * (tf == "TimeMS")

    # EKF: metres and m/s; cores
    ekf = logs[v.ekf]
    if v.cores > 1:
        cores = np.array([m.C for m in ekf])
        assert set(cores) == {0, 1}
        ekf0 = [m for m in ekf if m.C == 0]
        ekf1 = [m for m in ekf if m.C == 1]
        np.testing.assert_allclose([m.PN - CORE1_POS_OFFSET for m in ekf1], [m.PN for m in ekf0], atol=1e-5)
        np.testing.assert_allclose([m.VD - CORE1_VEL_OFFSET for m in ekf1], [m.VD for m in ekf0], atol=1e-5)
    else:
        assert "C" not in ekf[0].get_fieldnames()
        ekf0 = ekf
    if v.units:  # FMTU marks the core as an instance field, as in real logs
        assert {f"{v.ekf}[0]", f"{v.ekf}[1]", "IMU[0]"} <= set(conn.messages)
        fmt = ekf[0].fmt
        assert fmt.units[fmt.colhash["PN"]] == "m" and fmt.units[fmt.colhash["VN"]] == "m/s"
        assert imu_units(logs) == ["rad/s"] * 3
    else:
        assert "FMTU" not in logs
    te = check_record_times(ekf0, tf, info.start_us, t)
    truth = interpolate_states(info.time, info.states, te)
    got = np.array([[m.PN, m.PE, m.PD, m.VN, m.VE, m.VD] for m in ekf0])
    # TimeMS rounds record times down to 1 ms: allow what moves in 1 ms
    np.testing.assert_allclose(got, truth[:, :6], atol=1e-4 + 0.01 * (tf == "TimeMS"))
    rate = (len(te) - 1) / (te[-1] - te[0])
    assert 10 <= rate <= 25.5

    # IMU: rad/s gyro, specific force; RATE deg/s
    imu = logs["IMU"]
    ti = check_record_times(imu, tf, info.start_us, t)
    truth = interpolate_states(info.time, info.states, ti)
    gyr = np.array([[m.GyrX, m.GyrY, m.GyrZ] for m in imu])
    np.testing.assert_allclose(gyr, truth[:, 9:12], atol=1e-5 + 1e-3 * (tf == "TimeMS"))
    assert 25 <= (len(ti) - 1) / (ti[-1] - ti[0]) <= 51
    parked = ti < -0.5
    acc = np.array([[m.AccX, m.AccY, m.AccZ] for m in imu])
    np.testing.assert_allclose(acc[parked], np.tile([0, 0, -GRAVITY], (parked.sum(), 1)), atol=1e-4)
    if v.rate_msg:
        rates = np.array([[m.R, m.P, m.Y] for m in logs["RATE"]])
        np.testing.assert_allclose(rates, np.degrees(gyr), atol=1e-3)

    # parked on the ground before arming and after landing
    assert te[0] < -2.9 and te[-1] > t[-1] + 1.9
    for sel in (te < -0.05, te > t[-1] + 0.05):
        assert sel.sum() >= 10
        np.testing.assert_allclose(got[sel][:, 2:6], 0.0, atol=1e-6)
    if tf == "TimeUS":
        ev = [(m.TimeUS, m.Id) for m in logs["EV"]]
        assert [e[1] for e in ev] == [10, 11]
        np.testing.assert_allclose([(e[0] - info.start_us) / 1e6 for e in ev], [t[0], t[-1]], atol=time_tol)


def test_dataflash_rejects_unknown_variant_and_kind(tmp_path) -> None:
    t, x = flight(1.0)
    with pytest.raises(ValueError):
        write_dataflash(tmp_path / "a.bin", t, x, "quadcopter", "px4-ulog")
    with pytest.raises(ValueError):
        write_dataflash(tmp_path / "a.bin", t, x, "blimp")
    with pytest.raises(ValueError):
        write_dataflash(tmp_path / "a.bin", t, x, "quadcopter", "ekf1-timems", with_imu=False)


def test_dataflash_without_imu_keeps_rates_in_rate(tmp_path) -> None:
    t, x = flight(2.0)
    write_dataflash(tmp_path / "r.bin", t, x, "helicopter", "xkf1-timeus", with_imu=False)
    logs = read_all(tmp_path / "r.bin")
    assert "IMU" not in logs and "RATE" in logs
    assert max(abs(m.Y - np.degrees(0.4)) for m in logs["RATE"]) < 1e-3


LOGS = Path(__file__).resolve().parent.parent / "logs"


def readme_rows() -> dict[str, str]:
    rows = {}
    for line in (LOGS / "README.md").read_text().splitlines():
        m = re.match(r"\| `([^`]+)` \| [\d.]+ KB \| (.*) \|$", line)
        if m:
            rows[m.group(1)] = m.group(2)
    return rows


@pytest.mark.skipif(not (LOGS / "README.md").exists(), reason="no sample logs")
def test_sample_logs_are_listed_and_readable() -> None:
    rows = readme_rows()
    on_disk = {p.name for p in LOGS.iterdir() if p.suffix in (".tlog", ".bin")}
    assert set(rows) == on_disk, "logs/README.md lists exactly the sample files"
    # small, yet whole short flights: rotorcraft logs run from the ground to the mission's first legs
    assert sum((LOGS / n).stat().st_size for n in on_disk) < 1200 * 1024, "sample logs stay small"
    names = {v: k for k, v in MAV_TYPES.items()}
    for name, what in rows.items():
        if name.endswith(".tlog"):
            conn = mavutil.mavlink_connection(str(LOGS / name))
            declared: dict[int, int] = {}
            counts: dict[tuple[int, str], int] = {}
            while (m := conn.recv_match(type=["HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE"])) is not None:
                key = (m.get_srcSystem(), m.get_type())
                counts[key] = counts.get(key, 0) + 1
                if m.get_type() == "HEARTBEAT":
                    declared[m.get_srcSystem()] = m.type
            for sysid in declared:
                assert counts[(sysid, "LOCAL_POSITION_NED")] > 100 and counts[(sysid, "ATTITUDE")] > 100
                assert f"sysid {sysid} " in what
            if "spoof" in name:
                # the README names each vehicle's class and what it declares; exactly one lies
                claims = re.findall(r"sysid (\d+) (\S+) declares (MAV_TYPE_\w+)", what)
                assert len(claims) == 3
                lies = [c for c in claims if getattr(mavutil.mavlink, c[2]) != MAV_TYPES[c[1]]]
                assert len(lies) == 1
                for sysid, _, claim in claims:
                    assert declared[int(sysid)] == getattr(mavutil.mavlink, claim)
            else:
                kind = name.removesuffix(".tlog")
                assert declared == {1: MAV_TYPES[kind]} and names[declared[1]] == kind
        else:
            variant = re.search(r"(\w+-time\w+)", what).group(1)
            logs = read_all(LOGS / name)
            logs.pop("_conn")
            assert VARIANTS[variant].ekf in logs and "ATT" in logs and "IMU" in logs
            assert logs["MSG"][0].Message in what
