"""A live link under attack over loopback: honest vehicles keep complete, correct Tracks (and labels) while a
flood of hostile datagrams arrives on the same port; the link keeps running, counts every drop by reason and
keeps its memory bounded."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.bench.fuzz_bench import HostileTraffic, run_live_fuzz
from mavclass.telemetry.live import LiveLink


@pytest.fixture(scope="module")
def attacked() -> dict:
    # 12 s paper flights (one per class: x_positive quadcopter, descending fixed-wing, x_negative helicopter,
    # all with dynamics to judge) streamed at 4x while 40k hostile datagrams arrive
    return run_live_fuzz(40_000, seconds=12.0, seed=0, window=500, family="paper", classify=True, honest_speed=4.0)


def test_link_survives_and_counts_by_reason(attacked: dict) -> None:
    r = attacked
    assert r["error"] is None
    assert r["lost_in_kernel"] == 0  # the sender waited for the link: every datagram was handled
    assert r["datagrams_handled"] == r["hostile_sent"] + r["honest_sent"]
    drops = r["dropped"]
    for reason in ("bad_crc", "bad_prefix", "truncated", "non_finite", "angle_range", "duplicate"):
        assert drops.get(reason, 0) > 0, (reason, drops)
    assert r["vehicles"] <= 256 and r["evicted"] > 1000  # thousands of ids came, the table stayed bounded
    assert r["rss_growth_mb"] < 50


def test_honest_tracks_complete_and_identical(attacked: dict) -> None:
    assert attacked["intact"] == {(1, 1): True, (2, 1): True, (3, 1): True}


def test_honest_vehicles_labelled_as_without_attack_and_correctly(attacked: dict) -> None:
    labels = attacked["labels"]
    assert set(labels) == {(1, 1), (2, 1), (3, 1)}
    for row in labels.values():
        assert row["attacked"] == row["clean"], labels
        assert row["attacked"] == row["truth"], labels  # with the shipped model on paper flights


def test_flood_of_established_forgers_cannot_evict_a_flying_vehicle() -> None:
    """Forged ids that each send 30 valid samples in a burst only push out each other."""
    link = LiveLink("udpin:127.0.0.1:0", max_vehicles=16, start=False)
    try:
        honest = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        t0 = 1_000_000.0
        for k in range(200):  # 4 s of flight at 50 Hz before the attack
            link.feed(honest.attitude_encode(1000 + 20 * k, 0.1, 0, 0, 0, 0, 0).pack(honest), now=t0 + 0.02 * k)
        now = t0 + 4.0
        for sysid in range(2, 202):
            forger = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
            for k in range(30):
                link.feed(forger.attitude_encode(1000 + 20 * k, 0, 0, 0, 0, 0, 0).pack(forger), now=now)
            now += 0.001
        keys = link.keys()
        assert (1, 1) in keys and len(keys) <= 16 and link.evicted >= 180
        tr = link.track((1, 1))
        assert len(tr.attitude) == 200
    finally:
        link.stop()


def test_garbage_never_raises_and_table_stays_bounded() -> None:
    """Every kind of hostile datagram straight through the link's parse-and-handle path."""
    link = LiveLink("udpin:127.0.0.1:0", max_vehicles=32, start=False)
    try:
        traffic = HostileTraffic(seed=11)
        for kind in HostileTraffic.KINDS:
            for _ in range(300):
                link.feed(traffic.datagram(kind))
        stats = link.stats()
        assert link.datagrams == 300 * len(HostileTraffic.KINDS)
        assert stats["vehicles"] <= 32 and len(link._probation) <= link.probation
        for t in link.snapshot(last_seconds=None).values():
            for s in (t.position, t.attitude):
                assert np.isfinite(s.values).all() and np.isfinite(s.time_ms).all()
    finally:
        link.stop()


