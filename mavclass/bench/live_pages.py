"""``mavclass bench live --pages N``: the label latency of the live loop without and with the web
page (``listen --web``) and N pages open on it, in one run on one fleet.

The fleet is sent from its own process, as in ``bench live``; the pages are WebSocket clients in
another process (as browsers would be), each decoding every frame and fetching the selected
vehicle's details once a second as the page does. Phase 1 runs the loop alone, phase 2 the same
loop with the view publishing (:class:`mavclass.web.view.LiveView`) and the pages reading.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from typing import Any

import click
import numpy as np


def _pages(url: str, n: int, seconds: float, out: Any) -> None:
    """Child process: ``n`` pages on ``url`` for ``seconds``; puts (frames, bytes, detail fetches, errors)."""
    import asyncio
    import json

    import aiohttp

    async def page(session: Any, stats: list[int]) -> None:
        try:
            async with session.ws_connect(url.replace("http", "ws") + "ws") as ws:
                end = time.monotonic() + seconds
                next_detail = time.monotonic()
                while time.monotonic() < end:
                    try:
                        msg = await ws.receive(timeout=0.5)
                    except asyncio.TimeoutError:
                        msg = None
                    if msg is not None and msg.type == aiohttp.WSMsgType.TEXT:
                        json.loads(msg.data)
                        stats[0] += 1
                        stats[1] += len(msg.data)
                    elif msg is not None and msg.type in (aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.ERROR):
                        break
                    if time.monotonic() >= next_detail:
                        next_detail += 1.0
                        async with session.get(url + "api/vehicle/1/1") as r:
                            await r.read()
                            stats[2] += 1
        except Exception:  # noqa: BLE001 - counted
            stats[3] += 1

    async def main() -> list[int]:
        stats = [0, 0, 0, 0]
        async with aiohttp.ClientSession() as session:
            await asyncio.gather(*(page(session, stats) for _ in range(n)))
        return stats

    out.put(asyncio.run(main()))


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1e3 if values else float("nan")


def bench_with_pages(vehicles: int, duration: float, rate: float, refresh: float, family: str,
                     model: str | None, seed: int, pages: int, sender: Any, split_fleet: Any) -> None:
    """Both phases on one fleet (``sender``, ``split_fleet``: ``bench live``'s own, so both benches fly
    the same fleet); prints the latency of each and their ratio."""
    from mavclass.cli.listen_cmd import load_classifier
    from mavclass.live.monitor import Monitor
    from mavclass.live.session import free_udp_port
    from mavclass.telemetry.live import LiveLink
    from mavclass.web.view import LiveView
    from sim.mavlink.fleet import class_names

    port = free_udp_port()
    spec = split_fleet(vehicles, list(class_names()))
    ctx = mp.get_context("spawn")
    ready, go, done = ctx.Event(), ctx.Event(), ctx.Event()
    sent = ctx.Value("q", 0)
    warm = 12.0
    child = ctx.Process(target=sender, args=(spec, family, 2 * duration + warm + 4.0, rate, port, seed,
                                              ready, go, sent, done), daemon=True)
    child.start()
    classifier = load_classifier(model)
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    monitor = Monitor(link, classifier, refresh=refresh, request_streams=False)
    click.echo(f"flying {vehicles} vehicles for {2 * duration + warm:g} s in the sender process...")
    if not ready.wait(900):
        raise click.ClickException("the simulator process did not get ready in 15 min")
    go.set()
    view = None
    clients = None
    results: dict[str, list[float]] = {}
    try:
        def run(seconds: float, name: str | None) -> None:
            start = len(monitor.latencies)
            t_end = time.monotonic() + seconds
            next_publish = time.monotonic()
            while time.monotonic() < t_end and not done.is_set():
                t0 = time.monotonic()
                for st in monitor.poll():
                    if view is not None:
                        view.on_status(st)
                if view is not None and t0 >= next_publish:  # as run_listen's tick does
                    view.publish(monitor)
                    next_publish = t0 + view.tick
                wait = 0.1 - (time.monotonic() - t0)
                if wait > 0:
                    time.sleep(wait)
            if name is not None:
                results[name] = monitor.latencies[start:]

        run(warm, None)
        run(duration, "without pages")
        view = LiveView("127.0.0.1:0", classifier.class_names, title="bench")
        queue = ctx.Queue()
        clients = ctx.Process(target=_pages, args=(view.url, pages, duration + 2.0, queue), daemon=True)
        clients.start()
        time.sleep(1.0)  # the pages connect and take their first full frame
        run(duration, f"with {pages} page(s)")
        page_stats = queue.get(timeout=30)
    finally:
        link.stop()
        child.terminate()
        child.join(5)
        if clients is not None:
            clients.join(5)
        if view is not None:
            view.close()
    labelled = sum(1 for st in monitor.status.values() if st.label is not None)
    click.echo(f"vehicles in table {len(monitor.status)}, labelled {labelled}; {duration:g} s per phase")
    for name, lat in results.items():
        click.echo(f"label latency {name:>16s}: p50 {_pct(lat, 50):4.0f} ms  p99 {_pct(lat, 99):4.0f} ms  "
                   f"({len(lat)} labels)")
    names = list(results)
    if len(names) == 2 and results[names[0]] and results[names[1]]:
        ratio50 = _pct(results[names[1]], 50) / _pct(results[names[0]], 50)
        ratio99 = _pct(results[names[1]], 99) / _pct(results[names[0]], 99)
        click.echo(f"with / without pages: p50 x{ratio50:.2f}, p99 x{ratio99:.2f} (target within 20%)")
    frames, size, details, errors = page_stats
    click.echo(f"pages: {frames} frames ({frames / max(1, pages) / duration:.1f}/s per page, {size / max(1, frames) / 1e3:.0f} kB "
               f"each), {details} vehicle fetches, {errors} page errors; publisher errors {view.publisher.errors}, "
               f"pages dropped {view.server.dropped}")
