"""Position without LOCAL_POSITION_NED / EKF messages: GLOBAL_POSITION_INT (tlog, live), DataFlash POS + GPS
velocity, GPS alone; the geodesy behind them; the same window builder on all of them; the real logs."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.dataflash import read_dataflash
from mavclass.telemetry.geo import course_to_ne, geodetic_to_ned, valid_fix
from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.tlog import read_log, read_tlog
from mavclass.telemetry.windows import build_windows
from sim.mavlink.dataflash_writer import LogFormat, fmt_record

REALLOGS = Path(__file__).resolve().parents[2] / "shared" / "reallogs"
LAT0, LON0, ALT0 = 47.0, 8.0, 500.0
# WGS-84 radii of curvature (meridian M, prime vertical N) at LAT0, for hand-checked offsets
_A, _E2 = 6378137.0, 6.69437999014e-3
_S = math.sin(math.radians(LAT0))
M0 = _A * (1 - _E2) / (1 - _E2 * _S * _S) ** 1.5
N0 = _A / math.sqrt(1 - _E2 * _S * _S)
DEG = math.pi / 180.0


# ---- geodesy -------------------------------------------------------------------------------------

def test_known_offsets_give_the_right_metres() -> None:
    # 0.01 deg of latitude on the equator is a(1 - e^2) * 0.01 deg = 1105.74 m
    ned = geodetic_to_ned(0.01, 0.0, 0.0, (0.0, 0.0, 0.0))[0]
    assert ned[0] == pytest.approx(1105.74, abs=0.01) and abs(ned[1]) < 1e-6
    # 0.01 deg of longitude at 60 deg north: N cos(60) * 0.01 deg = 558.00 m east, and the parallel curves
    # away from the tangent plane: d^2 tan(60) / 2N = 0.042 m north (a flat-earth shortcut gives 0)
    ned = geodetic_to_ned(60.0, 0.01, 0.0, (60.0, 0.0, 0.0))[0]
    assert ned[1] == pytest.approx(558.00, abs=0.01)
    assert ned[0] == pytest.approx(558.0**2 * math.tan(math.radians(60.0)) / (2 * 6394209.0), abs=0.002)
    # 100 m higher is 100 m less down; and small offsets match the radii of curvature
    ned = geodetic_to_ned([LAT0, LAT0 + 1e-4, LAT0], [LON0, LON0, LON0 + 1e-4], [ALT0 + 100, ALT0, ALT0],
                          (LAT0, LON0, ALT0))
    assert ned[0] == pytest.approx([0.0, 0.0, -100.0], abs=1e-6)
    assert ned[1, 0] == pytest.approx((M0 + ALT0) * 1e-4 * DEG, rel=1e-6)  # radii grow with the height
    assert ned[2, 1] == pytest.approx((N0 + ALT0) * math.cos(math.radians(LAT0)) * 1e-4 * DEG, rel=1e-6)


def test_no_fix_and_absurd_fixes_are_not_valid() -> None:
    assert valid_fix(np.array([0.0, 47.0, 91.0, np.nan]), np.array([0.0, 8.0, 0.0, 1.0])).tolist() == \
        [False, True, False, False]
    vn, ve = course_to_ne(np.array([2.0, 2.0]), np.array([0.0, 90.0]))
    assert vn == pytest.approx([2.0, 0.0], abs=1e-12) and ve == pytest.approx([0.0, 2.0], abs=1e-12)


# ---- tlog and live: GLOBAL_POSITION_INT ------------------------------------------------------------

def _fix(k: int) -> tuple[int, int, int, int, int, int]:
    """Fix k of a vehicle flying north at 2 m/s and climbing 0.5 m/s, 5 Hz: lat, lon (1e7 deg), alt (mm), vx, vy, vz (cm/s)."""
    t = 0.2 * k
    lat = LAT0 + 2.0 * t / (M0 * DEG)
    return int(round(lat * 1e7)), int(round(LON0 * 1e7)), int(round((ALT0 + 0.5 * t) * 1000)), 200, 0, -50


def global_packets(n: int = 150, local_from: int | None = None, no_fix_first: int = 3) -> list[tuple[int, bytes]]:
    """(ms, packet) of vehicle (1, 1): GLOBAL_POSITION_INT and ATTITUDE at 5 Hz, the first fixes at (0, 0);
    LOCAL_POSITION_NED too from sample ``local_from`` on."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = [(0, mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav))]
    for k in range(n):
        ms = 10_000 + 200 * k
        lat, lon, alt, vx, vy, vz = _fix(k) if k >= no_fix_first else (0, 0, 0, 0, 0, 0)
        out.append((ms, mav.global_position_int_encode(ms, lat, lon, alt, 0, vx, vy, vz, 0).pack(mav)))
        out.append((ms, mav.attitude_encode(ms, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0).pack(mav)))
        if local_from is not None and k >= local_from:
            out.append((ms, mav.local_position_ned_encode(ms, 1000.0 + k, 0.0, -5.0, 1.0, 0.0, 0.0).pack(mav)))
    return out


