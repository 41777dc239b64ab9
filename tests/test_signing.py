"""MAVLink 2 signing: keys, interoperability with pymavlink's own signing, and a signed LiveLink over
loopback that accepts every correctly signed packet and rejects every unsigned, wrong-key and replayed one."""

from __future__ import annotations

import hashlib
import json
import socket
import threading
import time

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.telemetry.live import LiveLink
from mavclass.telemetry.signing import (
    SignatureVerifier,
    enable_signing,
    reject_reason,
    signing_key,
    signing_timestamp,
)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_keys_hex_or_passphrase() -> None:
    raw = bytes(range(32))
    assert signing_key(raw.hex()) == raw
    assert signing_key(raw.hex().upper()) == raw
    assert signing_key(raw) == raw
    assert signing_key("correct horse") == hashlib.sha256(b"correct horse").digest()  # as MAVProxy derives it
    assert signing_key(raw.hex()[:-1]) == hashlib.sha256(raw.hex()[:-1].encode()).digest()  # 63 hex: a passphrase
    with pytest.raises(ValueError):
        signing_key("")


def test_timestamp_is_10us_since_2015() -> None:
    assert signing_timestamp(1420070400.0) == 0
    assert signing_timestamp(1420070401.5) == 150_000
    assert abs(signing_timestamp() - (time.time() - 1420070400) * 1e5) < 1e5


def test_pymavlink_receiver_accepts_our_signed_packets_and_we_accept_its() -> None:
    key = signing_key("interop")
    ours = enable_signing(mavlink2.MAVLink(None, srcSystem=7, srcComponent=1), "interop", link_id=3)
    theirs = mavlink2.MAVLink(None)
    theirs.signing.secret_key = key
    theirs.signing.allow_unsigned_callback = lambda *_: False
    pkt = ours.attitude_encode(1000, 0.1, 0.2, 0.3, 0, 0, 0).pack(ours)
    assert pkt[2] & 0x01 and len(pkt) == 10 + pkt[1] + 2 + 13  # signed flag, signature block
    msgs = theirs.parse_buffer(pkt)
    assert msgs and msgs[0].get_type() == "ATTITUDE" and msgs[0]._signed and msgs[0]._link_id == 3

    sender = mavlink2.MAVLink(None, srcSystem=8, srcComponent=1)  # signed the way pymavlink/MAVProxy do it
    sender.signing.secret_key = key
    sender.signing.link_id = 1
    sender.signing.timestamp = signing_timestamp()
    sender.signing.sign_outgoing = True
    verifier = SignatureVerifier("interop")
    parser = verifier.install(mavlink2.MAVLink(None))
    got = parser.parse_buffer(sender.heartbeat_encode(2, 3, 0, 0, 4).pack(sender))
    assert got and got[0].get_type() == "HEARTBEAT" and verifier.accepted == 1


def test_verifier_reasons_and_poisoning() -> None:
    """A wrong-key packet with a far-future timestamp must not make the honest stream look replayed."""
    verifier = SignatureVerifier("k1")
    parser = verifier.install(mavlink2.MAVLink(None))
    parser.robust_parsing = True  # rejected packets come back as BAD_DATA, as on a LiveLink
    honest = enable_signing(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), "k1")
    forger = enable_signing(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), "k2",
                            timestamp=signing_timestamp() + 10**12)
    first = honest.attitude_encode(10, 0, 0, 0, 0, 0, 0).pack(honest)
    kinds = [m.get_type() for m in parser.parse_buffer(first)]
    forged = parser.parse_buffer(forger.attitude_encode(20, 0, 0, 0, 0, 0, 0).pack(forger))
    assert forged[0].get_type() == "BAD_DATA" and reject_reason(forged[0].reason) == "bad_signature"
    kinds += [m.get_type() for m in parser.parse_buffer(honest.attitude_encode(30, 0, 0, 0, 0, 0, 0).pack(honest))]
    assert kinds == ["ATTITUDE", "ATTITUDE"]
    replay = parser.parse_buffer(first)
    assert reject_reason(replay[0].reason) == "replay"
    old = enable_signing(mavlink2.MAVLink(None, srcSystem=2, srcComponent=1), "k1",
                         timestamp=signing_timestamp() - 100 * 100_000)  # a new stream 100 s in the past
    stale = parser.parse_buffer(old.attitude_encode(30, 0, 0, 0, 0, 0, 0).pack(old))
    assert reject_reason(stale[0].reason) == "stale_timestamp"
    assert verifier.counts() == {"accepted": 2, "bad_signature": 1, "replay": 1, "stale_timestamp": 1}
    assert len(verifier.streams) == 1  # forged streams never enter the table


def test_verifier_stream_table_is_bounded() -> None:
    verifier = SignatureVerifier("k", max_streams=16)
    parser = verifier.install(mavlink2.MAVLink(None))
    parser.robust_parsing = True
    for sysid in range(1, 101):
        mav = enable_signing(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1), "k")
        parser.parse_buffer(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav))
    assert verifier.accepted == 100 and len(verifier.streams) == 16