def test_a_failing_message_never_stops_the_reader() -> None:
    """Whatever goes wrong with one message (here: a handler bug hit by system id 66), the reader goes on."""
    import socket
    import time

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    original = link._handle

    def buggy(m, now):
        if getattr(m, "_header", None) is not None and m._header.srcSystem == 66:
            raise KeyError("bug")
        return original(m, now)

    link._handle = buggy
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        bad, good = (mavlink2.MAVLink(None, srcSystem=s, srcComponent=1) for s in (66, 67))
        for k in range(50):
            for mav in (bad, good):
                sock.sendto(mav.attitude_encode(100 + 40 * k, 0, 0, 0, 0, 0, 0).pack(mav), ("127.0.0.1", port))
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not (
                link.bad_packets().get("handler_error") == 50 and len(getattr(link.track((67, 1)), "attitude", ())) == 50):
            time.sleep(0.02)
        assert link.running and link.error is None
        assert link.bad_packets().get("handler_error") == 50 and "KeyError" in link.last_handler_error
        assert len(link.track((67, 1)).attitude) == 50
    finally:
        link.stop()
        sock.close()


@pytest.mark.parametrize("attack", ["replayed_old", "forged_future"])
def test_injected_clock_jumps_do_not_split_an_honest_stream(attack: str) -> None:
    """A few replayed old packets (or forged future ones) in a row of one stream must not make a reboot
    that the other stream lacks (that would stop every later window); a real reboot still splits both."""
    from mavclass.bench.fuzz_bench import clean_reception, tracks_identical
    from mavclass.telemetry.windows import build_windows

    honest = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    traffic = HostileTraffic(seed=3, honest_ids=frozenset({1}))
    sent, attacked = [], []
    old = []
    for boot, n in ((600_000, 800), (3_000, 800)):  # 32 s of flight, a real reboot, 32 s more
        for k in range(n):
            ms = boot + 40 * k
            now = 1e6 + len(sent) * 0.02
            for pkt in (honest.local_position_ned_encode(ms, 0.1 * k, 0, -10, 2.5, 0, 0).pack(honest),
                        honest.attitude_encode(ms + 3, 0.1, 0, 0.2, 0, 0, 0.3).pack(honest)):
                sent.append((now, pkt))
                attacked.append((now, pkt))
            old.append(sent[-1][1])
            if k in (300, 600):
                for j in range(6):  # six in a row, well past the one-stray rule
                    if attack == "replayed_old":
                        fake = old[k - 200 + j]
                    else:
                        fake = honest.attitude_encode(ms + 4000 + 40 * j, 0, 0, 0, 0, 0, 0).pack(honest)
                    attacked.append((now, fake))
            if k % 5 == 0:
                attacked.append((now, traffic.datagram()))
    link = LiveLink("udpin:127.0.0.1:0", start=False)
    try:
        for now, pkt in attacked:
            link.feed(pkt, now=now)
        got = link.track((1, 1))
    finally:
        link.stop()
    want = clean_reception(sent)[(1, 1)]
    assert want.segments() == [0, 1]
    assert tracks_identical(got, want), (got.segments(), got.dropped)
    assert got.dropped.get("stray_time", 0) >= 12
    assert len(build_windows(got, 10.0, 25.0)) == len(build_windows(want, 10.0, 25.0)) == 6


def test_bench_fuzz_command_runs_small() -> None:
    """``mavclass bench fuzz`` end to end at a small scale: every part reports, nothing fails."""
    from click.testing import CliRunner

    from mavclass.cli.main import cli

    res = CliRunner().invoke(cli, ["bench", "fuzz", "--packets", "3000", "--logs", "30", "--fill", "3000",
                                   "--signed", "300", "--seconds", "12", "--no-classify"])
    assert res.exit_code == 0, res.output
    out = res.output
    assert "honest Tracks intact                3/3" in out and "crashes (reader error)              0" in out
    assert "crash / traceback    0" in out and "(100.00 %)" in out and "Traceback" not in out