def write_tlog(path: Path, packets: list[tuple[int, bytes]]) -> None:
    with open(path, "wb") as f:
        for ms, pkt in packets:
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + ms * 1000) + pkt)


def check_global_track(tr, first: int = 3) -> None:
    assert tr.position_source == "GLOBAL_POSITION_INT"
    t, v = tr.position.time_ms, tr.position.values.astype(float)
    assert t[0] == 10_000 + 200 * first  # the no-fix samples were skipped
    k = (t - 10_000) / 200
    elapsed = 0.2 * (k - first)
    assert v[:, 0] == pytest.approx(2.0 * elapsed, abs=0.02)  # north about the first valid fix
    assert v[:, 1] == pytest.approx(0.0, abs=0.01)
    assert v[:, 2] == pytest.approx(-0.5 * elapsed, abs=0.01)  # down from alt AMSL
    assert v[:, 3:] == pytest.approx(np.tile([2.0, 0.0, -0.5], (len(t), 1)))  # cm/s NED -> m/s


def test_tlog_global_position_when_no_local(tmp_path: Path) -> None:
    path = tmp_path / "global.tlog"
    write_tlog(path, global_packets())
    tr = read_tlog(path)[(1, 1)]
    check_global_track(tr)
    assert tr.message_counts["GLOBAL_POSITION_INT"] == 150
    w = build_windows(tr, seconds=10.0, rate=25.0)  # the one window builder, on a GLOBAL-derived Track
    assert len(w.states) == 2
    assert w.states[0, :, 3] == pytest.approx(2.0, abs=1e-3)


def test_tlog_prefers_local_position_when_the_vehicle_sends_it(tmp_path: Path) -> None:
    path = tmp_path / "both.tlog"
    write_tlog(path, global_packets(local_from=100))
    tr = read_tlog(path)[(1, 1)]
    assert tr.position_source == "LOCAL_POSITION_NED"
    assert len(tr.position) == 50 and tr.position.values[0, 0] == pytest.approx(1100.0)


def test_live_uses_global_until_local_arrives_then_restarts_the_stream() -> None:
    link = LiveLink("udpin:127.0.0.1:0", start=False, heartbeat=False)
    try:
        packets = global_packets(local_from=100)
        for ms, pkt in packets:
            if ms >= 10_000 + 200 * 100:
                break
            link.feed(pkt)
        tr = link.track((1, 1))
        check_global_track(tr)
        assert len(tr.position) == 97
        for ms, pkt in packets:
            if ms >= 10_000 + 200 * 100:
                link.feed(pkt)
        tr = link.track((1, 1))
        assert tr.position_source == "LOCAL_POSITION_NED"
        v = tr.position.values
        assert len(v) == 50 and (v[:, 0] >= 1100.0).all()  # nothing of the GLOBAL stream is left: no mixing
        assert len(tr.attitude) == 150
    finally:
        link.stop()


# ---- DataFlash: POS + GPS velocity, GPS alone -------------------------------------------------------

F_ATT = LogFormat(129, "ATT", "IccccCC", ("TimeMS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw"))
# ArduCopter 3.1 GPS: TimeMS is the GPS week time, T the boot time
F_GPS_OLD = LogFormat(130, "GPS", "BIHBcLLeeEefI", ("Status", "TimeMS", "Week", "NSats", "HDop", "Lat", "Lng",
                                                    "RelAlt", "Alt", "Spd", "GCrs", "VZ", "T"))
