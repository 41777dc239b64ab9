"""LiveLink over loopback UDP: simulated flights come back as the simulator's states, vehicles kept apart,
bounded table, bad packets counted, slow consumers never stall intake, SET_MESSAGE_INTERVAL sent."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.track import Track
from mavclass.telemetry.windows import build_windows


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_handled(link: LiveLink, sent: int, timeout: float = 10.0) -> None:
    """Until the link has handled ``sent`` datagrams (its ``datagrams`` count is a barrier), not a fixed sleep."""
    deadline = time.monotonic() + timeout
    while link.datagrams < sent and time.monotonic() < deadline:
        time.sleep(0.01)
    assert link.datagrams == sent, (link.datagrams, sent)


def fleet(kinds: list[tuple[str, int]], seconds: float = 10.0, seed: int = 0, family: str = "missions"):
    from sim.mavlink.fleet import fly_fleet

    return fly_fleet(kinds, family=family, duration=seconds, seed=seed)


def send_all(vehicles, port: int, speed: float = 10.0) -> int:
    from sim.mavlink.streamer import stream_vehicles

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    class Sink:
        def write(self, buf: bytes) -> None:
            sock.sendto(buf, ("127.0.0.1", port))

    try:
        return stream_vehicles(vehicles, Sink(), speed=speed).packets
    finally:
        sock.close()


def test_round_trip_gives_back_simulator_states() -> None:
    flown = fleet([("fixed-wing", 1), ("helicopter", 1), ("quadcopter", 1)], seconds=10.0, seed=3)
    port = free_udp_port()
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    try:
        sent = send_all([f.vehicle for f in flown], port, speed=10.0)
        deadline = time.monotonic() + 5
        while link.packets < sent and time.monotonic() < deadline:
            time.sleep(0.02)
        assert link.packets == sent  # loopback, paced: nothing lost
        snap = link.snapshot(last_seconds=None)
    finally:
        link.stop()
    assert not link.running
    assert sorted(snap) == [(f.vehicle.sysid, 1) for f in flown]
    for f in flown:
        tel = f.vehicle.telemetry
        tr = snap[(f.vehicle.sysid, 1)]
        assert tr.mav_type == f.vehicle.declared_type and tr.declared == f.vehicle.kind
        # exactly what was sent (float32, integer ms), minus only what the Track rejects
        ref = Track.from_arrays(tel.position_time_ms, tel.position, tel.attitude_time_ms, tel.attitude)
        for got, want in ((tr.position, ref.position), (tr.attitude, ref.attitude)):
            np.testing.assert_array_equal(got.time_ms, want.time_ms)
            np.testing.assert_array_equal(got.values, want.values)
        # and the simulator's states at the message times, to float32 precision
        t = (tr.position.time_ms - tel.boot_ms) / 1000.0
        truth = np.stack([np.interp(t, f.time, f.states[:, c]) for c in range(6)], 1)
        np.testing.assert_allclose(tr.position.values, truth, rtol=1e-6, atol=1e-5)
        t = (tr.attitude.time_ms - tel.boot_ms) / 1000.0
        truth = np.stack([np.interp(t, f.time, f.states[:, c]) for c in range(6, 12)], 1)
        d = tr.attitude.values - truth
        d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi  # yaw is sent wrapped
        assert np.abs(d).max() < 1e-5
        assert tr.dropped == {}
        wb = build_windows(tr, seconds=9.0, rate=25.0)
        assert len(wb) == 1 and wb.motion[0] > 1.0


def test_vehicles_kept_apart_by_system_id() -> None:
    """Four vehicles on one port, interleaved; one HEARTBEAT from a GCS is not a vehicle."""
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with LiveLink(f"udpin:127.0.0.1:{port}") as link:
        mavs = {s: mavlink2.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2, 3, 200)}
        gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        sock.sendto(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs), ("127.0.0.1", port))
        for k in range(100):
            for s, mav in mavs.items():
                ms = 1000 * s + 40 * k
                sock.sendto(mav.local_position_ned_encode(ms, s, k, -s, 0, 0, 0).pack(mav), ("127.0.0.1", port))
                sock.sendto(mav.attitude_encode(ms, 0, 0, s / 100, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            if k % 25 == 0:
                for s, mav in mavs.items():
                    sock.sendto(mav.heartbeat_encode({1: 2, 2: 1, 3: 4, 200: 13}[s], 3, 0, 0, 4).pack(mav),
                                ("127.0.0.1", port))
            time.sleep(0.002)
        assert link.wait_for(count=4, samples=100, timeout=5)
        snap = link.snapshot()
    sock.close()
    assert sorted(snap) == [(1, 1), (2, 1), (3, 1), (200, 1)]
    for s in (1, 2, 3, 200):
        tr = snap[(s, 1)]
        assert np.all(tr.position.values[:, 0] == s) and np.all(tr.attitude.values[:, 2] == np.float32(s / 100))
        np.testing.assert_array_equal(tr.position.values[:, 1], np.arange(100))
    assert [snap[(s, 1)].declared for s in (1, 2, 3, 200)] == ["quadcopter", "fixed-wing", "helicopter", "hexarotor"]


def test_bad_packets_counted_and_table_bounded() -> None:
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    link = LiveLink(f"udpin:127.0.0.1:{port}", max_vehicles=8, stale_after=60.0)
    try:
        honest = mavlink2.MAVLink(None, srcSystem=42, srcComponent=1)
        rng = np.random.default_rng(0)
        for k in range(300):
            ms = 10_000 + 40 * k
            sock.sendto(honest.local_position_ned_encode(ms, 1, 2, 3, 0, 0, 0).pack(honest), addr)
            sock.sendto(honest.attitude_encode(ms, 0.1, 0, 0, 0, 0, 0).pack(honest), addr)
            if k % 3 == 0:  # a flood of one-packet system ids
                m = mavlink2.MAVLink(None, srcSystem=int(rng.integers(1, 255)) if k % 2 else 100 + k % 100,
                                     srcComponent=int(rng.integers(0, 255)))
                sock.sendto(m.attitude_encode(5, 0, 0, 0, 0, 0, 0).pack(m), addr)
            if k % 10 == 0:
                sock.sendto(bytes(rng.integers(0, 256, 40, dtype=np.uint8)), addr)  # garbage
                good = honest.attitude_encode(ms + 1, 0, 0, 0, 0, 0, 0).pack(honest)
                sock.sendto(good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]]), addr)  # wrong CRC
                sock.sendto(honest.local_position_ned_encode(ms + 2, float("nan"), 0, 0, 0, 0, 0).pack(honest), addr)
                sock.sendto(honest.attitude_encode(ms - 20, 0, 0, 0, 0, 0, 0).pack(honest), addr)  # late
            time.sleep(0.0005)
        wait_handled(link, sent=2 * 300 + 100 + 4 * 30)  # 2 a step, a flood id every 3rd, 4 bad every 10th
        assert link.wait_for(count=1, samples=250, timeout=5)
        keys = link.keys()
        bad = link.bad_packets()
        stats = link.stats()
        tr = link.track((42, 1))
    finally:
        link.stop()
        sock.close()
    assert len(keys) <= 8 and (42, 1) in keys  # bounded, and the honest vehicle survived the flood
    assert stats["evicted"] > 50
    assert bad.get("bad_crc", 0) >= 25 and bad.get("non_finite", 0) == 30 and bad.get("reordered", 0) >= 25
    assert len(tr.position) == 300 and np.all(tr.position.values[:, 0] == 1)
    assert stats["error"] is None


def test_stale_vehicles_expire_and_ring_is_bounded() -> None:
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    link = LiveLink(f"udpin:127.0.0.1:{port}", capacity=50, stale_after=1.5)
    try:
        mav = mavlink2.MAVLink(None, srcSystem=5, srcComponent=1)
        for k in range(200):
            sock.sendto(mav.local_position_ned_encode(1000 + 10 * k, k, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            time.sleep(0.0005)
        wait_handled(link, sent=200)
        tr = link.track((5, 1))
        assert tr is not None and len(tr.position) == 50 and tr.position.values[-1, 0] == 199
        deadline = time.monotonic() + 8
        while link.keys() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert link.keys() == [] and link.expired == 1
    finally:
        link.stop()
        sock.close()


def test_slow_consumer_does_not_stall_intake() -> None:
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    stop = threading.Event()
    held: list = []

    def slow_consumer() -> None:
        while not stop.is_set():
            held.append(link.snapshot())  # keeps copies, processes them slowly
            held[:] = held[-2:]
            time.sleep(0.2)

    th = threading.Thread(target=slow_consumer, daemon=True)
    th.start()
    try:
        mav = mavlink2.MAVLink(None, srcSystem=9, srcComponent=1)
        n = 2000
        for k in range(n):
            sock.sendto(mav.attitude_encode(1000 + 5 * k, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            if k % 50 == 0:
                time.sleep(0.002)
        deadline = time.monotonic() + 5
        while link.packets < n and time.monotonic() < deadline:
            time.sleep(0.01)
        assert link.packets == n
    finally:
        stop.set()
        th.join(2)
        link.stop()
        sock.close()


def test_set_message_interval_reaches_the_autopilot(stream_requests) -> None:
    """The link answers a vehicle (udpin learns its address) with COMMAND_LONG 511 per stream."""
    port = free_udp_port()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(2.0)
    with LiveLink(f"udpin:127.0.0.1:{port}") as link:
        got = stream_requests(link, vehicle, port)
    vehicle.close()
    assert {int(m.param1) for m in got} == {32, 30}
    assert all(m.command == 511 and m.target_system == 7 and m.param2 == pytest.approx(40_000) for m in got)


def test_reboot_over_udp_starts_a_new_segment() -> None:
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with LiveLink(f"udpin:127.0.0.1:{port}") as link:
        mav = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
        for boot, n in ((500_000, 300), (2_000, 300)):  # the autopilot reboots: time_boot_ms restarts
            for k in range(n):
                ms = boot + 40 * k
                yaw = float((0.05 * k + 3.0 + np.pi) % (2 * np.pi) - np.pi)  # crosses +-180 deg
                sock.sendto(mav.local_position_ned_encode(ms, k * 0.1, 0, -10, 2.5, 0, 0).pack(mav), ("127.0.0.1", port))
                sock.sendto(mav.attitude_encode(ms + 3, 0, 0, yaw, 0, 0, 1.25).pack(mav), ("127.0.0.1", port))
                if k % 20 == 0:
                    time.sleep(0.002)
        assert link.wait_for(count=1, samples=600, timeout=5)
        tr = link.track((3, 1))
    sock.close()
    assert tr.segments() == [0, 1]
    wb = build_windows(tr, seconds=10.0, rate=25.0)
    assert len(wb) == 2 and sorted(np.round(wb.t_start)) == [2.0, 500.0]
    np.testing.assert_allclose(wb.derivatives[..., 8], 1.25, atol=1e-3)  # yaw unwrapped across +-180 deg
    np.testing.assert_allclose(wb.derivatives[..., 0], 2.5, atol=1e-3)


def test_record_keeps_every_good_packet(tmp_path) -> None:
    from mavclass.telemetry.tlog import read_tlog

    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    path = tmp_path / "rec.tlog"
    link = LiveLink(f"udpin:127.0.0.1:{port}", record=str(path))
    mav = mavlink2.MAVLink(None, srcSystem=4, srcComponent=1)
    try:
        for k in range(50):
            sock.sendto(mav.local_position_ned_encode(100 + 40 * k, k, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            sock.sendto(mav.attitude_encode(100 + 40 * k, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            sock.sendto(mav.sys_status_encode(0, 0, 0, 500, 12000, 0, 80, 0, 0, 0, 0, 0, 0).pack(mav),
                        ("127.0.0.1", port))
            sock.sendto(b"\xfe\x05garbage", ("127.0.0.1", port))
        assert link.wait_for(count=1, samples=50, timeout=5)
    finally:
        link.stop()
        sock.close()
    stats: dict = {}
    tr = read_tlog(path, stats=stats)[(4, 1)]
    assert stats["messages"] == 150 and stats["bad_data"] == 0
    assert len(tr.position) == len(tr.attitude) == 50


def test_udpout_link_announces_itself_and_reads_replies() -> None:
    """On udpout the link speaks first (GCS HEARTBEAT at 1 Hz), the vehicle answers to that address."""
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(3.0)
    port = vehicle.getsockname()[1]
    with LiveLink(f"udpout:127.0.0.1:{port}") as link:
        data, gcs_addr = vehicle.recvfrom(1024)
        hb = [m for m in (mavlink2.MAVLink(None).parse_buffer(data) or []) if m.get_type() == "HEARTBEAT"]
        assert hb and hb[0].type == 6
        mav = mavlink2.MAVLink(None, srcSystem=11, srcComponent=1)
        for k in range(20):
            vehicle.sendto(mav.attitude_encode(100 + 40 * k, 0, 0, 0, 0, 0, 0).pack(mav), gcs_addr)
        deadline = time.monotonic() + 3
        while link.packets < 20 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert (11, 1) in link.keys()
    vehicle.close()


def test_datagram_count_never_runs_ahead_of_the_handling() -> None:
    """Whoever waits for ``datagrams`` to reach a count may read the Tracks at once: a datagram is counted
    only after its messages are handled (a count taken at read time raced the snapshot under load)."""
    port = free_udp_port()
    link = LiveLink(f"udpin:127.0.0.1:{port}", start=False)
    seen_while_handling: list[int] = []
    handle = link._handle_safely

    def slow_handle(m, now: float) -> None:
        seen_while_handling.append(link.datagrams)
        time.sleep(0.001)  # a loaded machine: the sender runs ahead, the reader reads batches
        handle(m, now)

    link._handle_safely = slow_handle
    enc = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    packets = [enc.heartbeat_encode(2, 3, 0, 0, 4).pack(enc)]
    packets += [enc.local_position_ned_encode(100 * i, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0).pack(enc) for i in range(300)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    link.start()
    try:
        for buf in packets:
            sock.sendto(buf, ("127.0.0.1", port))
        deadline = time.monotonic() + 10
        while link.datagrams < len(packets) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        link.stop()
        sock.close()
    assert link.datagrams == len(packets) == len(seen_while_handling)
    # one message per datagram: the i-th handled message sees at most i datagrams counted before it
    assert all(n <= i for i, n in enumerate(seen_while_handling)), seen_while_handling[:20]
