"""Shared test helpers (fixtures only; no test collection changes)."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2


def _stream_requests(link, vehicle: socket.socket, port: int, sysid: int = 7) -> list:
    """A vehicle socket says HEARTBEAT as ``sysid``; the link asks it for its streams; the two
    COMMAND_LONGs it receives are returned (the caller set ``vehicle``'s timeout)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    vehicle.sendto(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav), ("127.0.0.1", port))
    deadline = time.monotonic() + 3
    while (sysid, 1) not in link.keys() and time.monotonic() < deadline:
        time.sleep(0.02)
    link.request_message_interval(sysid, 1, 25.0)
    parser = mavlink2.MAVLink(None)
    got: list = []
    while len(got) < 2:
        data, _ = vehicle.recvfrom(1024)
        got += [m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_LONG"]
    return got


@pytest.fixture
def stream_requests():
    """:func:`_stream_requests` as a fixture, for the live-link tests."""
    return _stream_requests


@pytest.fixture(autouse=True)
def _no_inherited_terminal_size(monkeypatch):
    """pytest-xdist runs its workers with COLUMNS=80 in the environment, which the label and live tables
    obey; every test starts without it (as in a pipe), and tests about widths set it themselves."""
    monkeypatch.delenv("COLUMNS", raising=False)
    monkeypatch.delenv("LINES", raising=False)