F_GPS = LogFormat(131, "GPS", "QBBIHBcLLeffff", ("TimeUS", "I", "Status", "GMS", "GWk", "NSats", "HDop", "Lat",
                                                 "Lng", "Alt", "Spd", "GCrs", "VZ", "Yaw"))
F_POS = LogFormat(132, "POS", "QLLff", ("TimeUS", "Lat", "Lng", "Alt", "RelHomeAlt"))
F_ATT_US = LogFormat(133, "ATT", "QffffffHH", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw",
                                               "ErrRP", "ErrYaw"))


def write_dataflash(path: Path, records: list[tuple[LogFormat, tuple]]) -> None:
    formats = {f.type_id: f for f, _ in records}
    with open(path, "wb") as out:
        out.write(b"".join(fmt_record(f) for f in formats.values()))
        out.write(b"".join(f.pack(v) for f, v in records))


def _east(t: float) -> float:
    """Longitude of a vehicle flying east at 3 m/s from LON0."""
    return LON0 + 3.0 * t / (N0 * math.cos(math.radians(LAT0)) * DEG)


def test_dataflash_gps_alone_old_layout(tmp_path: Path) -> None:
    """ATT + GPS only (as ArduCopter 3.1 logs): GPS boot time from T, position about the first fix,
    velocity from Spd / GCrs / VZ (down); a no-fix row at (0, 0) skipped."""
    recs: list = []
    for k in range(300):  # ATT at 10 Hz, GPS at 5 Hz, 30 s
        ms = 30_000 + 100 * k
        recs.append((F_ATT, (ms, 0, 1.0, 0, 2.0, 0, 90.0)))
        if k % 2 == 0:
            t = 0.1 * k
            fix = (0.0, 0.0) if k == 0 else (LAT0, _east(t))
            recs.append((F_GPS_OLD, (3 if k else 1, 400_000_000 + 100 * k, 1815, 10, 1.0, fix[0], fix[1], 0.0,
                                     ALT0 - 0.2 * t, 3.0, 90.0, 0.2, ms)))
    path = tmp_path / "att_gps.bin"
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert tr.position_source == "GPS"
    t, v = tr.position.time_ms, tr.position.values.astype(float)
    assert t[0] == 30_200 and t[-1] == 30_000 + 100 * 298  # boot times (T), the no-fix row skipped
    elapsed = (t - 30_200) / 1000.0
    assert v[:, 1] == pytest.approx(3.0 * elapsed, abs=0.02)
    assert v[:, 0] == pytest.approx(0.0, abs=0.01)
    assert v[:, 2] == pytest.approx(0.2 * elapsed, abs=0.02)
    assert v[:, 3:] == pytest.approx(np.tile([0.0, 3.0, 0.2], (len(t), 1)), abs=1e-5)
    assert tr.status.changes("gps_fix")[1].tolist() == [1.0, 3.0]
    assert len(build_windows(tr, seconds=10.0, rate=25.0).states) == 2


def test_dataflash_pos_with_gps_velocity(tmp_path: Path) -> None:
    """POS positions at 10 Hz, velocity from GPS at 5 Hz interpolated onto POS times (north/east, not the angle);
    GPS instance 1 ignored."""
    recs: list = []
    for k in range(200):
        us = 5_000_000 + 100_000 * k
        t = 0.1 * k
        recs.append((F_ATT_US, (us, 0, 1.0, 0, 2.0, 0, 90.0, 0, 0)))
        recs.append((F_POS, (us, LAT0, _east(t), ALT0, 0.0)))
        if k % 2 == 0:
            course = 80.0 if k % 4 == 0 else 100.0  # alternating: the mean of the vectors is east
            recs.append((F_GPS, (us + 1, 0, 3, 0, 0, 10, 1.0, LAT0, _east(t), ALT0, 3.0, course, -0.1, 0.0)))
            recs.append((F_GPS, (us + 2, 1, 3, 0, 0, 10, 1.0, 0.0, 0.0, 0.0, 50.0, 0.0, 9.0, 0.0)))
    path = tmp_path / "pos_gps.bin"
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert tr.position_source == "POS"
    t, v = tr.position.time_ms, tr.position.values.astype(float)
    assert t[0] >= 5000.001 and len(t) >= 195  # POS rows inside the GPS time span
    assert v[:, 1] == pytest.approx(3.0 * (t - 5000) / 1000.0, abs=0.02)
    odd = np.isclose((t - 5000) % 200, 100, atol=2)  # half-way between an 80 deg and a 100 deg GPS course
    assert v[odd, 4] == pytest.approx(3.0 * math.sin(math.radians(80.0)), abs=0.01)
    assert v[odd, 3] == pytest.approx(0.0, abs=0.01)
    assert v[:, 5] == pytest.approx(-0.1, abs=1e-6)


