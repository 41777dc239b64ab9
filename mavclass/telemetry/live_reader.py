"""The live link's packet reader: whole UDP datagrams or a byte stream -> pymavlink messages.

Why a module of its own: this is where hostile bytes meet the parser, and
where ``listen --forward`` taps the raw bytes (before parsing: packets the
tool rejects are forwarded too).
"""

from __future__ import annotations

import sys
import time
from typing import Any

from mavclass.telemetry.signing import reject_reason


def _bad_reason(msg: Any) -> str:
    text = str(getattr(msg, "reason", "")).lower()
    signing = reject_reason(text)
    if signing is not None:
        return signing
    if "crc" in text:
        return "bad_crc"
    if "prefix" in text or "magic" in text:
        return "bad_prefix"
    if "sign" in text:
        return "bad_signature"
    if "unknown" in text or "invalid msgid" in text:
        return "unknown_message"
    if "incompat_flags" in text:
        return "bad_flags"  # MAVLink 2 incompatibility flags we cannot honour (anything but "signed")
    if "length" in text:
        return "bad_length"
    return "bad_data"


class LinkReader:
    """Mixin of :class:`mavclass.telemetry.live.LiveLink`: read batches of messages off its connection.

    Every chunk read (a datagram, or what one stream read returned) goes to ``self.forwarder``
    first when there is one.
    """

    def _datagrams(self) -> Any:
        """A reader of whole UDP datagrams for mavudp links, else None.

        pymavlink parses UDP as a byte stream, so a garbage datagram that looks
        like the start of a long packet would swallow the next valid ones. A
        MAVLink packet never spans datagrams: each datagram is parsed alone
        (pymavlink's ``parse_buffer``) and a leftover partial packet is counted
        as ``truncated`` and discarded.
        """
        from pymavlink import mavutil

        conn = self._conn
        if not isinstance(conn, mavutil.mavudp):
            return None
        parse = self._parse_datagram
        server = bool(getattr(conn, "udp_server", False))
        port = conn.port
        clients = getattr(conn, "clients", set())
        alive = getattr(conn, "clients_last_alive", {})
        forward = self.forwarder.send if self.forwarder else None

        def read_batch(limit: int) -> list:
            out: list = []
            while len(out) < limit:
                if server:  # what pymavlink's recv() does, keeping the sender's address for replies
                    try:
                        data, addr = port.recvfrom(65535)
                    except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                        break
                    if forward is not None:
                        forward(data)
                    clients.add(addr)
                    alive[addr] = time.time()
                    msgs = parse(data)
                    for m in msgs:
                        m._mavclass_addr = addr
                else:
                    data = conn.recv()
                    if not data:
                        break
                    if forward is not None:
                        forward(data)
                    msgs = parse(data)
                out.extend(msgs)
            return out

        return read_batch

    def _parse_datagram(self, data: bytes) -> list:
        """The messages of one whole datagram (pymavlink's parse_buffer), bad ones as BAD_DATA."""
        self._datagrams_read += 1
        conn = self._conn
        if getattr(conn, "first_byte", False):
            conn.auto_mavlink_version(data)
        mav = conn.mav
        if self.verifier is not None:
            self.verifier.install(mav)  # pymavlink may have replaced the parser
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = sys.modules[type(mav).__module__].HEADER_LEN_V1 + 2
        try:
            msgs = mav.parse_buffer(data)
        except Exception:  # noqa: BLE001 - pymavlink raises many kinds on hostile bytes
            self._bad["parse_error"] += 1
            msgs = None
        else:
            if mav.buf_len() > 0:
                self._bad["truncated"] += 1
        mav.buf = bytearray()
        mav.buf_index = 0
        return msgs or []

    def feed(self, data: bytes, now: float | None = None) -> int:
        """Handle one datagram as if it had arrived on the link; returns the messages it held.

        The same parse and handling as the reader thread (tests, fuzzing,
        benchmarks); use it on a link made with ``start=False``.
        """
        msgs = self._parse_datagram(bytes(data))
        t = time.time() if now is None else now
        with self._lock:
            for m in msgs:
                self._handle_safely(m, t)
            self._count_handled_datagrams()
        return len(msgs)

    def _count_handled_datagrams(self) -> None:
        """Count the datagrams read so far as handled (the caller holds the lock and has handled them):
        ``datagrams`` never runs ahead of the Tracks, so waiting for it waits for the handling too."""
        self.datagrams += self._datagrams_read
        self._datagrams_read = 0

    def _stream_reader(self) -> Any:
        """Batches of messages from a byte-stream link (TCP, serial, file) via pymavlink's recv_msg."""
        conn = self._conn
        if self.forwarder:  # tap the raw bytes pymavlink reads, before it parses them
            raw_recv, forward = conn.recv, self.forwarder.send

            def tapped(n: int | None = None) -> Any:
                data = raw_recv(n)
                if data:
                    forward(bytes(data))
                return data

            conn.recv = tapped
        recv = conn.recv_msg
        verifier = self.verifier

        def read_batch(limit: int) -> list:
            out: list = []
            errors = 0
            while len(out) < limit and errors < limit:
                if verifier is not None:
                    verifier.install(conn.mav)
                try:
                    m = recv()
                except OSError:
                    raise
                except Exception:  # noqa: BLE001 - pymavlink raises many kinds on hostile bytes
                    self._bad["parse_error"] += 1
                    errors += 1
                    continue
                if m is None:
                    break
                out.append(m)
            return out

        return read_batch
