"""``--web``: the live page put together (store, publisher, server), for ``listen`` and ``demo``.

The session (:func:`mavclass.live.session.run_listen`) calls :meth:`LiveView.on_status` for each
fresh verdict and :meth:`LiveView.publish` every :attr:`LiveView.tick` seconds from its loop; the
server runs in its own thread (:mod:`mavclass.web.server`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from mavclass.live.status import VehicleStatus
from mavclass.web.publish import LivePublisher
from mavclass.web.server import WebServer, is_loopback, parse_bind
from mavclass.web.store import LiveStore


class LiveView:
    """The live page of one session: created (and bound) before the loop, closed after it."""

    def __init__(self, bind: str, class_names: Sequence[str], title: str = "mavclass", window: float | None = None,
                 tiles: str | None = None, connection: str = "",
                 say: Callable[[str], None] | None = None) -> None:
        host, port = parse_bind(bind)
        meta = {"title": title, "window": window, "connection": connection}
        self.store = LiveStore(class_names, meta)
        self.publisher = LivePublisher(self.store)
        self.tick = self.publisher.tick
        self.server = WebServer(self.store, host, port, tiles=tiles)
        self.server.start()
        if say is not None:
            if not is_loopback(host):
                say(f"warning: the live page on {host} can be reached from other machines; it shows every "
                    "vehicle's position without asking who looks (bind 127.0.0.1 to keep it local)")
            say(f"live page on {self.server.url}")

    @property
    def url(self) -> str:
        return self.server.url

    def on_status(self, st: VehicleStatus) -> None:
        self.publisher.on_status(st)

    def publish(self, monitor: Any) -> None:
        self.publisher.publish(monitor)

    def close(self) -> None:
        self.server.stop()
