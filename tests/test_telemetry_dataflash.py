"""DataFlash .bin logs from the simulator's writer read back through DFReader into the same Tracks,
for every firmware layout (XKF1/NKF1/EKF1, TimeUS/TimeMS, IMU vs RATE, two EKF cores)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavclass.telemetry.dataflash import read_dataflash
from mavclass.telemetry.tlog import TelemetryFileError, read_log
from mavclass.telemetry.windows import build_windows


def smooth_flight(seconds: float = 20.0, rate: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth 12-state flight (turning through +-180 deg of yaw), consistent positions and velocities."""
    t = np.arange(int(seconds * rate) + 1) / rate
    s = np.zeros((t.size, 12))
    s[:, 0], s[:, 3] = 30 * np.sin(0.2 * t), 6 * np.cos(0.2 * t)
    s[:, 1], s[:, 4] = 30 * (1 - np.cos(0.2 * t)), 6 * np.sin(0.2 * t)
    s[:, 2], s[:, 5] = -20 - 2 * np.sin(0.5 * t), -np.cos(0.5 * t)
    s[:, 6], s[:, 9] = 0.3 * np.sin(0.8 * t), 0.24 * np.cos(0.8 * t)
    s[:, 7], s[:, 10] = 0.1 * np.cos(0.6 * t), -0.06 * np.sin(0.6 * t)
    s[:, 8], s[:, 11] = 2.5 + 0.4 * t, 0.4 + 0 * t
    return t, s


def _truth_at(info, t_ms: np.ndarray, cols: slice) -> np.ndarray:
    t = (t_ms * 1000.0 - info.start_us) / 1e6
    return np.stack([np.interp(t, info.time, info.states[:, c]) for c in range(cols.start, cols.stop)], axis=1)