def test_listen_json_labels_honest_vehicles_under_a_flood() -> None:
    """`mavclass listen --json` with an honest fleet and a flood of hostile datagrams on the same port."""
    import json
    import socket
    import threading
    import time

    from click.testing import CliRunner

    from mavclass.bench.live_bench import udp_queue
    from mavclass.cli.main import cli
    from mavclass.live.session import free_udp_port
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    flown = fly_fleet([("quadcopter", 1), ("fixed-wing", 1), ("helicopter", 1)], family="paper", duration=16.0,
                      seed=1)
    truth = {f.vehicle.sysid: f.vehicle.kind for f in flown}
    port = free_udp_port()
    addr = ("127.0.0.1", port)
    stop = threading.Event()
    pool = HostileTraffic(seed=9, honest_ids=frozenset(truth)).pool(20_000)
    flooded = [0]

    def attack() -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        deadline = time.monotonic() + 60
        while udp_queue(port) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        sock2 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        class Sink:
            def write(self, buf: bytes) -> None:
                sock2.sendto(buf, addr)  # the honest packet on its schedule, always
                # the flood holds back while the listener's socket queue is half full (bench fuzz keeps
                # a window in flight the same way): what the listener must survive is the traffic it
                # can read; past that the kernel drops honest and hostile datagrams alike, whatever the
                # listener does (a loaded machine, or the listener still loading its model)
                backlog = udp_queue(port)
                if backlog is not None and backlog[0] > 100_000:
                    return
                for _ in range(20):  # 20 hostile datagrams per honest packet: up to ~1500/s
                    sock.sendto(pool[flooded[0] % len(pool)], addr)
                    flooded[0] += 1

        # 2x real time: ~1500 hostile datagrams/s. At 4x (~3000/s) a loaded machine (or the other
        # test worker) left the reader so far behind that the kernel dropped most honest packets too
        # and no vehicle filled a window: a test of the machine, not of the listener.
        stream_vehicles([f.vehicle for f in flown], Sink(), 2.0, stop)
        sock.close()
        sock2.close()

    th = threading.Thread(target=attack, daemon=True)
    th.start()
    try:
        res = CliRunner().invoke(cli, ["listen", f"udpin:127.0.0.1:{port}", "--json", "--duration", "16",
                                       "--no-request"])
    finally:
        stop.set()
        th.join(10)
    assert res.exit_code == 0, res.output
    lines = [json.loads(ln) for ln in res.output.splitlines() if ln.startswith("{")]
    assert flooded[0] > 5000
    labels = {s: [ln["label"] for ln in lines if ln["system_id"] == s and ln["label"] != "ambiguous"] for s in truth}
    for sysid, kind in truth.items():
        seen = [(ln["label"], ln["reason"][:60]) for ln in lines if ln["system_id"] == sysid]
        right = (kind,) if kind == "fixed-wing" else (kind, "rotorcraft")  # rotorcraft: right at the coarse level
        assert labels[sysid] and labels[sysid][-1] in right, (sysid, kind, labels[sysid], seen[-4:], len(lines), sorted({ln["system_id"] for ln in lines}), lines[-1]["bad_packets"] if lines else None)
    bad = lines[-1]["bad_packets"]
    assert bad.get("bad_crc", 0) > 100 and bad.get("truncated", 0) > 100


def test_stream_requests_go_to_the_vehicle_only_not_every_flooding_peer(stream_requests) -> None:
    """On udpin, pymavlink writes to every address that ever spoke: 200 flooding sockets would each get a
    copy of every command (a reflection amplifier). A request goes to its vehicle's address alone."""
    import socket
    import time

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(2.0)
    peers = []
    for _ in range(200):
        p = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        p.bind(("127.0.0.1", 0))
        p.setblocking(False)
        peers.append(p)
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    try:
        for i, p in enumerate(peers):  # every peer speaks once (a heartbeat of its own id)
            mav = mavlink2.MAVLink(None, srcSystem=1 + i % 250, srcComponent=50 + i // 250)
            p.sendto(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav), ("127.0.0.1", port))
        got = stream_requests(link, vehicle, port)
        time.sleep(0.2)
        leaked = 0
        for p in peers:
            try:
                while True:
                    p.recvfrom(1024)
                    leaked += 1
            except BlockingIOError:
                pass
    finally:
        link.stop()
        vehicle.close()
        for p in peers:
            p.close()
    assert {int(m.param1) for m in got} == {30, 32} and leaked == 0
