"""An independent MAVLink stack sees our vehicles: MAVSDK as a ground station on a loopback UDP port.

The installed ``mavsdk`` (v4) is the native binding (libcmavsdk in the wheel,
no mavsdk_server process): one ``Mavsdk`` instance discovers every system on
its connection, so all simulated vehicles share one port here.
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from sim.mavlink.fleet import fly_fleet, parse_vehicles
from sim.mavlink.streamer import start_streaming

mavsdk = pytest.importorskip("mavsdk", reason="the mavsdk package is not installed")

pytestmark = pytest.mark.timeout(90)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ground_station():
    """A MAVSDK ground station, or a skip if its native library cannot run on this machine."""
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk

        return Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    except OSError as exc:  # libcmavsdk.so failed to load
        pytest.skip(f"MAVSDK's native library cannot run here: {exc}")


def wait_for(predicate, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def test_mavsdk_discovers_each_vehicle_and_reads_its_telemetry() -> None:
    from mavsdk import Autopilot, ConnectionResult, Vehicle
    from mavsdk.plugins.telemetry import Telemetry

    fleet = fly_fleet(parse_vehicles("quadcopter:1,fixed-wing:1,helicopter:1"), family="paper",
                      duration=10.0, seed=11)
    vehicles = [f.vehicle for f in fleet]
    vehicles[2].declared_type = 1  # the helicopter claims MAV_TYPE_FIXED_WING: MAVSDK must report the claim
    by_id = {v.sysid: v for v in vehicles}
    port = free_udp_port()
    gcs = ground_station()
    thread = stop = None
    try:
        assert gcs.add_any_connection(f"udpin://127.0.0.1:{port}") == ConnectionResult.SUCCESS
        thread, stop, _ = start_streaming(vehicles, f"udpout:127.0.0.1:{port}", speed=2.0)
        assert wait_for(lambda: gcs.system_count() >= 3, 8.0), f"MAVSDK saw {gcs.system_count()} systems"
        systems = {s.get_system_id(): s for s in gcs.get_systems()}
        assert set(systems) == set(by_id)
        lock = threading.Lock()
        got: dict[int, dict[str, list]] = {sid: {"pv": [], "att": [], "rate": []} for sid in systems}
        plugins = []

        def keep(sid: int, key: str):
            def cb(data, _user) -> None:
                with lock:
                    got[sid][key].append(data)
            return cb

        for sid, system in systems.items():
            tel = Telemetry(system)
            plugins.append(tel)
            tel.subscribe_position_velocity_ned(keep(sid, "pv"))
            tel.subscribe_attitude_euler(keep(sid, "att"))
            tel.subscribe_attitude_angular_velocity_body(keep(sid, "rate"))
        enough = lambda: all(len(g[k]) >= 40 for g in got.values() for k in g)  # noqa: E731
        assert wait_for(enough, 8.0), {sid: {k: len(v) for k, v in g.items()} for sid, g in got.items()}
        assert wait_for(lambda: all(s.is_connected() for s in systems.values()), 3.0)
        expected_vehicle = {2: Vehicle.MULTICOPTER, 1: Vehicle.FIXED_WING, 4: Vehicle.MULTICOPTER}
        for sid, system in systems.items():
            assert system.has_autopilot()
            assert system.autopilot_type() == Autopilot.ARDUPILOT
            assert system.vehicle_type() == expected_vehicle[by_id[sid].declared_type]
        with lock:
            snapshot = {sid: {k: list(v) for k, v in g.items()} for sid, g in got.items()}
    finally:
        if stop is not None:
            stop.set()
            thread.join(5)
        gcs.destroy()

    for sid, g in snapshot.items():
        tel = by_id[sid].telemetry
        sent_pos = tel.position.astype(np.float64)
        for d in g["pv"]:
            row = np.array([d.position.north_m, d.position.east_m, d.position.down_m,
                            d.velocity.north_m_s, d.velocity.east_m_s, d.velocity.down_m_s])
            assert np.any(np.all(np.abs(sent_pos - row) <= 1e-6 * (1 + np.abs(row)), axis=1)), (
                f"system {sid}: MAVSDK reported a position/velocity we never sent: {row}")
        att_index = {int(ms) * 1000: i for i, ms in enumerate(tel.attitude_time_ms)}
        for a in g["att"]:
            i = att_index.get(int(a.timestamp_us))
            assert i is not None, f"system {sid}: attitude stamp {a.timestamp_us} us was never sent"
            want = np.degrees(tel.attitude[i, :3].astype(np.float64))
            got_deg = np.array([a.roll_deg, a.pitch_deg, a.yaw_deg])
            err = (got_deg - want + 180.0) % 360.0 - 180.0
            assert np.abs(err).max() < 1e-3, (sid, got_deg, want)
        sent_rates = tel.attitude[:, 3:6].astype(np.float64)
        for r in g["rate"]:
            row = np.array([r.roll_rad_s, r.pitch_rad_s, r.yaw_rad_s])
            assert np.any(np.all(np.abs(sent_rates - row) <= 1e-6 * (1 + np.abs(row)), axis=1)), (sid, row)
