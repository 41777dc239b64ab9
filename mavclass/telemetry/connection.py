"""Connection strings: checked before anything opens, and opened with pymavlink's chatter kept off stdout.

Why: pymavlink turns ``foo:bar`` into a UDP address and fails with ``invalid
literal for int()``, and prints retry messages (``[Errno 111] Connection
refused sleeping``) on stdout, which breaks ``--json`` consumers. Here a bad
string is one line that lists the forms accepted, and whatever pymavlink
prints while opening goes to stderr.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import sys
from typing import Any

ACCEPTED_FORMS = ("udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, "
                  "a serial device (/dev/ttyUSB0[,BAUD] or COM3[,BAUD]) or a .tlog file")
FORWARD_FORMS = "udpout:HOST:PORT, tcp:HOST:PORT or a serial device (/dev/ttyUSB0[,BAUD])"
_NETWORK = ("udpin:", "udpout:", "udpbcast:", "udp:", "tcp:", "tcpin:")
_SERIAL = re.compile(r"^(/dev/\S+|COM\d+)(,\d+)?$", re.IGNORECASE)


class ConnectionStringError(ValueError):
    """A connection string that names no connection pymavlink can open (the message lists the forms)."""


def _host_port(body: str, text: str, forms: str) -> tuple[str, int]:
    host, sep, port = body.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ConnectionStringError(f"bad connection {text!r}: expected HOST:PORT with a port 0-65535 "
                                    f"after the prefix; accepted forms: {forms}")
    return host, int(port)


def check_connection(text: str, forward: bool = False) -> str:
    """``text`` unchanged if it is a connection string the tool accepts, else ConnectionStringError.

    ``forward``: a ``--forward`` target (where packets go: no udpin/tcpin server, no log file).
    """
    forms = FORWARD_FORMS if forward else ACCEPTED_FORMS
    text = str(text).strip()
    if not text:
        raise ConnectionStringError(f"empty connection; accepted forms: {forms}")
    for prefix in _NETWORK:
        if text.startswith(prefix):
            if forward and prefix not in ("udpout:", "udpbcast:", "tcp:"):
                raise ConnectionStringError(f"cannot forward to {text!r} ({prefix} receives); accepted forms: {forms}")
            _host_port(text[len(prefix):], text, forms)
            return text
    serial = _SERIAL.match(text)
    if serial:
        device = serial.group(1)
        if device.startswith("/dev/") and not os.path.exists(device):
            raise ConnectionStringError(f"no such serial device {device!r}; accepted forms: {forms}")
        return text
    if not forward and text.lower().endswith(".tlog"):
        if not os.path.isfile(text):
            raise ConnectionStringError(f"no such file {text!r}; accepted forms: {forms}")
        return text
    if os.path.exists(text) and not os.path.isfile(text) and not os.path.isdir(text):
        return text  # a character device outside /dev (a pty, a socat link)
    raise ConnectionStringError(f"unknown connection {text!r}; accepted forms: {forms}")


@contextlib.contextmanager
def stdout_to_stderr() -> Any:
    """Point file descriptor 1 (and sys.stdout) at stderr for the block: pymavlink prints on stdout."""
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        pass
    try:
        saved = os.dup(1)
    except OSError:
        saved = None
    if saved is not None:
        try:
            os.dup2(2, 1)
        except OSError:
            os.close(saved)
            saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            try:
                os.dup2(saved, 1)
            finally:
                os.close(saved)


def open_connection(connection: str, source_system: int = 255, source_component: int = 190) -> Any:
    """pymavlink's connection for ``connection``, its prints on stderr; a UDP port gets a large
    receive buffer to absorb bursts while a consumer copies a snapshot. (The CLI checks the string
    first with :func:`check_connection`; library callers may pass anything pymavlink opens.)"""
    from pymavlink import mavutil

    with stdout_to_stderr():
        try:
            conn = mavutil.mavlink_connection(connection, source_system=source_system,
                                              source_component=source_component)
        except OSError:
            raise
        except Exception as exc:  # pymavlink's file readers fail on damaged logs with any kind of error
            from mavclass.telemetry.errors import TelemetryFileError

            raise TelemetryFileError(f"{connection}: cannot open ({type(exc).__name__}: {exc})") from None
    port = getattr(conn, "port", None)
    if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
        try:
            port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        except OSError:
            pass
    return conn
