"""Opening a listening session's link, light enough to run before the model and the window builder
are imported (issue 22 item 13): ``listen`` binds its port and says "waiting for telemetry" within a
fraction of a second, so packets sent while the model loads are kept, not lost.

Imports only the telemetry link (numpy, pymavlink); :mod:`mavclass.live.session` re-exports what is here.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class ListenError(RuntimeError):
    """The link could not be opened (bad connection string, port in use, no such device)."""


@dataclass
class ListenConfig:
    """Options of one listening session (``mavclass listen`` and ``mavclass demo``)."""

    connection: str = "udpin:0.0.0.0:14550"
    window: float | None = None
    duration: float | None = None
    refresh: float = 0.5
    json_stdout: bool = False
    out: str | None = None
    record: str | None = None
    replay: str | None = None
    speed: float = 1.0
    table: bool = True
    title: str = "mavclass listen"
    request_streams: bool = True
    signing_key: str | None = None  # MAVLink 2 signing: reject unsigned / wrongly signed packets
    max_vehicles: int | None = None  # cap of the link's vehicle table (None: the link's default)
    forward: tuple[str, ...] = ()  # connections every received packet is passed on to, unchanged
    say: Callable[[str], None] | None = None  # where the "waiting for telemetry" lines go (default: stderr)


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nobody uses right now (bind to port 0 and ask)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def say_stderr(text: str) -> None:
    """The default ``say``: one "mavclass: ..." line on stderr (stdout stays for the table or JSON)."""
    print(f"mavclass: {text}", file=sys.stderr, flush=True)


class WaitingLine:
    """"waiting for telemetry on CONNECTION ..." on stderr (never stdout: ``--json`` keeps it for JSON),
    said at once and again every ``every`` s until the first vehicle heartbeat, which is then named."""

    def __init__(self, link: Any, connection: str, say: Callable[[str], None], every: float = 15.0) -> None:
        self.link, self.connection, self.say, self.every = link, connection, say, every
        self.heard = False
        self._start = time.monotonic()
        self._next = self._start + every
        say(f"waiting for telemetry on {connection} ...")

    def check(self, monitor: Any = None) -> None:
        """Called about once a second by the loop; cheap once the first heartbeat is in."""
        if self.heard:
            return
        declared = [k for k, t in self.link.snapshot(last_seconds=0.0).items()
                    if getattr(t, "mav_type", None) is not None]
        if declared:
            self.heard = True
            self.say(f"heartbeat from system {min(declared)[0]} on {self.connection}")
        elif time.monotonic() >= self._next:
            self._next += self.every
            self.say(f"still waiting for telemetry on {self.connection} ({time.monotonic() - self._start:.0f} s)")


@dataclass
class OpenedLink:
    """A session's open link: the LiveLink, the loopback port a replay sends to, the interpreter's switch
    interval to restore, and the waiting line (None for a replay), said as soon as the port was open."""

    link: Any
    replay_port: int | None
    switch: float
    waiting: WaitingLine | None

    def close(self) -> None:
        """Stop the link (and its forwarder) and restore the switch interval; safe to call twice."""
        sys.setswitchinterval(self.switch)
        self.link.stop()


def open_link(cfg: ListenConfig) -> OpenedLink:
    """Open the session's link (``cfg.connection``, or a loopback port for ``cfg.replay``) with its
    recording, signing, vehicle cap and forwarding; ListenError with the reason when it cannot."""
    from mavclass.telemetry.live import LiveLink

    connection = cfg.connection
    port = None
    if cfg.replay:
        port = free_udp_port()
        connection = f"udpin:127.0.0.1:{port}"
    options: dict[str, Any] = {}
    if cfg.record:
        options["record"] = cfg.record
    if cfg.signing_key:
        options["signing_key"] = cfg.signing_key
    if cfg.max_vehicles:
        options["max_vehicles"] = cfg.max_vehicles
    say = cfg.say or say_stderr
    switch = sys.getswitchinterval()  # restored at the end (a session in a longer-lived process)
    if cfg.forward:
        from mavclass.telemetry.forwarding import FORWARD_SWITCH_INTERVAL_S, Forwarder

        try:
            options["forwarder"] = Forwarder(cfg.forward, warn=say)
        except Exception as exc:  # noqa: BLE001 - a bad string, or a serial device that will not open
            raise ListenError(f"cannot forward: {exc}") from None
        # the reader thread forwards as soon as it holds the GIL: a shorter switch interval bounds how
        # long the classifying loop can keep it (Python's default 5 ms would be the forwarding latency)
        sys.setswitchinterval(min(switch, FORWARD_SWITCH_INTERVAL_S))
    try:
        link = LiveLink(connection, **options)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises many kinds for a bad string / port / device
        sys.setswitchinterval(switch)
        if "forwarder" in options:
            options["forwarder"].close()
        raise ListenError(f"cannot open {cfg.connection!r}: {type(exc).__name__}: {exc}") from None
    waiting = None if cfg.replay else WaitingLine(link, cfg.connection, say)
    return OpenedLink(link, port, switch, waiting)


__all__ = ["ListenConfig", "ListenError", "OpenedLink", "WaitingLine", "free_udp_port", "open_link",
           "say_stderr"]
