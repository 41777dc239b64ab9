"""MAVProxy (from PyPI) routes the simulator's stream and records a ``.tlog``; it holds what we sent.

The stream goes simulator -> MAVProxy (``--master=udpin``) -> a loopback
listener (``--out=udpout``), MAVProxy logging everything from the master to
``--logfile``. That log must give back the same vehicles and samples as our own
recording of what was sent: compared message by message with pymavlink, and
Track by Track with ``mavclass.telemetry.tlog.read_tlog``.
"""

from __future__ import annotations

import importlib.util
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict

import numpy as np
import pytest
from pymavlink import mavutil

from sim.mavlink.fleet import fly_fleet, parse_vehicles
from sim.mavlink.streamer import stream_vehicles

pytestmark = [
    pytest.mark.timeout(90),
    pytest.mark.skipif(importlib.util.find_spec("MAVProxy") is None, reason="MAVProxy is not installed"),
]

FIELDS = {
    "LOCAL_POSITION_NED": ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "HEARTBEAT": ("type", "autopilot", "base_mode", "custom_mode", "system_status"),
}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_bound(port: int) -> bool:
    """True once another process holds the UDP port (our bind, without SO_REUSEADDR, then fails)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def vehicle_messages(path, sysids: set[int]) -> dict[tuple[int, str], list[tuple]]:
    """(sysid, type) -> field tuples of our vehicles' messages, in file order."""
    out: dict[tuple[int, str], list[tuple]] = defaultdict(list)
    conn = mavutil.mavlink_connection(str(path))
    while (m := conn.recv_match(type=list(FIELDS))) is not None:
        if m.get_srcSystem() in sysids:
            out[(m.get_srcSystem(), m.get_type())].append(tuple(getattr(m, f) for f in FIELDS[m.get_type()]))
    conn.close()
    return out


def wait_until_stable(path, deadline: float, quiet: float = 1.0) -> None:
    """Return once `path` has not grown for `quiet` seconds (or at the deadline)."""
    size, since = -1, time.monotonic()
    while time.monotonic() < deadline:
        now = path.stat().st_size if path.exists() else -1
        if now != size:
            size, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return
        time.sleep(0.1)


def ours_forwarded(packets: list[bytes], sysids: set[int]) -> list[bytes]:
    """Our vehicles' MAVLink 2 packets among what arrived at MAVProxy's --out (it adds its own heartbeats)."""
    return [p for p in list(packets) if p[:1] == b"\xfd" and len(p) > 5 and p[5] in sysids]


def test_mavproxy_routes_and_logs_the_stream(tmp_path) -> None:
    fleet = fly_fleet(parse_vehicles("quadcopter:1,fixed-wing:1,helicopter:1"), family="paper",
                      duration=6.0, declare="spoof", seed=21)
    vehicles = [f.vehicle for f in fleet]
    sysids = {v.sysid for v in vehicles}
    master, out = free_udp_port(), free_udp_port()
    mp_log = tmp_path / "mavproxy.tlog"
    ours = tmp_path / "sent.tlog"
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    listener.bind(("127.0.0.1", out))
    listener.settimeout(0.5)
    forwarded: list[bytes] = []
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            try:
                forwarded.append(listener.recv(65535))
            except TimeoutError:
                pass

    rx = threading.Thread(target=listen)
    rx.start()
    cmd = [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{master}",
           f"--out=udpout:127.0.0.1:{out}", f"--logfile={mp_log}", f"--state-basedir={tmp_path}",
           "--daemon", "--non-interactive", "--nowait", "--default-modules=",
           "--cmd=set flushlogs True"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while not port_is_bound(master):
            if proc.poll() is not None:
                pytest.fail(f"MAVProxy exited early: {proc.stdout.read().decode(errors='replace')[-2000:]}")
            assert time.monotonic() < deadline, "MAVProxy never bound its master port"
            time.sleep(0.1)
        # 2x real time (~150 packets/s): MAVProxy is one Python process reading its master socket;
        # at 5x on a loaded machine its socket buffer overflowed and packets were lost before it
        stats = stream_vehicles(vehicles, f"udpout:127.0.0.1:{master}", speed=2.0, record=ours)
        sent = vehicle_messages(ours, sysids)
        n_sent = sum(len(v) for v in sent.values())
        assert n_sent == stats.packets
        # everything went through MAVProxy once it has all been forwarded to --out
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and len(ours_forwarded(forwarded, sysids)) < n_sent:
            time.sleep(0.1)
        # MAVProxy logs from a queue in its own thread, after forwarding; with flushlogs set the
        # file grows as the queue drains: stop it only once the log has stopped growing.
        wait_until_stable(mp_log, deadline=time.monotonic() + 15)
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        done.set()
        rx.join(5)
        listener.close()
    log_text = proc.stdout.read().decode(errors="replace")
    assert len(ours_forwarded(forwarded, sysids)) == n_sent, "MAVProxy forwarded every packet to --out"
    # MAVProxy buffers its log and flushes it on exit: read it once the process is gone
    assert mp_log.exists(), log_text[-2000:]
    got = vehicle_messages(mp_log, sysids)

    assert set(got) == set(sent), "the same vehicles and message types"
    for key, msgs in sent.items():
        assert got[key] == msgs, f"{key}: MAVProxy's log differs from what was sent"

    try:
        from mavclass.telemetry.tlog import read_tlog
    except ImportError:
        pytest.skip("mavclass.telemetry.tlog.read_tlog is not available yet (pymavlink comparison passed)")
    ours_tracks = read_tlog(ours)
    mp_tracks = read_tlog(mp_log)
    mp_ours = {k: v for k, v in mp_tracks.items() if k[0] in sysids}
    assert set(mp_ours) == set(ours_tracks) == {(s, 1) for s in sysids}
    for key, tr in ours_tracks.items():
        other = mp_ours[key]
        assert len(tr.position) == len(sent[(key[0], "LOCAL_POSITION_NED")])
        for a, b in ((tr.position, other.position), (tr.attitude, other.attitude)):
            np.testing.assert_array_equal(a.time_ms, b.time_ms)
            np.testing.assert_array_equal(a.values, b.values)
        assert tr.mav_type == other.mav_type == vehicles[key[0] - 1].declared_type