def test_dataflash_ekf_still_wins_over_pos_and_gps() -> None:
    sample = Path(__file__).resolve().parents[1] / "logs"
    bins = sorted(sample.glob("*.bin"))
    if not bins:
        pytest.skip("no sample .bin logs")
    tr = next(iter(read_log(bins[0]).values()))
    assert tr.position_source in ("XKF1", "NKF1", "EKF1")


# ---- the real logs (development set; skipped when absent) ---------------------------------------------

@pytest.fixture(scope="module")
def real_tracks() -> list:
    if not REALLOGS.is_dir():
        pytest.skip("../shared/reallogs not present")
    from mavclass.telemetry.tlog import TelemetryFileError

    out = []
    for p in sorted(REALLOGS.iterdir()):  # the smaller ones (< 1 MB): enough of each kind, and quick
        if p.suffix.lower() not in (".tlog", ".bin") or p.stat().st_size > 1_000_000:
            continue
        try:
            out += list(read_log(p).values())
        except TelemetryFileError:
            continue
    return out


def test_real_logs_use_every_fallback_and_give_finite_positions(real_tracks: list) -> None:
    sources = {tr.position_source for tr in real_tracks if len(tr.position)}
    assert {"GLOBAL_POSITION_INT", "GPS", "LOCAL_POSITION_NED"} <= sources
    for tr in real_tracks:
        if len(tr.position):
            assert np.isfinite(tr.position.values).all()
            if tr.position_source in ("GLOBAL_POSITION_INT", "GPS", "POS"):
                assert np.abs(tr.position.values[:, :3]).max() < 50_000  # about the vehicle's own first fix


def test_real_logs_every_track_with_position_and_attitude_overlaps(real_tracks: list) -> None:
    """A track that has both streams from a fallback source has common time to window (the 0.0 s case is gone)."""
    for tr in real_tracks:
        if tr.position_source in ("GLOBAL_POSITION_INT", "GPS", "POS") and len(tr.attitude) > 10 and len(tr.position) > 10:
            assert tr.duration() > 0.0


def test_hostile_global_positions_never_crash_and_stay_in_range(tmp_path: Path) -> None:
    """Random GLOBAL_POSITION_INT fields (any lat/lon/alt/velocity, any time) in a tlog and on a live link:
    no exception, every stored sample finite and inside the Track's limits."""
    from mavclass.telemetry.track import POSITION_LIMIT_M, VELOCITY_LIMIT_MS

    rng = np.random.default_rng(5)
    mav = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
    i32 = np.iinfo(np.int32)
    packets = []
    for k in range(3000):
        ms = int(rng.integers(0, 2**32)) if k % 7 == 0 else 1000 + 20 * k
        lat, lon = (int(x) for x in rng.integers(i32.min, i32.max, 2)) if k % 3 else (470_000_000 + k, 80_000_000)
        alt = int(rng.integers(i32.min, i32.max))
        vel = (int(x) for x in rng.integers(-32768, 32767, 3))
        packets.append((k, mav.global_position_int_encode(ms, lat, lon, alt, 0, *vel, 0).pack(mav)))
    path = tmp_path / "hostile.tlog"
    write_tlog(path, packets)
    link = LiveLink("udpin:127.0.0.1:0", start=False, heartbeat=False)
    try:
        for _, pkt in packets:
            link.feed(pkt)
        live = link.track((3, 1))
    finally:
        link.stop()
    for tr in (read_tlog(path)[(3, 1)], live):
        v = tr.position.values
        assert len(v) <= tr.position.capacity and np.isfinite(v).all()
        assert (np.abs(v[:, :3]) <= POSITION_LIMIT_M).all() and (np.abs(v[:, 3:]) <= VELOCITY_LIMIT_MS).all()