def test_signed_link_over_loopback_accepts_signed_rejects_the_rest() -> None:
    port = free_udp_port()
    addr = ("127.0.0.1", port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = 300
    link = LiveLink(f"udpin:127.0.0.1:{port}", signing_key="fly safe")
    try:
        honest = enable_signing(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), "fly safe")
        honest2 = enable_signing(mavlink2.MAVLink(None, srcSystem=2, srcComponent=1),
                                 signing_key("fly safe").hex(), link_id=1)  # same key given as hex
        wrong = enable_signing(mavlink2.MAVLink(None, srcSystem=3, srcComponent=1), "fly unsafe")
        spoof = enable_signing(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), "guess")  # honest's id
        unsigned = mavlink2.MAVLink(None, srcSystem=4, srcComponent=1)
        v1 = mavlink1.MAVLink(None, srcSystem=5, srcComponent=1)
        captured: list[bytes] = []
        for k in range(n):
            ms = 1000 + 40 * k
            for mav in (honest, honest2, wrong, spoof, unsigned, v1):
                pkt = mav.attitude_encode(ms, 0.1, 0, 0, 0, 0, 0).pack(mav)
                sock.sendto(pkt, addr)
                if mav is honest and k % 6 == 0:
                    captured.append(pkt)
            if k % 20 == 0:
                time.sleep(0.002)
        for pkt in captured:  # an eavesdropper replays what it heard
            sock.sendto(pkt, addr)
        expected = 6 * n + len(captured)
        deadline = time.monotonic() + 5
        while link.packets < expected and time.monotonic() < deadline:
            time.sleep(0.02)
        snap = link.snapshot(last_seconds=None)
        bad = link.bad_packets()
        stats = link.stats()
    finally:
        link.stop()
        sock.close()
    assert link.packets == expected
    assert sorted(snap) == [(1, 1), (2, 1)]  # only key holders make Tracks
    assert len(snap[(1, 1)].attitude) == n and len(snap[(2, 1)].attitude) == n  # 100% of signed ones
    assert bad.get("bad_signature") == 2 * n  # 100% of wrong-key ones (incl. a forger using id 1)
    assert bad.get("unsigned") == 2 * n  # MAVLink 2 unsigned and MAVLink 1 (cannot be signed)
    assert bad.get("replay") == len(captured)
    assert stats["signed_accepted"] == 2 * n and stats["error"] is None


def test_packet_signer_keeps_the_message_and_signs_it() -> None:
    from mavclass.telemetry.signing import PacketSigner

    plain = mavlink2.MAVLink(None, srcSystem=12, srcComponent=1)
    plain.seq = 77
    pkt = plain.local_position_ned_encode(4321, 1.5, -2.25, -10.0, 3.0, 0.5, -0.125).pack(plain)
    signed = PacketSigner("k").sign(pkt)
    assert signed[2] & 0x01 and signed[:2] == pkt[:2] and signed[3:10] == pkt[3:10]  # same header otherwise
    verifier = SignatureVerifier("k")
    parser = verifier.install(mavlink2.MAVLink(None))
    (m,) = parser.parse_buffer(signed)
    assert m.get_type() == "LOCAL_POSITION_NED" and m._signed and m._header.seq == 77
    assert (m.time_boot_ms, m.x, m.y, m.z, m.vx, m.vy, m.vz) == (4321, 1.5, -2.25, -10.0, 3.0, 0.5, -0.125)
    v1 = mavlink1.MAVLink(None, srcSystem=3, srcComponent=1)
    old = v1.heartbeat_encode(2, 3, 0, 0, 4).pack(v1)
    assert PacketSigner("k").sign(old) == old  # MAVLink 1 cannot be signed
    assert PacketSigner("k").sign(b"\xfd\x01garbage") == b"\xfd\x01garbage"


def test_signed_simulated_fleet_among_forgers_over_loopback() -> None:
    """The simulator's fleet signed on the way out; a forger re-sends its packets unsigned and with another
    key and replays signed ones: the listener keeps exactly the honest Tracks and counts every forgery."""
    from mavclass.bench.fuzz_bench import clean_reception, tracks_identical
    from mavclass.telemetry.signing import PacketSigner, SigningSink
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    flown = fly_fleet([("quadcopter", 1), ("helicopter", 1)], family="paper", duration=6.0, seed=2)
    port = free_udp_port()
    addr = ("127.0.0.1", port)
    honest_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    wrong = PacketSigner("not the key")
    sent: list[tuple[float, bytes]] = []
    forged = {"unsigned": 0, "bad_signature": 0, "replay": 0}

    class Wire:
        def write(self, buf: bytes) -> None:
            honest_sock.sendto(buf, addr)
            sent.append((time.time(), buf))
            forger_sock.sendto(plain[-1], addr)  # the unsigned original
            forger_sock.sendto(wrong.sign(plain[-1]), addr)
            forged["unsigned"] += 1
            forged["bad_signature"] += 1
            if len(sent) % 5 == 0:
                forger_sock.sendto(sent[-3][1], addr)  # a replay of a signed packet
                forged["replay"] += 1

    plain: list[bytes] = []
    wire = SigningSink(Wire(), "fleet key")

    class Tap:
        def write(self, buf: bytes) -> None:
            plain.append(buf)
            wire.write(buf)

    link = LiveLink(f"udpin:127.0.0.1:{port}", signing_key="fleet key")
    try:
        stream_vehicles([f.vehicle for f in flown], Tap(), speed=6.0)
        expected = len(sent) + sum(forged.values())
        deadline = time.monotonic() + 5
        while link.datagrams < expected and time.monotonic() < deadline:
            time.sleep(0.02)
        snap = link.snapshot(last_seconds=None)
        bad = link.bad_packets()
    finally:
        link.stop()
        honest_sock.close()
        forger_sock.close()
    assert link.datagrams == expected
    clean = clean_reception(sent)
    assert sorted(snap) == sorted(clean) == [(1, 1), (2, 1)]
    assert all(tracks_identical(snap[k], clean[k]) for k in clean)
    for reason, n in forged.items():
        assert bad.get(reason) == n, (reason, bad, forged)


