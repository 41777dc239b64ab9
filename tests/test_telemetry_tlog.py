""".tlog reading: several vehicles split by system id, values at float32, garbage skipped, clean errors."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.tlog import TelemetryFileError, read_log, read_tlog


def _flight(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pt = 20_000 + 40 * np.arange(n) + rng.integers(-3, 4, n)
    at = 20_013 + 40 * np.arange(n) + rng.integers(-3, 4, n)
    pos = rng.normal(0, 30, (n, 6)).astype(np.float32)
    att = rng.uniform(-3, 3, (n, 6)).astype(np.float32)
    return pt, pos, at, att


def write_tlog(path: Path, vehicles: dict[int, tuple], mav_types: dict[int, int], garbage: bool = True) -> None:
    """A .tlog written record by record with pymavlink's encoder (8-byte big-endian µs stamp + packet)."""
    records = []
    for sysid, (pt, pos, at, att) in vehicles.items():
        mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        for t, v in zip(pt, pos, strict=True):
            records.append((int(t), mav.local_position_ned_encode(int(t), *map(float, v)).pack(mav)))
        for t, v in zip(at, att, strict=True):
            records.append((int(t), mav.attitude_encode(int(t), *map(float, v)).pack(mav)))
        for t in range(int(pt[0]), int(pt[-1]), 1000):
            records.append((t, mav.heartbeat_encode(mav_types[sysid], 3, 0, 0, 4).pack(mav)))
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    records.append((21_000, gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)))
    records.sort(key=lambda r: r[0])
    with open(path, "wb") as f:
        for i, (t, pkt) in enumerate(records):
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + t * 1000) + pkt)
            if garbage and i % 500 == 250:
                f.write(b"\xfd\x09garbage-not-a-packet\x00\x01")


def test_multi_vehicle_tlog_round_trip(tmp_path: Path) -> None:
    vehicles = {1: _flight(600, 1), 2: _flight(450, 2), 9: _flight(300, 3)}
    types = {1: 2, 2: 1, 9: 4}
    path = tmp_path / "three.tlog"
    write_tlog(path, vehicles, types)
    stats: dict = {}
    tracks = read_tlog(path, stats=stats)
    assert sorted(tracks) == [(1, 1), (2, 1), (9, 1)]  # the GCS heartbeat is not a vehicle
    assert stats["bad_data"] > 0
    for sysid, (pt, pos, at, att) in vehicles.items():
        tr = tracks[(sysid, 1)]
        assert tr.declared == {2: "quadcopter", 1: "fixed-wing", 4: "helicopter"}[types[sysid]]
        for stream, t, v in ((tr.position, pt, pos), (tr.attitude, at, att)):
            # records are written in time order; of equal stamps the Track keeps the first
            order = np.argsort(t, kind="stable")
            first = np.concatenate(([True], np.diff(t[order]) > 0))
            np.testing.assert_array_equal(stream.time_ms, t[order][first])
            np.testing.assert_array_equal(stream.values, v[order][first])
            assert stream.dropped.get("duplicate", 0) == (~first).sum()
        assert tr.message_counts["LOCAL_POSITION_NED"] == len(pt)
        assert tr.last_seen == pytest.approx(1_700_000_000 + max(pt.max(), at.max()) / 1000.0, abs=1.5)
        dropped = tr.dropped
        assert sum(dropped.values()) == (len(pt) - len(tr.position)) + (len(at) - len(tr.attitude))




def test_exact_values_without_jitter(tmp_path: Path) -> None:
    n = 200
    pt = 5000 + 40 * np.arange(n)
    pos = np.column_stack([np.sin(np.arange(n) / 7.0 + c) * 100 for c in range(6)]).astype(np.float32)
    att = np.column_stack([np.cos(np.arange(n) / 5.0 + c) for c in range(6)]).astype(np.float32)
    path = tmp_path / "one.tlog"
    write_tlog(path, {3: (pt, pos, pt + 5, att)}, {3: 0}, garbage=False)
    tr = read_log(path)[(3, 1)]
    np.testing.assert_array_equal(tr.position.time_ms, pt)
    np.testing.assert_array_equal(tr.position.values, pos)
    np.testing.assert_array_equal(tr.attitude.values, att)
    assert tr.declared == "generic" and tr.dropped == {}


