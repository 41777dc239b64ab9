"""Track.status from every reader: tlog and live (HEARTBEAT, EXTENDED_SYS_STATE, GPS_RAW_INT,
EKF_STATUS_REPORT, ESTIMATOR_STATUS) and DataFlash (ARM, EV, GPS.Status, XKF4/NKF4 health), on logs made here."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavclass.telemetry.dataflash import read_dataflash
from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.routing import ekf_position_ok
from mavclass.telemetry.tlog import read_tlog
from sim.mavlink.dataflash_writer import LogFormat, fmt_record

ARMED = 128


def write_tlog(path: Path, packets: list[tuple[int, bytes]]) -> None:
    """(ms, packet) pairs as tlog records (8-byte big-endian UNIX µs stamp + packet)."""
    with open(path, "wb") as f:
        for ms, pkt in packets:
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + ms * 1000) + pkt)


def attitude(mav, ms: int) -> bytes:
    return mav.attitude_encode(ms, 0.01, 0.02, 0.03, 0.0, 0.0, 0.0).pack(mav)


def series(tr, name: str) -> list[tuple[float, float]]:
    """(time ms, value) of every stored change of one status field."""
    t, v = tr.status.changes(name)
    return list(zip(t.tolist(), v.tolist(), strict=True))


def status_packets() -> list[tuple[int, bytes]]:
    """One vehicle (1, 1): a disarmed heartbeat before any boot time, then ATTITUDE at 1000 ms...,
    status messages after some of them."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = [(0, mav.heartbeat_encode(2, 3, 0, 0, 3).pack(mav))]  # before any time_boot_ms: stamped 0
    for k in range(20):
        ms = 1000 + 100 * k
        out.append((ms, attitude(mav, ms)))
        if k == 5:
            out.append((ms, mav.heartbeat_encode(2, 3, ARMED, 0, 4).pack(mav)))
            out.append((ms, mav.extended_sys_state_encode(0, 1).pack(mav)))  # on ground
            out.append((ms, mav.gps_raw_int_encode(123456789, 3, 0, 0, 0, 100, 100, 0, 0, 10).pack(mav)))
            out.append((ms, mav.ekf_status_report_encode(1 | 2 | 4 | 8 | 16 | 32, 0, 0, 0, 0, 0).pack(mav)))
        if k == 10:
            out.append((ms, mav.extended_sys_state_encode(0, 3).pack(mav)))  # taking off: not landed
            out.append((ms, mav.extended_sys_state_encode(0, 0).pack(mav)))  # undefined: skipped
            out.append((ms, mav.gps_raw_int_encode(123456789, 1, 0, 0, 0, 100, 100, 0, 0, 3).pack(mav)))
            out.append((ms, mav.ekf_status_report_encode(1 | 8 | 16 | 128, 0, 0, 0, 0, 0).pack(mav)))  # const pos
        if k == 15:
            out.append((ms, mav.heartbeat_encode(2, 3, 0, 0, 3).pack(mav)))
            out.append((ms, mav.extended_sys_state_encode(0, 1).pack(mav)))
            out.append((ms, mav.ekf_status_report_encode(1 | 8 | 16 | 1024, 0, 0, 0, 0, 0).pack(mav)))  # uninit
    return out


def check_status(tr) -> None:
    assert series(tr, "armed") == [(0.0, 0.0), (1500.0, 1.0), (2500.0, 0.0)]
    assert series(tr, "system_status") == [(0.0, 3.0), (1500.0, 4.0), (2500.0, 3.0)]
    assert series(tr, "landed") == [(1500.0, 1.0), (2000.0, 0.0), (2500.0, 1.0)]
    assert series(tr, "gps_fix") == [(1500.0, 3.0), (2000.0, 1.0)]
    assert series(tr, "position_ok") == [(1500.0, 1.0), (2000.0, 0.0)]
    assert tr.status.share_between("armed", 1500.0, 2500.0, 1.0) == pytest.approx(1.0)


def test_tlog_status_from_heartbeat_sys_state_gps_and_ekf(tmp_path: Path) -> None:
    path = tmp_path / "status.tlog"
    write_tlog(path, status_packets())
    tracks = read_tlog(path)
    assert list(tracks) == [(1, 1)]
    check_status(tracks[(1, 1)])


def test_live_status_same_as_tlog() -> None:
    link = LiveLink("udpin:127.0.0.1:0", start=False, heartbeat=False)
    try:
        for _, pkt in status_packets():
            link.feed(pkt)
        tr = link.track((1, 1))
        assert tr is not None
        check_status(tr)
    finally:
        link.stop()


