"""A second listener on a UDP port already in use is refused, not silently given the traffic
(issue 22 item 3): pymavlink binds with SO_REUSEADDR, and on Linux the newest such socket receives."""

from __future__ import annotations

import socket

import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.telemetry.connection import PortInUseError, ensure_udp_port_free
from mavclass.telemetry.live import LiveLink


def _held_port(reuse: bool) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if reuse:  # as pymavlink (another listen) and many ground stations bind
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    return sock


@pytest.mark.parametrize("reuse", [True, False])
def test_a_held_udp_port_is_refused_with_how_to_share_it(reuse):
    with _held_port(reuse) as held:
        port = held.getsockname()[1]
        for connection in (f"udpin:127.0.0.1:{port}", f"udp:127.0.0.1:{port}", f"udpin:0.0.0.0:{port}"):
            with pytest.raises(PortInUseError, match=f"UDP port {port} is already in use") as info:
                ensure_udp_port_free(connection)
            assert "--forward" in str(info.value) and "--out" in str(info.value)
    ensure_udp_port_free(f"udpin:127.0.0.1:{port}")  # free again: no error


def test_a_second_live_link_on_a_port_is_refused_and_the_first_keeps_it():
    first = LiveLink("udpin:127.0.0.1:0", start=False)
    try:
        port = first._conn.port.getsockname()[1]
        with pytest.raises(PortInUseError):
            LiveLink(f"udpin:127.0.0.1:{port}", start=False)
    finally:
        first.stop()


def test_listen_on_a_port_in_use_exits_with_one_clear_line():
    with _held_port(True) as held:
        port = held.getsockname()[1]
        res = CliRunner().invoke(cli, ["listen", f"udpin:127.0.0.1:{port}", "--duration", "1"])
    assert res.exit_code == 1, res.output
    assert f"UDP port {port} is already in use" in res.output and "--forward" in res.output
    assert "Traceback" not in res.output


def test_a_refused_tcp_link_is_one_clean_error_without_pymavlinks_retry_lines():
    # issue 22 item 17: "[Errno 111] Connection refused sleeping" twice, then the error
    from mavclass.live.session import free_udp_port

    port = free_udp_port()  # nothing listens on this TCP port
    res = CliRunner().invoke(cli, ["listen", f"tcp:127.0.0.1:{port}", "--duration", "1"])
    assert res.exit_code == 1
    assert "sleeping" not in res.output and "Connection refused" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
