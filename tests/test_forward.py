"""``listen --forward``: every datagram the link receives reaches a second pymavlink endpoint unchanged
(signed, unknown and damaged ones too); a failing sink is said once and never stops the link."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from mavclass.live.session import free_udp_port
from mavclass.telemetry.connection import ConnectionStringError, check_connection
from mavclass.telemetry.forwarding import Forwarder
from mavclass.telemetry.live import LiveLink


def _packets() -> list[bytes]:
    """A mix a listener meets: heartbeats and data of two vehicles, a signed packet, garbage, an unknown id."""
    out = []
    for sysid, mav_type in ((1, 2), (2, 1)):
        enc = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        out.append(enc.heartbeat_encode(mav_type, 3, 0, 0, 4).pack(enc))
        for k in range(20):
            out.append(enc.attitude_encode(1000 + 40 * k, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0).pack(enc))
            out.append(enc.local_position_ned_encode(1000 + 40 * k, k * 0.1, 0.0, -5.0, 2.5, 0, 0).pack(enc))
    signer = mavlink2.MAVLink(None, srcSystem=3, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.link_id = 1
    signer.signing.timestamp = 1
    out.append(signer.heartbeat_encode(2, 3, 0, 0, 4).pack(signer))
    out.append(b"\xfd\x09garbage that is no MAVLink")
    out.append(bytes([0xFD, 0, 0, 0, 0, 1, 1, 0xAA, 0xBB, 0xCC, 0x12, 0x34]))  # unknown message id, bad CRC
    return out


def _receive(endpoint, count: int, timeout: float = 5.0) -> list[bytes]:
    got: list[bytes] = []
    end = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < end:
        data = endpoint.recv()
        if data:
            got.append(bytes(data))
        else:
            time.sleep(0.002)
    return got


def test_every_datagram_reaches_a_pymavlink_endpoint_unchanged_and_replies_come_back():
    out_port, in_port = free_udp_port(), free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}")  # the ground station beside us
    link = LiveLink(f"udpin:127.0.0.1:{in_port}", forwarder=Forwarder([f"udpout:127.0.0.1:{out_port}"]))
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(3.0)
    try:
        sent = _packets()
        for p in sent:
            vehicle.sendto(p, ("127.0.0.1", in_port))
            time.sleep(0.0005)
        got = _receive(gcs, len(sent))
        assert got == sent  # same count, same bytes, same order
        deadline = time.monotonic() + 5  # forwarded at read time; counted once handled (a barrier)
        while link.datagrams < len(sent) and time.monotonic() < deadline:
            time.sleep(0.01)
        stats = link.stats()["forward"]
        assert stats["received"] == len(sent) == link.datagrams
        assert stats["sinks"][f"udpout:127.0.0.1:{out_port}"]["sent"] == len(sent)
        assert link.wait_for(2, 20, timeout=3.0)  # and the link classified from them as usual
        assert link.bad_packets().get("bad_crc", 0) + link.bad_packets().get("unknown_message", 0) >= 1
        # the ground station's answer goes back to the vehicle through the listener
        enc = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        reply = enc.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc)
        gcs.write(reply)
        data, _ = vehicle.recvfrom(65535)
        while data != reply:  # our own GCS heartbeats may come first
            data, _ = vehicle.recvfrom(65535)
        assert data == reply
    finally:
        link.stop()
        gcs.close()
        vehicle.close()


def test_a_failing_sink_is_said_once_and_never_stops_the_link():
    closed_tcp = free_udp_port()  # nothing listens on this TCP port either
    in_port, out_port = free_udp_port(), free_udp_port()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{out_port}")
    said: list[str] = []
    fwd = Forwarder([f"tcp:127.0.0.1:{closed_tcp}", "udpout:127.0.0.1:9", f"udpout:127.0.0.1:{out_port}"],
                    warn=said.append)
    link = LiveLink(f"udpin:127.0.0.1:{in_port}", forwarder=fwd)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sent = _packets()
        for p in sent:
            sock.sendto(p, ("127.0.0.1", in_port))
            time.sleep(0.0005)
        got = _receive(gcs, len(sent))
        assert got == sent  # the healthy sink gets everything
        assert link.running and link.wait_for(2, 20, timeout=3.0)
        sinks = link.stats()["forward"]["sinks"]
        assert sinks[f"tcp:127.0.0.1:{closed_tcp}"]["failed"] == len(sent)
        assert sinks["udpout:127.0.0.1:9"]["failed"] >= 1  # the port-unreachable answers
        assert len(said) == 2 and all("forward to" in s for s in said), said
        assert any(f"tcp:127.0.0.1:{closed_tcp}" in s for s in said)
    finally:
        link.stop()
        gcs.close()
        sock.close()


@pytest.mark.parametrize("text", ["foo:bar", "udpin:127.0.0.1:5", "tcpin:0.0.0.0:5760", "udpout:host:notaport",
                                  "/nope/forward.tlog"])
def test_forward_targets_that_receive_or_do_not_parse_are_refused(text):
    with pytest.raises(ConnectionStringError, match="accepted forms"):
        check_connection(text, forward=True)