def test_status_of_a_component_without_track_and_of_invalid_autopilot_is_ignored(tmp_path: Path) -> None:
    """GPS_RAW_INT from an id with no data makes no Track; an autopilot-INVALID heartbeat of the
    vehicle's own id says nothing about arming."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink2.MAVLink(None, srcSystem=1, srcComponent=240)
    packets = [(1000, attitude(mav, 1000)), (1000, mav.heartbeat_encode(2, 3, 0, 0, 3).pack(mav)),
               (1100, attitude(mav, 1100)), (1100, mav.heartbeat_encode(2, 8, ARMED, 0, 4).pack(mav)),
               (1200, other.gps_raw_int_encode(0, 3, 0, 0, 0, 1, 1, 0, 0, 9).pack(other))]
    path = tmp_path / "other.tlog"
    write_tlog(path, packets)
    tracks = read_tlog(path)
    assert list(tracks) == [(1, 1)]
    assert series(tracks[(1, 1)], "armed") == [(1000.0, 0.0)]


def test_estimator_flag_rules() -> None:
    assert ekf_position_ok(8) == 1.0 and ekf_position_ok(16) == 1.0
    assert ekf_position_ok(1 | 2 | 4 | 32) == 0.0  # no horizontal position
    assert ekf_position_ok(16 | 128) == 0.0  # constant-position mode
    assert ekf_position_ok(16 | 1024) == 0.0  # EKF_UNINITIALIZED (ArduPilot)
    assert ekf_position_ok(16 | 32768) == 0.0  # EKF_GPS_GLITCHING (ArduPilot)
    assert ekf_position_ok(16 | 1024, px4=True) == 0.0  # ESTIMATOR_GPS_GLITCH (PX4)
    assert ekf_position_ok(16 | 32768, px4=True) == 1.0  # not a PX4 bit
    assert ekf_position_ok(16, ratios=(0.2, 0.9, 1.0)) == 1.0
    assert ekf_position_ok(16, ratios=(0.2, 1.7, 0.1)) == 0.0  # the filter rejects its position fixes
    assert ekf_position_ok(16, ratios=(float("nan"),)) == 1.0  # an unknown ratio says nothing


def test_tlog_innovation_ratios_and_glitch_of_ardupilot(tmp_path: Path) -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = [(1000, attitude(mav, 1000)),
               (1000, mav.ekf_status_report_encode(16 | 8, 0.3, 0.5, 0.2, 0.1, 0.0).pack(mav)),
               (1100, attitude(mav, 1100)),
               (1100, mav.ekf_status_report_encode(16 | 8, 0.3, 2.5, 0.2, 0.1, 0.0).pack(mav)),
               (1200, attitude(mav, 1200)),
               (1200, mav.ekf_status_report_encode(16 | 8, 0.3, 0.5, 0.2, 0.1, 0.0).pack(mav)),
               (1300, attitude(mav, 1300)),
               (1300, mav.ekf_status_report_encode(16 | 8 | 32768, 0.3, 0.5, 0.2, 0.1, 0.0).pack(mav))]
    path = tmp_path / "glitch.tlog"
    write_tlog(path, packets)
    assert series(read_tlog(path)[(1, 1)], "position_ok") == [(1000.0, 1.0), (1100.0, 0.0), (1200.0, 1.0),
                                                             (1300.0, 0.0)]


def test_tlog_estimator_status_of_px4(tmp_path: Path) -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = [(1000, attitude(mav, 1000)),
               (1000, mav.estimator_status_encode(0, 1 | 16 | 32768, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)),
               (1100, attitude(mav, 1100)),
               (1100, mav.estimator_status_encode(0, 1 | 128, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)),
               (1200, attitude(mav, 1200)),
               (1200, mav.estimator_status_encode(0, 1 | 16, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)),
               (1300, attitude(mav, 1300)),
               (1300, mav.estimator_status_encode(0, 1 | 16 | 1024, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)),
               (1400, attitude(mav, 1400)),
               (1400, mav.estimator_status_encode(0, 1 | 16, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)),
               (1500, attitude(mav, 1500)),
               (1500, mav.estimator_status_encode(0, 1 | 16, 0, 1.5, 0, 0, 0, 0, 0, 0).pack(mav))]
    path = tmp_path / "px4.tlog"
    write_tlog(path, packets)
    assert series(read_tlog(path)[(1, 1)], "position_ok") == [(1000.0, 1.0), (1100.0, 0.0), (1200.0, 1.0),
                                                             (1300.0, 0.0), (1400.0, 1.0), (1500.0, 0.0)]


# ---- DataFlash ------------------------------------------------------------------------------------

F_ATT = LogFormat(129, "ATT", "QffffffHH", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw",
                                            "ErrRP", "ErrYaw"))
F_GPS = LogFormat(130, "GPS", "QBBIHBcLLeffff", ("TimeUS", "I", "Status", "GMS", "GWk", "NSats", "HDop", "Lat",
                                                 "Lng", "Alt", "Spd", "GCrs", "VZ", "Yaw"))
F_EV = LogFormat(131, "EV", "QB", ("TimeUS", "Id"))
F_ARM = LogFormat(132, "ARM", "QBIbB", ("TimeUS", "ArmState", "ArmChecks", "Forced", "Method"))
F_XKF4 = LogFormat(133, "XKF4", "QBcccccfffHBIBB", ("TimeUS", "C", "SV", "SP", "SH", "SM", "SVT", "errRP", "OFN",
                                                   "OFE", "FS", "TS", "SS", "GPS", "PI"))
F_EV_OLD = LogFormat(134, "EV", "B", ("Id",))  # ArduCopter 3.1: no time field
F_ATT_OLD = LogFormat(135, "ATT", "IccccCC", ("TimeMS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw"))
F_MSG = LogFormat(136, "MSG", "QZ", ("TimeUS", "Message"))
F_PARM = LogFormat(137, "PARM", "QNf", ("TimeUS", "Name", "Value"))
F_STAT = LogFormat(138, "STAT", "QBfBBBBBBB", ("TimeUS", "isFlying", "isFlyProb", "Armed", "Safety", "Crash",
                                              "Still", "Stage", "Hit", "Pad"))


def write_dataflash(path: Path, records: list[tuple[LogFormat, tuple]]) -> None:
    """FMT records for every format used, then the records in the order given."""
    formats = {f.name + str(f.type_id): f for f, _ in records}
    with open(path, "wb") as out:
        out.write(b"".join(fmt_record(f) for f in formats.values()))
        out.write(b"".join(f.pack(v) for f, v in records))


def att(us: int) -> tuple[LogFormat, tuple]:
    return F_ATT, (us, 0, 1.0, 0, 2.0, 0, 30.0, 0, 0)


def gps(us: int, status: int, instance: int = 0, lat: float = 47.0, lng: float = 8.0) -> tuple[LogFormat, tuple]:
    return F_GPS, (us, instance, status, 0, 0, 10, 1.0, lat, lng, 500.0, 0.0, 0.0, 0.0, 0.0)


def xkf4(us: int, ss: int, sp: float = 0.1, core: int = 0) -> tuple[LogFormat, tuple]:
    return F_XKF4, (us, core, 0.1, sp, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, ss, 0, 0)


def test_dataflash_arm_events_gps_fix_and_ekf_health(tmp_path: Path) -> None:
    recs: list = []
    for k in range(50):
        us = 1_000_000 + 100_000 * k
        recs.append(att(us))
        if k % 5 == 0:
            recs.append(gps(us, 1 if k < 10 else 3))
            recs.append(gps(us, 0, instance=1))  # a second receiver: not the one used
            good = 1 | 2 | 4 | 8 | 16 | 32  # nav_filter_status: horizontal position valid
            ss = good | 128 if k < 15 else good  # constant-position mode until 2.5 s
            recs.append(xkf4(us, ss, sp=2.0 if k == 30 else 0.1))  # a rejected position innovation at 4.0 s
            recs.append(xkf4(us, 0, core=1))  # another core: not used
        if k == 12:
            recs.append((F_ARM, (us, 1, 0, 0, 1)))
        if k == 20:
            recs.append((F_EV, (us, 28)))  # NOT_LANDED
        if k == 40:
            recs.append((F_EV, (us, 18)))  # LAND_COMPLETE
            recs.append((F_EV, (us, 11)))  # DISARMED
    path = tmp_path / "status.bin"
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert series(tr, "armed") == [(2200.0, 1.0), (5000.0, 0.0)]
    assert series(tr, "landed") == [(3000.0, 0.0), (5000.0, 1.0)]
    assert series(tr, "gps_fix") == [(1000.0, 1.0), (2000.0, 3.0)]
    assert series(tr, "position_ok") == [(1000.0, 0.0), (2500.0, 1.0), (4000.0, 0.0), (4500.0, 1.0)]


def test_dataflash_plane_stat_gives_armed_and_landed(tmp_path: Path) -> None:
    """ArduPlane logs its own flight state in STAT (Armed, isFlying), also when arming is not required."""
    recs: list = []
    for k in range(40):
        us = 1_000_000 + 100_000 * k
        recs.append(att(us))
        if k % 2 == 0:
            flying = 1 if 10 <= k < 30 else 0
            recs.append((F_STAT, (us, flying, float(flying), 1 if k >= 6 else 0, 1, 0, 0, 3, 0, 0)))
    path = tmp_path / "plane.bin"
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert series(tr, "armed") == [(1000.0, 0.0), (1600.0, 1.0)]
    assert series(tr, "landed") == [(1000.0, 1.0), (2000.0, 0.0), (4000.0, 1.0)]


def test_dataflash_events_without_time_take_the_latest_time(tmp_path: Path) -> None:
    """ArduCopter 3.1 EV records carry no time: stamped with the latest time seen (ATT TimeMS here)."""
    recs: list = []
    for k in range(10):
        recs.append((F_ATT_OLD, (30_000 + 100 * k, 0, 1.0, 0, 2.0, 0, 30.0)))
        if k == 3:
            recs.append((F_EV_OLD, (10,)))
    path = tmp_path / "old.bin"
    write_dataflash(path, recs)
    assert series(read_dataflash(path)[(1, 1)], "armed") == [(30_300.0, 1.0)]


def test_dataflash_quadplane_is_declared_vtol(tmp_path: Path) -> None:
    recs = [(F_MSG, (1000, "ArduPlane V4.5.7 (12345678)")), (F_PARM, (1000, "Q_ENABLE", 1.0))]
    recs += [att(1_000_000 + 100_000 * k) for k in range(5)]
    path = tmp_path / "quadplane.bin"
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert tr.declared == "quadplane" and tr.declared_class == "vtol" and tr.mav_type == 1
    recs[1] = (F_PARM, (1000, "Q_ENABLE", 0.0))
    write_dataflash(path, recs)
    tr = read_dataflash(path)[(1, 1)]
    assert tr.declared == "fixed-wing" and tr.declared_class == "fixed-wing"


def test_status_series_stays_bounded_on_a_flapping_field(tmp_path: Path) -> None:
    """A hostile log toggling armed at every record: the series keeps at most its cap of changes."""
    from mavclass.telemetry.status import MAX_CHANGES

    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    packets = []
    for k in range(MAX_CHANGES + 500):
        packets.append((k, attitude(mav, 1000 + k)))
        packets.append((k, mav.heartbeat_encode(2, 3, ARMED * (k % 2), 0, 4).pack(mav)))
    path = tmp_path / "flap.tlog"
    write_tlog(path, packets)
    tr = read_tlog(path)[(1, 1)]
    t, _ = tr.status.changes("armed")
    assert MAX_CHANGES // 2 < len(t) <= MAX_CHANGES
    assert np.all(np.diff(t) > 0)


def test_an_empty_estimator_report_is_not_a_report(tmp_path: Path) -> None:
    """EKF_STATUS_REPORT / ESTIMATOR_STATUS with flags and every ratio 0 (an autopilot that sends the
    message without filling it) leaves position_ok unknown; flags 0 with a filled ratio is a report."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    empty = [(ms, p) for k in range(5) for ms in [1000 + 100 * k]
             for p in (attitude(mav, ms), mav.ekf_status_report_encode(0, 0, 0, 0, 0, 0).pack(mav))]
    path = tmp_path / "empty.tlog"
    write_tlog(path, empty)
    tr = read_tlog(path)[(1, 1)]
    assert not tr.status.known("position_ok")
    filled = empty + [(1600, attitude(mav, 1600)), (1600, mav.ekf_status_report_encode(0, 0.4, 0, 0, 0, 0).pack(mav))]
    write_tlog(path, filled)
    assert series(read_tlog(path)[(1, 1)], "position_ok") == [(1600.0, 0.0)]
    px4 = [(1000, attitude(mav, 1000)),
           (1000, mav.estimator_status_encode(1_000_000, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))]
    write_tlog(path, px4)
    assert not read_tlog(path)[(1, 1)].status.known("position_ok")


def test_dataflash_estimator_health_all_zero_is_not_reported(tmp_path: Path) -> None:
    recs: list = []
    for k in range(20):
        us = 1_000_000 + 100_000 * k
        recs += [att(us), (F_XKF4, (us, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0))]
    path = tmp_path / "zero.bin"
    write_dataflash(path, recs)
    assert not read_dataflash(path)[(1, 1)].status.known("position_ok")
    recs.append(xkf4(3_100_000, 0, sp=0.2))  # one filled record: the log reports its estimator
    write_dataflash(path, recs)
    assert read_dataflash(path)[(1, 1)].status.known("position_ok")
