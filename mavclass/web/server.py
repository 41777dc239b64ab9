"""The live page's server (``listen --web`` / ``demo --web``): aiohttp in a thread of its own.

Why this shape: the listener's loop must never wait for a browser, so the server runs its own
asyncio loop in a daemon thread and only reads the :class:`~mavclass.web.store.LiveStore`. One
WebSocket per page gets a full frame, then a delta (statuses and new track rows) whenever the store
changes, at most every ``SEND_EVERY_S``; a page that stops reading is dropped after
``SEND_TIMEOUT_S``. Everything is GET: the page is read-only and changes nothing on the link. The
JavaScript (plotly.js) is served from the ``plotly`` Python package, never a CDN.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import threading
from typing import Any

from mavclass.web.page import PLOTLY_JS, STATIC, csp, json_for_script, render
from mavclass.web.store import LiveStore, parse_key

SEND_EVERY_S = 0.25
SEND_TIMEOUT_S = 5.0
MAX_PAGES = 32
DEFAULT_HOST = "127.0.0.1"


class WebError(RuntimeError):
    """The page could not be served (bad address, port in use)."""


def parse_bind(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` (IPv6 as ``[::1]:PORT``) -> (host, port); ValueError says what is wrong."""
    text = str(text).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = DEFAULT_HOST, text
    host = host.strip("[]") or DEFAULT_HOST
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"expected [HOST:]PORT with a port 0-65535, got {text!r}")
    return host, int(port)


def is_loopback(host: str) -> bool:
    """True for addresses only this machine reaches (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _dumps(doc: Any) -> str:
    return json.dumps(doc, allow_nan=False, separators=(",", ":"), default=str)


class WebServer:
    """Serves the live page of one ``store`` on ``host:port`` from a background thread."""

    def __init__(self, store: LiveStore, host: str = DEFAULT_HOST, port: int = 8765,
                 tiles: str | None = None, max_pages: int = MAX_PAGES) -> None:
        self.store, self.host, self.port, self.tiles = store, host, int(port), tiles
        self.max_pages = int(max_pages)
        self.pages: dict[Any, int | None] = {}  # open WebSocket -> store version it has (None: needs a full frame)
        self.frames_sent = 0
        self.errors = 0
        self.last_error = ""
        self.dropped = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner: Any = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._stopping: asyncio.Event | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    # ---- lifecycle (any thread) -------------------------------------------------------------
    def start(self, timeout: float = 15.0) -> WebServer:
        """Bind and serve; raises :class:`WebError` when the address cannot be bound."""
        self._thread = threading.Thread(target=self._run, name="mavclass-web", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise WebError(f"the web server did not start within {timeout:g} s")
        if self._error is not None:
            raise WebError(f"cannot serve on {self.host}:{self.port}: {self._error}") from None
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Close every page and the listening socket (safe to call twice)."""
        loop, stopping = self._loop, self._stopping
        if loop is not None and stopping is not None and loop.is_running():
            loop.call_soon_threadsafe(stopping.set)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 - reported to start()
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        from aiohttp import web

        self._stopping = asyncio.Event()
        @web.middleware
        async def guard(request: Any, handler: Any) -> Any:
            return await self._guard_impl(request, handler)

        app = web.Application(client_max_size=4096, middlewares=[guard])  # nothing is posted: GET only
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/api/frame", self._frame)
        app.router.add_get("/api/vehicle/{sys}/{comp}", self._vehicle)
        app.router.add_get("/vendor/plotly.min.js", self._plotly)
        app.router.add_static("/static/", STATIC, show_index=False, follow_symlinks=False)
        app.on_response_prepare.append(self._headers)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True)
        try:
            await site.start()
        except OSError as exc:
            await self._runner.cleanup()
            raise WebError(exc.strerror or str(exc)) from None
        server = getattr(site, "_server", None)
        if self.port == 0 and server is not None and server.sockets:
            self.port = int(server.sockets[0].getsockname()[1])
        self._ready.set()
        sender = asyncio.ensure_future(self._broadcast())
        await self._stopping.wait()
        sender.cancel()
        for ws in list(self.pages):
            await ws.close()
        await self._runner.cleanup()

    # ---- handlers (the server's loop) -------------------------------------------------------
    async def _guard_impl(self, request: Any, handler: Any) -> Any:
        """A handler's unexpected failure is a counted 500, never a traceback over the live table."""
        from aiohttp import web

        try:
            return await handler(request)
        except web.HTTPException:
            raise
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # noqa: BLE001
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            raise web.HTTPInternalServerError(text="internal error") from None

    async def _headers(self, request: Any, response: Any) -> None:
        response.headers["Content-Security-Policy"] = csp(self.tiles, request.host)
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["Cache-Control"] = "no-store"

    async def _index(self, request: Any) -> Any:
        from aiohttp import web

        meta = dict(self.store.meta, classes=self.store.class_names, tiles=self.tiles)
        html = render("live.html.j2", meta=json_for_script(meta), title=str(meta.get("title") or "mavclass"),
                      tiles=bool(self.tiles))
        return web.Response(text=html, content_type="text/html")

    async def _plotly(self, request: Any) -> Any:
        from aiohttp import web

        return web.FileResponse(PLOTLY_JS, headers={"Content-Type": "application/javascript"})

    async def _frame(self, request: Any) -> Any:
        from aiohttp import web

        return web.Response(text=_dumps(self.store.frame(None)), content_type="application/json")

    async def _vehicle(self, request: Any) -> Any:
        from aiohttp import web

        key = parse_key(f"{request.match_info['sys']}/{request.match_info['comp']}")
        doc = self.store.details(key) if key is not None else None
        if doc is None:
            raise web.HTTPNotFound(text="no such vehicle")
        return web.Response(text=_dumps(doc), content_type="application/json")

    async def _websocket(self, request: Any) -> Any:
        from aiohttp import WSMsgType, web

        if len(self.pages) >= self.max_pages:
            raise web.HTTPServiceUnavailable(text=f"at most {self.max_pages} pages at once")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=1024)
        await ws.prepare(request)
        self.pages[ws] = None
        try:
            async for msg in ws:  # read-only: what a page sends is ignored; this only notices a close
                if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break
        finally:
            self.pages.pop(ws, None)
        return ws

    async def _broadcast(self) -> None:
        """Every SEND_EVERY_S: a full frame to new pages, a delta to pages behind the store."""
        while True:
            await asyncio.sleep(SEND_EVERY_S)
            version = self.store.version
            due = [(ws, have) for ws, have in self.pages.items() if have is None or have < version]
            if not due:
                continue
            texts: dict[int | None, tuple[int, str]] = {}
            for _, have in due:
                if have not in texts:
                    frame = self.store.frame(have)
                    texts[have] = (frame["version"], _dumps(frame))
            results = await asyncio.gather(*(self._send(ws, texts[have][1]) for ws, have in due))
            for (ws, have), ok in zip(due, results, strict=True):
                if ok and ws in self.pages:
                    self.pages[ws] = texts[have][0]
                    self.frames_sent += 1
                elif not ok:
                    self.pages.pop(ws, None)
                    self.dropped += 1

    async def _send(self, ws: Any, text: str) -> bool:
        if ws.closed:
            return False
        try:
            await asyncio.wait_for(ws.send_str(text), SEND_TIMEOUT_S)
            return True
        except Exception:  # noqa: BLE001 - a page gone or too slow: dropped, the others go on
            try:
                await ws.close()
            except Exception:  # noqa: BLE001
                pass
            return False

