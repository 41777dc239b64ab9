"""``mavclass bench fuzz`` part 1: an honest simulated fleet and a hostile sender on one live link;
what the link sustains, drops by reason, and whether the honest Tracks come through intact."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections import Counter, deque
from collections.abc import Callable

import numpy as np

from mavclass.bench.hostile_inputs import HostileTraffic


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def clean_reception(sent: list[tuple[float, bytes]]) -> dict:
    """The Tracks a LiveLink builds from exactly these (wall time, packet) datagrams, with nothing else."""
    from mavclass.telemetry.live import LiveLink

    link = LiveLink("udpin:127.0.0.1:0", start=False)
    try:
        for t, buf in sent:
            link.feed(buf, now=t)
        return link.snapshot(last_seconds=None)
    finally:
        link.stop()


def tracks_identical(got, want) -> bool:
    """Same samples, times and segments in both streams."""
    if got is None or want is None:
        return False
    for a, b in ((got.position, want.position), (got.attitude, want.attitude)):
        if len(a) != len(b) or not (np.array_equal(a.time_ms, b.time_ms) and np.array_equal(a.values, b.values)
                                    and np.array_equal(a.segment, b.segment)):
            return False
    return True


def _hostile_sender(port: int, packets: int, window: int, seed: int, honest_ids: frozenset[int],
                    handled, sent, ready, go, done) -> None:
    """Child process: pre-generate hostile datagrams, then send ``packets`` of them with at most ``window``
    in flight (``handled`` is the parent's count of hostile datagrams the link has read)."""
    traffic = HostileTraffic(seed, honest_ids=honest_ids)
    pool = traffic.pool(min(max(packets, 1), 20_000))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    ready.set()
    go.wait()
    n = 0
    try:
        while n < packets:
            while n - handled.value > window:
                time.sleep(0.0002)
            k = min(100, packets - n)
            for j in range(k):
                sock.sendto(pool[(n + j) % len(pool)], addr)
            n += k
            sent.value = n
    finally:
        sock.close()
        done.set()


def run_live_fuzz(packets: int, seconds: float = 12.0, seed: int = 0, window: int = 1000,
                  family: str = "paper", classify: bool = True, honest_speed: float = 1.0,
                  stop_with_hostile: bool = False, progress: Callable[[str], None] | None = None) -> dict:
    """Hostile datagrams into a LiveLink while an honest fleet streams; returns the figures.

    The hostile sender is a separate process (as an attacker would be), so the
    rate is the listener's, not shared with the sender's Python. The honest
    fleet (one vehicle per class, system ids 1-3) flies ``seconds`` of
    ``family`` flights and streams them from a thread of this process at
    ``honest_speed`` times real time, to the end, or until the hostile traffic
    is over if ``stop_with_hostile``; after each honest packet this thread also
    sends a hostile copy of a recent one (duplicated, delayed, bit-flipped or
    with a bad CRC). The honest Tracks are compared with a clean reception of
    exactly the honest packets sent. RSS is this (the listener's) process.
    """
    import multiprocessing as mp

    from mavclass.telemetry.live import LiveLink
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    flown = fly_fleet([("quadcopter", 1), ("fixed-wing", 1), ("helicopter", 1)], family=family,
                      duration=seconds, seed=seed + 1)
    honest_ids = frozenset(f.vehicle.sysid for f in flown)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    addr = ("127.0.0.1", port)
    ctx = mp.get_context("spawn")
    handled, child_sent = ctx.Value("q", 0), ctx.Value("q", 0)
    ready, go, done = ctx.Event(), ctx.Event(), ctx.Event()
    child = ctx.Process(target=_hostile_sender, daemon=True,
                        args=(port, packets, window, seed, honest_ids, handled, child_sent, ready, go, done))
    child.start()
    recent: deque[bytes] = deque(maxlen=64)
    traffic = HostileTraffic(seed + 1000, honest=recent, honest_ids=honest_ids)
    from_honest = ("duplicate", "reordered", "bitflip", "bad_crc")
    honest_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    honest_log: list[tuple[float, bytes]] = []
    derived = [0]
    lock = threading.Lock()

    class Sink:
        def write(self, buf: bytes) -> None:
            with lock:
                honest_sock.sendto(buf, addr)
                honest_log.append((time.time(), buf))
                recent.append(buf)
                dg = traffic.datagram(from_honest[len(honest_log) % len(from_honest)])
                honest_sock.sendto(dg, addr)
                derived[0] += 1

    if not ready.wait(120):
        child.kill()
        raise RuntimeError("the hostile sender process did not start")
    rss0 = _rss_mb()
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    stop = threading.Event()
    vehicles = [f.vehicle for f in flown]
    honest_error: list[str] = []

    def fly() -> None:
        try:
            stream_vehicles(vehicles, Sink(), honest_speed, stop)
        except Exception as exc:  # noqa: BLE001 - reported: an honest fleet that stopped spoils the figures
            honest_error.append(f"{type(exc).__name__}: {exc}")

    honest = threading.Thread(target=fly, daemon=True)
    rss_peak = rss0
    t0 = time.monotonic()
    honest.start()
    go.set()
    next_report = 50_000
    try:
        while not done.is_set() and link.running:
            with lock:
                handled.value = link.datagrams - len(honest_log) - derived[0]
            if progress and child_sent.value >= next_report:
                rss_peak = max(rss_peak, _rss_mb())
                progress(f"  {child_sent.value:>9,} hostile datagrams sent, {link.datagrams:,} handled, "
                         f"RSS {rss_peak:.0f} MB")
                next_report += 50_000
            time.sleep(0.0005)
        while link.datagrams < child_sent.value and link.running and time.monotonic() - t0 < 3600:
            handled.value = link.datagrams
            time.sleep(0.001)  # the last ones in flight
        t_hostile = time.monotonic() - t0
        if stop_with_hostile:
            stop.set()
        honest.join(max(1.0, seconds / honest_speed + 5))
        with lock:
            expected = child_sent.value + len(honest_log) + derived[0]
        deadline = time.monotonic() + 10
        while link.datagrams < expected and time.monotonic() < deadline and link.running:
            time.sleep(0.02)
        time.sleep(0.2)
        wall = time.monotonic() - t0
        snap = link.snapshot(last_seconds=None)
        stats = link.stats()
        rss_peak = max(rss_peak, _rss_mb())
    finally:
        stop.set()
        link.stop()
        honest_sock.close()
        child.join(5)
        if child.is_alive():
            child.kill()
    if honest_error:
        raise RuntimeError(f"the honest sender failed: {honest_error[0]}")
    sent = child_sent.value + derived[0]
    reference = clean_reception(honest_log)
    keys = [(f.vehicle.sysid, 1) for f in flown]
    intact = {key: tracks_identical(snap.get(key), reference.get(key)) for key in keys}
    labels: dict = label_honest(snap, reference, flown) if classify else {}
    return {
        "hostile_sent": sent, "honest_sent": len(honest_log), "datagrams_handled": link.datagrams,
        "lost_in_kernel": expected - link.datagrams, "hostile_seconds": t_hostile,
        "wall_seconds": wall, "rate": child_sent.value / t_hostile if t_hostile > 0 else float("nan"),
        "rss_start_mb": rss0, "rss_peak_mb": rss_peak, "rss_growth_mb": rss_peak - rss0,
        "error": stats["error"],
        "vehicles": stats["vehicles"], "evicted": stats["evicted"], "dropped": stats["dropped"],
        "intact": intact, "labels": labels,
    }


def label_honest(snap: dict, reference: dict, flown: list) -> dict:
    """Label of each honest vehicle under attack and from a clean reception, and its true class."""
    from mavclass.model.classifier import Classifier
    from mavclass.telemetry.windows import build_windows

    clf = Classifier.load(threads=1)
    out = {}
    for f in flown:
        key = (f.vehicle.sysid, 1)
        row = {"truth": f.vehicle.kind}
        for name, tr in (("attacked", snap.get(key)), ("clean", reference.get(key))):
            if tr is None:
                row[name] = None
                continue
            res = clf.classify(build_windows(tr, seconds=clf.window_seconds, rate=clf.rate))
            row[name] = majority(res.labels)
        out[key] = row
    return out


def majority(labels: list[str]) -> str | None:
    """Most common label of the informative windows (ambiguous if none), None if no windows."""
    if not labels:
        return None
    real = [x for x in labels if x != "ambiguous"] or labels
    return Counter(real).most_common(1)[0][0]