VARIANTS = ["xkf1-timeus", "nkf1-timeus", "ekf1-timeus", "ekf1-timems"]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("kind", ["quadcopter", "fixed-wing", "helicopter"])
def test_every_layout_reads_back(tmp_path: Path, variant: str, kind: str) -> None:
    from sim.mavlink.dataflash_writer import write_dataflash

    t, s = smooth_flight()
    path = tmp_path / f"{kind}-{variant}.bin"
    info = write_dataflash(path, t, s, kind, variant)
    stats: dict = {}
    tracks = read_log(path, stats=stats)
    assert list(tracks) == [(1, 1)]
    tr = tracks[(1, 1)]
    assert tr.declared == kind and stats["warnings"] == []
    assert tr.mav_type == {"quadcopter": 2, "fixed-wing": 1, "helicopter": 4}[kind]
    ekf = variant.split("-")[0].upper()
    assert tr.message_counts[ekf] == info.messages[ekf]
    # one core only (core 1 is offset by 5 cm: mixing cores would show)
    n_cores = 2 if ekf != "EKF1" else 1
    assert len(tr.position) == info.messages[ekf] // n_cores and tr.dropped == {}
    pos = _truth_at(info, tr.position.time_ms, slice(0, 6))
    np.testing.assert_allclose(tr.position.values, pos, atol=2e-5 * 40)
    # attitude: degrees -> rad (centidegrees in older layouts), yaw wrapped to [-pi, pi)
    att = _truth_at(info, tr.attitude.time_ms, slice(6, 9))
    d = tr.attitude.values[:, :3] - att
    d = (d + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max() < (1e-5 if variant.startswith("xkf1") else 2e-4)
    assert tr.attitude.values[:, 2].min() >= -np.pi and tr.attitude.values[:, 2].max() < np.pi
    # body rates: IMU at its own rate, interpolated onto ATT times
    rates = _truth_at(info, tr.attitude.time_ms, slice(9, 12))
    assert np.abs(tr.attitude.values[:, 3:] - rates).max() < 1e-3
    assert len(tr.attitude) >= info.messages["ATT"] - 2  # at most the ends fall outside the IMU's span
    # time: TimeUS or TimeMS since boot, as ms
    assert tr.position.time_ms[0] == pytest.approx((info.start_us + 0.3 / (25.0 if n_cores == 2 else 10.0) * 1e6) / 1000, abs=1)
    wb = build_windows(tr, seconds=8.0, rate=10.0)
    assert len(wb) == 2


def test_rates_from_rate_message_when_no_imu(tmp_path: Path) -> None:
    from sim.mavlink.dataflash_writer import write_dataflash

    t, s = smooth_flight()
    path = tmp_path / "rate.bin"
    info = write_dataflash(path, t, s, "quadcopter", "xkf1-timeus", with_imu=False)
    tr = read_dataflash(path)[(1, 1)]
    assert "IMU" not in info.messages and info.messages["RATE"] > 0
    rates = _truth_at(info, tr.attitude.time_ms, slice(9, 12))
    assert np.abs(tr.attitude.values[:, 3:] - rates).max() < 1e-3  # deg/s -> rad/s


def test_ground_stretches_and_windows(tmp_path: Path) -> None:
    from sim.mavlink.dataflash_writer import write_dataflash

    t, s = smooth_flight(30.0)
    path = tmp_path / "ground.bin"
    write_dataflash(path, t, s, "helicopter", "nkf1-timeus", ground_before=20.0, ground_after=10.0, boot_us=4_000_000)
    tr = read_log(path)[(1, 1)]
    wb = build_windows(tr, seconds=10.0, rate=25.0)
    assert len(wb) == 5
    t_end = wb.t_start + wb.seconds
    parked = t_end < 4.0 + 20.0 - 0.5  # boot at 4 s after the log's clock zero, 20 s on the ground
    flying = (wb.t_start >= 24.0) & (t_end <= 24.0 + 30.0)
    assert parked.sum() >= 1 and flying.sum() >= 2
    assert (wb.motion[parked] < 1.0).all() and (wb.motion[flying] > 1.0).all()


def test_damaged_and_wrong_files(tmp_path: Path) -> None:
    from sim.mavlink.dataflash_writer import write_dataflash

    t, s = smooth_flight()
    path = tmp_path / "cut.bin"
    write_dataflash(path, t, s, "fixed-wing", "xkf1-timeus")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2 + 3])
    tr = read_log(path)[(1, 1)]
    assert 0 < len(tr.position) < 300 and tr.declared == "fixed-wing"
    png = tmp_path / "image.bin"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(500))
    with pytest.raises(TelemetryFileError, match="PNG"):
        read_log(png)
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(TelemetryFileError, match="empty"):
        read_log(empty)
    with pytest.raises(TelemetryFileError):
        read_dataflash(png)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\xa3\x95" + bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)))
    with pytest.raises(TelemetryFileError):
        read_log(junk)


def test_firmware_text_and_frame_class() -> None:
    from mavclass.telemetry.declared import combine_kinds, firmware_kind

    cases = {"ArduCopter V3.3": "copter", "APM:Copter V3.4": "copter", "ArduPlane V3.1.2": "fixed-wing",
             "Frame: QUAD": "quadcopter", "Frame: HELI": "helicopter", "ArduCopter V4.0.3 TradHeli": "helicopter",
             "Frame: HEXA/X": "hexarotor", "PreArm: compass not calibrated": None}
    assert {k: firmware_kind(k) for k in cases} == cases
    assert combine_kinds(["copter", "helicopter"]) == "helicopter"
    assert combine_kinds(["copter"]) == "quadcopter" and combine_kinds([]) is None
    # an ArduPlane quadplane logs its firmware and its VTOL motors' frame: a VTOL, not a quadcopter
    texts = ["ArduPlane V4.6.0-dev (ab12cd34)", "QuadPlane Frame: QUAD/H"]
    assert combine_kinds([firmware_kind(t) for t in texts]) == "quadplane"
    assert combine_kinds(["fixed-wing"]) == "fixed-wing"


def test_capacity_bounds_a_long_log(tmp_path: Path) -> None:
    from sim.mavlink.dataflash_writer import write_dataflash

    t, s = smooth_flight()
    path = tmp_path / "long.bin"
    write_dataflash(path, t, s, "quadcopter", "xkf1-timeus")
    stats: dict = {}
    tr = read_dataflash(path, capacity=100, stats=stats)[(1, 1)]
    assert len(tr.position) == 100 and len(tr.attitude) <= 100
    assert any("cap" in w for w in stats["warnings"])
