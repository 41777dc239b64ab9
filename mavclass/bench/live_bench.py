"""``mavclass bench live``: many simulated vehicles at 25 Hz into one listener process.

The simulator runs in its own process (as real vehicles would), sending over
loopback UDP; this process runs exactly what ``mavclass listen`` runs (the
LiveLink reader thread and the Monitor loop with the real classifier).
Figures: messages/s received against sent, the kernel's UDP receive queue
and drop counter for the port (a backlog that grows means the listener
cannot keep up), label latency (from the newest message a label used to the
label), the interval between refreshes of one vehicle, listener CPU and RSS.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time

import click
import numpy as np


def _sender(spec: list[tuple[str, int]], family: str, seconds: float, rate: float, port: int, seed: int,
            ready: mp.Event, go: mp.Event, sent: mp.Value, done: mp.Event) -> None:
    """Child process: fly the fleet, then stream it at real time to 127.0.0.1:port."""
    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    fleet = fly_fleet(spec, family, seconds, rate, rate, declare="true", seed=seed)
    ready.set()
    go.wait()
    count = [0]

    def on_packet(t: float, packet: bytes) -> None:
        count[0] += 1
        if count[0] % 200 == 0:
            sent.value = count[0]

    stop = threading.Event()
    stream_vehicles([f.vehicle for f in fleet], f"udpout:127.0.0.1:{port}", 1.0, stop, None, on_packet)
    sent.value = count[0]
    done.set()


def udp_queue(port: int) -> tuple[int, int] | None:
    """(bytes waiting in the receive queue, packets dropped) of the UDP socket bound to ``port`` (Linux)."""
    try:
        with open("/proc/net/udp") as f:
            lines = f.readlines()[1:]
    except OSError:
        return None
    for line in lines:
        cols = line.split()
        if len(cols) > 12 and int(cols[1].split(":")[1], 16) == port:
            rx = int(cols[4].split(":")[1], 16)
            return rx, int(cols[-1])
    return None


def _cpu_seconds(pid: int) -> float:
    import psutil

    try:
        t = psutil.Process(pid).cpu_times()
        return t.user + t.system
    except psutil.Error:
        return float("nan")


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def split_fleet(n: int, classes: list[str]) -> list[tuple[str, int]]:
    """n vehicles spread evenly over the classes."""
    base, extra = divmod(n, len(classes))
    return [(c, base + (1 if i < extra else 0)) for i, c in enumerate(classes)]


@click.command()
@click.option("--vehicles", type=click.IntRange(1, 255), default=100, show_default=True)
@click.option("--duration", type=float, default=30.0, show_default=True, help="Seconds of measurement.")
@click.option("--rate", type=float, default=25.0, show_default=True, help="LOCAL_POSITION_NED and ATTITUDE rate per vehicle (Hz).")
@click.option("--refresh", type=float, default=1.0, show_default=True, help="Seconds between re-labels of one vehicle.")
@click.option("--family", default="missions", show_default=True, help="Scenario family of the simulated fleet.")
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--pages", type=click.IntRange(0, 32), default=0, show_default=True,
              help="Also run with the web page (listen --web) and this many pages open: the label latency "
                   "without and with them, one phase each (mavclass/bench/live_pages.py).")
def bench_live(vehicles: int, duration: float, rate: float, refresh: float, family: str,
               model: str | None, seed: int, pages: int) -> None:
    """N simulated vehicles into one listener: throughput, backlog, label latency, CPU, memory."""
    if pages:
        from mavclass.bench.live_pages import bench_with_pages

        return bench_with_pages(vehicles, duration, rate, refresh, family, model, seed, pages, _sender, split_fleet)
    import os
    import sys

    import psutil

    from mavclass.live.monitor import Monitor
    from mavclass.live.session import free_udp_port
    from mavclass.telemetry.live import LiveLink
    from mavclass.telemetry.track import LIVE_CAPACITY
    from sim.mavlink.fleet import class_names

    if os.environ.get("MAVCLASS_SWITCH"):
        sys.setswitchinterval(float(os.environ["MAVCLASS_SWITCH"]))
    port = free_udp_port()
    spec = split_fleet(vehicles, list(class_names()))
    ctx = mp.get_context("spawn")  # the child needs no torch; spawn keeps it independent of this process
    ready, go, done = ctx.Event(), ctx.Event(), ctx.Event()
    sent = ctx.Value("q", 0)
    # the listener warms up while the first windows fill: fly that much longer
    warm = 12.0
    child = ctx.Process(target=_sender, args=(spec, family, duration + warm + 2.0, rate, port, seed,
                                              ready, go, sent, done), daemon=True)
    child.start()

    from mavclass.cli.listen_cmd import load_classifier

    classifier = load_classifier(model)
    proc = psutil.Process()
    link = LiveLink(f"udpin:127.0.0.1:{port}")
    monitor = Monitor(link, classifier, refresh=refresh, request_streams=False,
                      max_batch=int(os.environ.get("MAVCLASS_BATCH", "0")) or None)
    click.echo(f"flying {vehicles} vehicles ({', '.join(f'{c} {n}' for c, n in spec)}) for "
               f"{duration + warm:g} s in the sender process...")
    if not ready.wait(600):
        raise click.ClickException("the simulator process did not get ready in 10 min")
    go.set()
    t_go = time.monotonic()
    last_label: dict[tuple[int, int], float] = {}
    intervals: list[float] = []
    samples: list[tuple[float, int, int, tuple[int, int] | None, float, int]] = []
    poll_times: list[float] = []
    cpu0 = None
    measuring = False
    next_sample = t_go
    try:
        while time.monotonic() - t_go < duration + warm and not done.is_set():
            t0 = time.monotonic()
            if not measuring and t0 - t_go >= warm:
                measuring = True
                cpu0 = proc.cpu_times()
                t_meas = t0
                lat_start = len(monitor.latencies)
                pk0, sent0 = link.packets, sent.value
                child_cpu0 = _cpu_seconds(child.pid)
            fresh = monitor.poll()
            t1 = time.monotonic()
            if measuring:
                poll_times.append(t1 - t0)
                for st in fresh:
                    prev = last_label.get(st.key)
                    if prev is not None:
                        intervals.append(t1 - prev)
                    last_label[st.key] = t1
            if t1 >= next_sample:
                samples.append((t1 - t_go, link.packets, sent.value, udp_queue(port),
                                proc.memory_info().rss / 1e6, len(monitor.status)))
                next_sample += 1.0
            wait = 0.1 - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
        t_end = time.monotonic()
        cpu1 = proc.cpu_times()
        pk1, sent1 = link.packets, sent.value
        child_cpu = _cpu_seconds(child.pid) - child_cpu0
    finally:
        link.stop()
        child.terminate()
        child.join(5)
    if not measuring:
        raise click.ClickException("the run ended before the measurement started")
    wall = t_end - t_meas
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    lat = monitor.latencies[lat_start:]
    steady = [s for s in samples if s[0] >= warm]
    queues = [s[3][0] for s in steady if s[3] is not None]
    drops = [s[3][1] for s in steady if s[3] is not None]
    rss = [s[4] for s in samples]
    labelled = sum(1 for st in monitor.status.values() if st.label is not None)
    half = len(queues) // 2
    click.echo(f"measured {wall:.1f} s after a {warm:g} s warm-up; vehicles in table {len(monitor.status)}, labelled {labelled}")
    click.echo(f"messages/s received {(pk1 - pk0) / wall:8.0f}   sent {(sent1 - sent0) / wall:8.0f}   "
               f"(received/sent {((pk1 - pk0) / max(1, sent1 - sent0)):.3f})")
    if queues:
        click.echo(f"UDP receive queue bytes: first half mean {np.mean(queues[:half] or queues):.0f}, second half mean "
                   f"{np.mean(queues[half:]):.0f}, max {max(queues)}; kernel drops during run {drops[-1] - drops[0]}")
    click.echo(f"label latency (newest message -> label) p50 {_pct(lat, 50) * 1e3:.0f} ms  p99 {_pct(lat, 99) * 1e3:.0f} ms  "
               f"max {max(lat) * 1e3 if lat else float('nan'):.0f} ms  ({len(lat)} labels, target p99 <= 250 ms)")
    click.echo(f"refresh interval per vehicle p50 {_pct(intervals, 50):.2f} s  p99 {_pct(intervals, 99):.2f} s  (asked {refresh:g} s)")
    click.echo(f"monitor poll p50 {_pct(poll_times, 50) * 1e3:.0f} ms  p99 {_pct(poll_times, 99) * 1e3:.0f} ms; "
               f"classify calls {monitor.classify_calls}")
    click.echo(f"listener CPU {100 * cpu / wall:.0f}% of one core (reader thread + monitor), "
               f"RSS start {rss[0]:.0f} MB  end {rss[-1]:.0f} MB  max {max(rss):.0f} MB")
    click.echo(f"(simulator process CPU {100 * child_cpu / wall:.0f}% of one core; live rings hold "
               f"{LIVE_CAPACITY} samples per stream, so RSS grows until they are full, then stays)")