@pytest.mark.parametrize(
    "content, reason",
    [
        (b"", "empty"),
        (b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 20, "PNG"),
        (bytes(np.random.default_rng(0).integers(0, 256, 20000, dtype=np.uint8)), "no usable telemetry|neither"),
        (struct.pack(">Q", 1) + b"\xfe" + bytes(3000), "no usable telemetry"),
    ],
    ids=["empty", "png", "random", "zeros"],
)
def test_wrong_files_give_clean_errors(tmp_path: Path, content: bytes, reason: str) -> None:
    path = tmp_path / "bad.tlog"
    path.write_bytes(content)
    with pytest.raises(TelemetryFileError, match=reason):
        read_log(path)


def test_truncated_tlog_keeps_what_was_read(tmp_path: Path) -> None:
    path = tmp_path / "cut.tlog"
    write_tlog(path, {1: _flight(300, 4)}, {1: 2}, garbage=False)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2 + 7])
    tracks = read_log(path)
    assert 100 < len(tracks[(1, 1)].position) < 200


def test_mavlink1_and_2_mixed_in_one_tlog(tmp_path: Path) -> None:
    from pymavlink.dialects.v10 import common as mavlink1

    v1 = mavlink1.MAVLink(None, srcSystem=7, srcComponent=1)
    v2 = mavlink2.MAVLink(None, srcSystem=8, srcComponent=1)
    path = tmp_path / "mixed.tlog"
    with open(path, "wb") as f:
        for k in range(100):
            for mav in (v1, v2):
                for pkt in (mav.local_position_ned_encode(1000 + 40 * k, k, 0, 0, 0, 0, 0).pack(mav),
                            mav.attitude_encode(1000 + 40 * k, 0, 0, 0.01 * k, 0, 0, 0).pack(mav)):
                    f.write(struct.pack(">Q", 1_700_000_000_000_000 + 40_000 * k) + pkt)
    tracks = read_log(path)
    assert {k: (len(t.position), len(t.attitude)) for k, t in tracks.items()} == {(7, 1): (100, 100), (8, 1): (100, 100)}
    np.testing.assert_array_equal(tracks[(7, 1)].position.values[:, 0], np.arange(100))


def test_vehicle_cap_and_non_vehicle_components(tmp_path: Path) -> None:
    path = tmp_path / "many.tlog"
    with open(path, "wb") as f:
        cam = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)
        f.write(struct.pack(">Q", 1) + cam.heartbeat_encode(30, 8, 0, 0, 4).pack(cam))  # a camera
        for i in range(1100):
            mav = mavlink2.MAVLink(None, srcSystem=1 + i % 250, srcComponent=1 + i // 250)
            f.write(struct.pack(">Q", 2 + i) + mav.attitude_encode(100, 0, 0, 0, 0, 0, 0).pack(mav))
    stats: dict = {}
    tracks = read_tlog(path, stats=stats, max_vehicles=1000)
    assert len(tracks) == 1000 and stats["ignored_vehicles"] == 100
    assert (1, 100) not in tracks


def test_ulog_files_go_to_the_ulog_reader_or_a_clean_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file starting b"ULog" is read by mavclass.telemetry.ulog.read_ulog when that module exists, else it
    is a clean "not supported" error (read_log lives in logfile.py; tlog.read_log is the same function)."""
    import sys
    import types

    from mavclass.telemetry import logfile
    from mavclass.telemetry.track import Track

    assert read_log is logfile.read_log
    path = tmp_path / "flight.ulg"
    path.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(200))
    calls = []

    def fake_read_ulog(p, capacity, stats):
        calls.append((str(p), capacity))
        return {(1, 1): Track.from_arrays(np.arange(3.0), np.zeros((3, 6)), np.arange(3.0), np.zeros((3, 6)))}

    fake = types.ModuleType("mavclass.telemetry.ulog")
    fake.read_ulog = fake_read_ulog
    monkeypatch.setitem(sys.modules, "mavclass.telemetry.ulog", fake)
    monkeypatch.setattr(logfile, "ulog_supported", lambda: True)
    assert list(read_log(path, capacity=1234)) == [(1, 1)] and calls == [(str(path), 1234)]
    monkeypatch.setattr(logfile, "ulog_supported", lambda: False)
    with pytest.raises(TelemetryFileError, match="PX4 ULog \\(not supported\\)"):
        read_log(path)