def test_listen_with_signing_key_lists_only_signed_vehicles() -> None:
    from click.testing import CliRunner

    from mavclass.bench.live_bench import udp_queue
    from mavclass.cli.main import cli
    from mavclass.live.session import free_udp_port
    from mavclass.telemetry.signing import SigningSink
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    flown = fly_fleet([("quadcopter", 1), ("fixed-wing", 1)], family="paper", duration=14.0, seed=1)
    port = free_udp_port()
    addr = ("127.0.0.1", port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stop = threading.Event()

    class Wire:
        def write(self, buf: bytes) -> None:
            sock.sendto(buf, addr)

    forger = mavlink2.MAVLink(None, srcSystem=9, srcComponent=1)

    class Tap:
        def __init__(self) -> None:
            self.signed = SigningSink(Wire(), "demo key")
            self.k = 0

        def write(self, buf: bytes) -> None:
            self.signed.write(buf)
            self.k += 1
            sock.sendto(buf, addr)  # the same packet unsigned (a spoofer repeating it)
            sock.sendto(forger.attitude_encode(100 + 40 * self.k, 0, 0, 0, 0, 0, 0).pack(forger), addr)

    def fly() -> None:
        deadline = time.monotonic() + 30
        while udp_queue(port) is None and time.monotonic() < deadline:  # until the listener has bound it
            time.sleep(0.05)
        stream_vehicles([f.vehicle for f in flown], Tap(), 4.0, stop)

    th = threading.Thread(target=fly, daemon=True)
    th.start()
    try:
        res = CliRunner().invoke(cli, ["listen", f"udpin:127.0.0.1:{port}", "--json", "--duration", "8",
                                       "--signing-key", "demo key", "--no-request"])
    finally:
        stop.set()
        th.join(5)
        sock.close()
    assert res.exit_code == 0, res.output
    lines = [json.loads(ln) for ln in res.output.splitlines() if ln.startswith("{")]
    assert lines and {ln["system_id"] for ln in lines} == {1, 2}
    bad = lines[-1]["bad_packets"]
    assert bad.get("unsigned", 0) > 100


def test_empty_key_is_refused_before_the_port_is_bound() -> None:
    port = free_udp_port()
    with pytest.raises(ValueError):
        LiveLink(f"udpin:127.0.0.1:{port}", signing_key="")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # still free


def test_sim_signing_key_signs_every_packet_and_the_recording(tmp_path) -> None:
    from click.testing import CliRunner

    from mavclass.cli.main import cli
    from mavclass.telemetry.tlog import read_tlog

    port = free_udp_port()
    rec = tmp_path / "signed.tlog"
    link = LiveLink(f"udpin:127.0.0.1:{port}", signing_key="sim key")
    try:
        res = CliRunner().invoke(cli, ["sim", "--to", f"udpout:127.0.0.1:{port}", "--duration", "4", "--speed", "8",
                                       "--family", "paper", "--signing-key", "sim key", "--record", str(rec)])
        assert res.exit_code == 0, res.output
        deadline = time.monotonic() + 5
        while link.wait_for(count=3, samples=90, timeout=0.1) is False and time.monotonic() < deadline:
            pass
        keys, bad = sorted(link.keys()), link.bad_packets()
    finally:
        link.stop()
    assert keys == [(1, 1), (2, 1), (3, 1)]
    assert not any(bad.get(r) for r in ("unsigned", "bad_signature", "replay", "stale_timestamp")), bad
    data = rec.read_bytes()
    assert data[8] == 0xFD and data[10] & 0x01  # the first record's packet is MAVLink 2, signed
    assert len(read_tlog(rec)) == 3
    res = CliRunner().invoke(cli, ["sim", "--to", f"udpout:127.0.0.1:{port}", "--duration", "1",
                                   "--signing-key", ""])
    assert res.exit_code != 0 and "signing-key" in res.output
