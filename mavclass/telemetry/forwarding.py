"""``listen --forward``: every byte the link receives, passed on unchanged to other MAVLink endpoints.

Why: ``listen`` owns the port vehicles send to, and an operator runs a ground
station (QGroundControl, Mission Planner) at the same time. The reader thread
hands each received chunk (a whole UDP datagram, or the bytes a stream read
returned) to :meth:`Forwarder.send` before parsing it, so packets the tool
rejects or cannot decode (unsigned, unknown, damaged) go on too, and nothing
waits on the classifier. Replies from a UDP or TCP sink (the ground station's
commands and parameter requests) are read back without blocking and sent to
the vehicles by the link.

A sink that fails (refused, unreachable, a serial device gone) never stops
the link: the first failure of each sink is said once through ``warn`` and
the rest are counted.
"""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from mavclass.telemetry.connection import check_connection, stdout_to_stderr

TCP_RETRY_S = 5.0  # seconds between attempts to (re)connect a TCP sink
TCP_CONNECT_TIMEOUT_S = 0.2  # bounded: the attempt runs in the reader thread
MAX_REPLIES = 64  # datagrams read back from one sink per call
FORWARD_SWITCH_INTERVAL_S = 0.001  # the interpreter's thread switch interval while forwarding (``bench forward``)


def _warn_stderr(text: str) -> None:
    print(f"mavclass: {text}", file=sys.stderr, flush=True)


class _Sink:
    """One forward target: ``write`` raw bytes (never raises), ``replies`` what it sent back."""

    def __init__(self, target: str) -> None:
        self.target = target
        self.sent = 0
        self.failed = 0
        self.last_error: str | None = None

    def write(self, data: bytes) -> bool:
        raise NotImplementedError

    def replies(self) -> list[bytes]:
        return []

    def close(self) -> None:
        pass


class UdpSink(_Sink):
    """A UDP destination (``udpout:`` / ``udpbcast:``): one non-blocking socket, replies read back."""

    def __init__(self, target: str, host: str, port: int, broadcast: bool = False) -> None:
        super().__init__(target)
        self.address = (host, port)
        self.broadcast = broadcast
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if broadcast:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
        else:  # connected: only the destination's replies arrive, and a closed port is reported
            self.sock.connect(self.address)

    def write(self, data: bytes) -> bool:
        try:
            if self.broadcast:
                self.sock.sendto(data, self.address)
            else:
                self.sock.send(data)
        except OSError as exc:
            self.failed += 1
            self.last_error = exc.strerror or str(exc)
            return False
        self.sent += 1
        return True

    def replies(self) -> list[bytes]:
        out: list[bytes] = []
        while len(out) < MAX_REPLIES:
            try:
                out.append(self.sock.recv(65535))
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP port unreachable of an earlier write, reported here
                self.failed += 1
                self.last_error = exc.strerror or str(exc)
                break
        return out

    def close(self) -> None:
        self.sock.close()


class TcpSink(_Sink):
    """A TCP server to forward to (``tcp:HOST:PORT``): connected lazily, retried every few seconds."""

    def __init__(self, target: str, host: str, port: int) -> None:
        super().__init__(target)
        self.address = (host, port)
        self.sock: socket.socket | None = None
        self._next_try = 0.0

    def _connect(self) -> bool:
        if self.sock is not None:
            return True
        now = time.monotonic()
        if now < self._next_try:
            return False
        self._next_try = now + TCP_RETRY_S
        try:
            self.sock = socket.create_connection(self.address, timeout=TCP_CONNECT_TIMEOUT_S)
            self.sock.settimeout(0.05)
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:
            self.last_error = exc.strerror or str(exc)
            self.sock = None
            return False
        return True

    def write(self, data: bytes) -> bool:
        if not self._connect():
            self.failed += 1
            return False
        try:
            self.sock.sendall(data)  # type: ignore[union-attr]
        except OSError as exc:
            self.failed += 1
            self.last_error = exc.strerror or str(exc)
            self.close()
            return False
        self.sent += 1
        return True

    def replies(self) -> list[bytes]:
        if self.sock is None:
            return []
        try:
            self.sock.setblocking(False)
            data = self.sock.recv(65535)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError:
            self.close()
            return []
        finally:
            if self.sock is not None:
                self.sock.settimeout(0.05)
        if not data:  # the peer closed: reconnect later
            self.close()
            return []
        return [data]

    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
        self.sock = None


class SerialSink(_Sink):
    """A serial device (``/dev/ttyUSB0[,BAUD]``) through pymavlink; its prints kept off stdout."""

    def __init__(self, target: str) -> None:
        super().__init__(target)
        from pymavlink import mavutil

        device, _, baud = target.partition(",")
        with stdout_to_stderr():
            self.conn = mavutil.mavlink_connection(device, baud=int(baud or 57600))

    def write(self, data: bytes) -> bool:
        try:
            self.conn.write(data)
        except Exception as exc:  # noqa: BLE001 - pyserial raises its own kinds
            self.failed += 1
            self.last_error = str(exc)
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001
            pass


def open_sink(target: str) -> _Sink:
    """The sink for one ``--forward`` string (checked: ConnectionStringError lists the forms)."""
    check_connection(target, forward=True)
    for prefix, broadcast in (("udpout:", False), ("udpbcast:", True)):
        if target.startswith(prefix):
            host, _, port = target[len(prefix):].rpartition(":")
            return UdpSink(target, host, int(port), broadcast)
    if target.startswith("tcp:"):
        host, _, port = target[4:].rpartition(":")
        return TcpSink(target, host, int(port))
    return SerialSink(target)


class Forwarder:
    """Every received chunk to every sink, unchanged; each sink's first failure said once."""

    def __init__(self, targets: Sequence[str] = (), warn: Callable[[str], None] | None = None) -> None:
        self.warn = warn or _warn_stderr
        self.sinks: list[_Sink] = []
        try:
            for t in targets:
                self.sinks.append(open_sink(t))
        except Exception:
            self.close()
            raise
        self.received = 0  # chunks handed to send()
        self._warned: set[int] = set()

    def __bool__(self) -> bool:
        return bool(self.sinks)

    def send(self, data: bytes) -> None:
        """Forward one received chunk (a datagram, or a stream read) to every sink; never raises."""
        self.received += 1
        for i, sink in enumerate(self.sinks):
            if not sink.write(data):
                self._say_once(i, sink)

    def replies(self) -> list[bytes]:
        """What the sinks sent back (ground station commands), to pass to the vehicles."""
        out: list[bytes] = []
        for i, sink in enumerate(self.sinks):
            out.extend(sink.replies())
            if sink.failed:
                self._say_once(i, sink)
        return out

    def _say_once(self, i: int, sink: _Sink) -> None:
        if i not in self._warned and sink.last_error is not None:
            self._warned.add(i)
            self.warn(f"forward to {sink.target} failed: {sink.last_error} (the listener goes on; "
                      "further failures are counted, not shown)")

    def stats(self) -> dict[str, Any]:
        """Chunks received and, per target, chunks sent and failed."""
        return {"received": self.received,
                "sinks": {s.target: {"sent": s.sent, "failed": s.failed, "error": s.last_error} for s in self.sinks}}

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()
