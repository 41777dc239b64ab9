"""Connection strings: checked before anything opens, and opened with pymavlink's chatter kept off stdout.

Why: pymavlink turns ``foo:bar`` into a UDP address and fails with ``invalid
literal for int()``, and prints retry messages (``[Errno 111] Connection
refused sleeping``) on stdout, which breaks ``--json`` consumers. Here a bad
string is one line that lists the forms accepted, and whatever pymavlink
prints while opening goes to stderr.
"""

from __future__ import annotations

import contextlib
import errno
import io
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
    if not forward and os.path.isfile(text):
        check_replay_file(text)  # a log file plays as a connection only when it is MAVLink telemetry
        return text
    if not forward and text.lower().endswith(".tlog"):
        raise ConnectionStringError(f"no such file {text!r}; accepted forms: {forms}")
    if os.path.exists(text) and not os.path.isfile(text) and not os.path.isdir(text):
        return text  # a character device outside /dev (a pty, a socat link)
    raise ConnectionStringError(f"unknown connection {text!r}; accepted forms: {forms}")


_KIND_NAMES = {"dataflash": "an ArduPilot DataFlash log", "dataflash-text": "a DataFlash text log",
               "ulog": "a PX4 ULog", "empty": "an empty file"}


def check_replay_file(path: str) -> None:
    """ConnectionStringError unless ``path`` holds MAVLink telemetry (.tlog), the one kind of log that
    plays through the live link (``listen --replay FILE`` or ``listen FILE``); the message says what the
    file is and that ``mavclass label`` reads DataFlash and ULog logs."""
    from mavclass.telemetry.errors import TelemetryFileError
    from mavclass.telemetry.logfile import sniff_log

    try:
        kind = sniff_log(path)
    except TelemetryFileError as exc:
        raise ConnectionStringError(f"{exc}; listen replays .tlog telemetry logs") from None
    if kind != "tlog":
        raise ConnectionStringError(
            f"{path} is {_KIND_NAMES.get(kind, kind)}: listen replays .tlog telemetry logs (MAVLink packets) "
            f"only; label it with: mavclass label {path}")


@contextlib.contextmanager
def stdout_to_stderr(into: Any = None) -> Any:
    """Point file descriptor 1 (and sys.stdout) at stderr for the block: pymavlink prints on stdout.
    ``into``: a text stream that gets Python's prints instead (the caller decides what to say of them)."""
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
        with contextlib.redirect_stdout(into if into is not None else sys.stderr):
            yield
    finally:
        if saved is not None:
            try:
                os.dup2(saved, 1)
            finally:
                os.close(saved)


class PortInUseError(OSError):
    """A UDP port another program has bound: pymavlink would bind it too (SO_REUSEADDR) and take
    its traffic silently, so the tool refuses and says how to share the stream."""


def share_hint(port: int | str = "PORT") -> str:
    """How to share one telemetry stream between programs (one binds the port, it passes it on)."""
    return ("to share one stream, let the program that holds the port pass it on and listen there: "
            f"mavclass listen udpin:0.0.0.0:{port} --forward udpout:127.0.0.1:14551 for a ground station "
            f"on 14551, or mavproxy.py --master=udpin:0.0.0.0:{port} --out=udpout:127.0.0.1:14551 "
            "--out=udpout:127.0.0.1:14552 and mavclass listen udpin:127.0.0.1:14552")


def ensure_udp_port_free(connection: str) -> None:
    """PortInUseError when ``connection`` is a UDP server (``udpin:`` / ``udp:``) whose port is bound.

    Why: on Linux a second socket with SO_REUSEADDR (as pymavlink binds) shares the port and receives
    the datagrams in place of the first: beside a ground station it would take its telemetry. A probe
    bound without SO_REUSEADDR fails on any port in use, whoever holds it.
    """
    body = next((connection[len(p):] for p in ("udpin:", "udp:") if connection.startswith(p)), None)
    if body is None:
        return
    host, sep, port_text = body.rpartition(":")
    if not sep or not port_text.isdigit() or int(port_text) == 0:
        return  # pymavlink says what is wrong with the string
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind((host, int(port_text)))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                refused = PortInUseError(f"UDP port {port_text} is already in use by another program (a "
                                         f"ground station, another listener); {share_hint(port_text)}")
                refused.errno = errno.EADDRINUSE
                raise refused from None
            # another failure (an address not on this machine) is pymavlink's to report


def _pass_on(chatter: io.StringIO, retries_said: bool = True, connection: str = "") -> None:
    """What pymavlink printed while opening, on stderr: its retry lines as one line (when the link then
    opened; before an error they say nothing the error does not), anything else as it was."""
    lines = chatter.getvalue().splitlines()
    retries = [line for line in lines if line.endswith(" sleeping")]
    for line in lines:
        if line not in retries:
            print(line, file=sys.stderr)
    if retries and retries_said:
        n = len(retries)
        print(f"mavclass: {connection}: {retries[0].removesuffix(' sleeping')} at first; connected after "
              f"{n} retr{'y' if n == 1 else 'ies'}", file=sys.stderr, flush=True)


def open_connection(connection: str, source_system: int = 255, source_component: int = 190) -> Any:
    """pymavlink's connection for ``connection``, its prints on stderr; a UDP port another program
    holds is refused (:func:`ensure_udp_port_free`); a UDP port gets a large
    receive buffer to absorb bursts while a consumer copies a snapshot. (The CLI checks the string
    first with :func:`check_connection`; library callers may pass anything pymavlink opens.)"""
    from pymavlink import mavutil

    ensure_udp_port_free(connection)
    chatter = io.StringIO()  # pymavlink's "[Errno 111] Connection refused sleeping", once per retry
    with stdout_to_stderr(into=chatter):
        try:
            conn = mavutil.mavlink_connection(connection, source_system=source_system,
                                              source_component=source_component)
        except OSError:
            _pass_on(chatter, retries_said=False)  # the error says why: no retry lines before it
            raise
        except Exception as exc:  # pymavlink's file readers fail on damaged logs with any kind of error
            from mavclass.telemetry.errors import TelemetryFileError

            _pass_on(chatter, retries_said=False)
            raise TelemetryFileError(f"{connection}: cannot open ({type(exc).__name__}: {exc})") from None
    _pass_on(chatter, connection=connection)
    port = getattr(conn, "port", None)
    if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
        try:
            port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        except OSError:
            pass
    return conn
