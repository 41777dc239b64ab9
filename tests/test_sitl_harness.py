"""scripts/sitl_flights.py: the drawn missions (fast, no SITL) and one tiny real ArduPilot SITL
flight (skipped when the shared SITL binaries are absent)."""

from __future__ import annotations

import csv
import importlib.util
import math
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "sitl_flights.py"


@pytest.fixture(scope="module")
def harness():
    spec = importlib.util.spec_from_file_location("sitl_flights", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sitl_flights"] = module  # dataclasses look their module up
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("sitl_flights", None)


def _nav_points(h, plan) -> list[tuple[float, float]]:
    """(north, east) metres of the mission's waypoints (not home, not commands without a place)."""
    wp = h.mavlink.MAV_CMD_NAV_WAYPOINT
    out = []
    for it in plan.items[1:]:
        if it.command == wp:
            north = math.radians(it.lat - h.HOME[0]) * h.EARTH_R
            east = math.radians(it.lon - h.HOME[1]) * h.EARTH_R * math.cos(math.radians(h.HOME[0]))
            out.append((north, east))
    return out


def test_drawn_missions_have_their_shape_and_the_seed_fixes_them(harness) -> None:
    h, ml = harness, harness.mavlink
    ratios = []
    for index in range(12):
        quad = h.draw_flight("quad", index, seed=3)
        cmds = [it.command for it in quad.items]
        assert quad.items[0].frame == ml.MAV_FRAME_GLOBAL and cmds[1] == ml.MAV_CMD_NAV_TAKEOFF
        assert cmds[-1] == ml.MAV_CMD_NAV_RETURN_TO_LAUNCH
        yaws = [i for i, c in enumerate(cmds) if c == ml.MAV_CMD_CONDITION_YAW]
        assert 2 <= len(yaws) <= 4  # each turns the copter hovering: stop, yaw, hold
        assert all(cmds[i - 1] == cmds[i + 1] == ml.MAV_CMD_NAV_LOITER_TIME for i in yaws)
        assert len({round(quad.items[i].p1) for i in yaws}) > 1  # varied headings
        assert 10 <= quad.takeoff_alt <= 30 and 3 <= quad.speed <= 12 and 4 <= quad.waypoints <= 8
        speed = [it for it in quad.items if it.command == ml.MAV_CMD_DO_CHANGE_SPEED][0]
        assert speed.p2 == pytest.approx(quad.speed)
        pts = np.array(_nav_points(h, quad))
        legs = np.hypot(*np.diff(pts, axis=0).T)
        assert np.all((legs > 99) & (legs < 401)), legs
        ratios.append(quad.expected_s / (quad.minutes_target * 60))
        assert quad.ground_armed_s == 0 or 20 <= quad.ground_armed_s <= 90
        assert quad.params["DISARM_DELAY"] == (0 if quad.ground_armed_s else 10)

        plane = h.draw_flight("plane", index, seed=3)
        cmds = [it.command for it in plane.items]
        assert cmds[1] == ml.MAV_CMD_NAV_TAKEOFF and plane.items[1].p1 == 12
        assert 40 <= plane.items[1].alt <= 80 and cmds[-1] == ml.MAV_CMD_NAV_LAND
        assert ml.MAV_CMD_CONDITION_YAW not in cmds and 12 <= plane.speed <= 22
        assert 20 <= plane.ground_armed_s <= 90
        vtol = h.draw_flight("quadplane", index, seed=3)
        cmds = [it.command for it in vtol.items]
        assert cmds[1] == ml.MAV_CMD_NAV_VTOL_TAKEOFF and cmds[-1] == ml.MAV_CMD_NAV_VTOL_LAND
        heli = h.draw_flight("heli", index, seed=3)
        assert heli.params["RC8_OPTION"] == 32
        assert ml.MAV_CMD_CONDITION_YAW in [it.command for it in heli.items]
        for plan in (quad, plane, vtol, heli):
            assert 0 <= plan.wind_speed <= 10 and 0 <= plan.turbulence <= 2
            assert 4 <= plan.rate_hz <= 25 and 3 <= plan.minutes_target <= 5
            assert plan.params["SIM_WIND_SPD"] == pytest.approx(plan.wind_speed)

    # sized to --minutes (3-5 by default); longer only where slow legs of >= 100 m cannot fit
    assert 0.9 < np.median(ratios) < 1.15 and max(ratios) < 2.0, ratios

    fleet = [("quad", 2), ("heli", 1), ("plane", 1), ("quadplane", 1)]
    a, b = h.draw_flights(fleet, seed=7), h.draw_flights(fleet, seed=7)
    assert [asdict(p) for p in a] == [asdict(p) for p in b]
    assert [asdict(p) for p in a] != [asdict(p) for p in h.draw_flights(fleet, seed=8)]
    assert asdict(a[3]) == asdict(h.draw_flight("plane", 3, seed=7))  # a flight is its own draw
    assert [p.name for p in a] == ["sitl-quad-000", "sitl-quad-001", "sitl-heli-002",
                                   "sitl-plane-003", "sitl-quadplane-004"]
    tiny = h.draw_flight("quad", 0, seed=1, tiny=True)
    assert [it.command for it in tiny.items] == [
        ml.MAV_CMD_NAV_WAYPOINT, ml.MAV_CMD_NAV_TAKEOFF, ml.MAV_CMD_DO_CHANGE_SPEED,
        ml.MAV_CMD_NAV_WAYPOINT, ml.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    assert tiny.items[1].alt == 10
    assert math.hypot(*_nav_points(h, tiny)[0]) == pytest.approx(50, abs=1)
    assert h.parse_vehicles("quad:4,heli:2,plane") == [("quad", 4), ("heli", 2), ("plane", 1)]


SITL = Path(os.environ.get("MAVCLASS_SITL") or SCRIPT.resolve().parents[2] / "shared" / "sitl")


@pytest.mark.slow
@pytest.mark.skipif(not (SITL / "bin" / "arducopter").is_file(),
                    reason="no ArduPilot SITL binaries")
def test_tiny_sitl_quad_flight_writes_real_time_logs(tmp_path) -> None:
    from pymavlink import mavutil

    out = tmp_path / "out"
    started = time.monotonic()
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(out), "--vehicles", "quad:1", "--tiny",
         "--speedup", "25", "--jobs", "1", "--wind", "0-3", "--rates", "10-10", "--seed", "2",
         "--sitl", str(SITL)],
        capture_output=True, text=True, timeout=150)
    wall = time.monotonic() - started
    assert proc.returncode == 0, proc.stdout + proc.stderr
    tlog, binlog = out / "sitl-quad-000.tlog", out / "sitl-quad-000.bin"
    assert tlog.stat().st_size > 10_000 and binlog.stat().st_size > 10_000, proc.stdout
    with open(binlog, "rb") as f:
        assert f.read(2) == b"\xa3\x95"  # DataFlash record header

    log = mavutil.mavlogfile(str(tlog), robust_parsing=True)
    stamps, att, lpn, beats = [], [], 0, 0
    while (m := log.recv_msg()) is not None:
        stamps.append(m._timestamp)
        kind = m.get_type()
        if kind == "ATTITUDE":
            att.append((m._timestamp, m.time_boot_ms / 1000.0))
        lpn += kind == "LOCAL_POSITION_NED"
        beats += kind == "HEARTBEAT" and m.get_srcSystem() == 1
    assert lpn > 100 and beats > 30 and len(att) > 100
    assert np.all(np.diff(stamps) >= 0)  # never back in time
    att_arr = np.array(att)
    steps = np.diff(att_arr[:, 0])
    # the firmware may send an ATTITUDE twice with one time_boot_ms (a stream and a message interval
    # both due): the same vehicle time, never an earlier one
    assert np.all(steps >= 0) and np.mean(steps > 0) > 0.98
    # record stamps follow the vehicle's clock, not the host's compressed receive times
    np.testing.assert_allclose(np.diff(att_arr[:, 0]), np.diff(att_arr[:, 1]), atol=2e-3)
    span = att_arr[-1, 0] - att_arr[0, 0]
    assert span > 60 and span > 2 * wall, (span, wall)
    assert 8 < (len(att) - 1) / span < 12  # the 10 Hz asked for, in vehicle time

    with open(out / "truth.csv", newline="") as f:
        rows = {r["file"]: r for r in csv.DictReader(f)}
    assert set(rows) == {tlog.name, binlog.name}
    row = rows[tlog.name]
    assert row["class"] == "quadcopter" and row["flight"] == "yes" and row["vehicle"] == "quad"
    assert float(row["alt_max_m"]) > 5 and row["seed"] == "2" and float(row["rate_hz"]) == 10
