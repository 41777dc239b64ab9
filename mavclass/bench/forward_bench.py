"""``mavclass bench forward``: the latency ``listen --forward`` adds between a vehicle and a ground station.

The same simulated packets are sent twice at real time from this process:
first straight to a "ground station" socket (the baseline: loopback UDP and
this process's own receive thread), then to a listener in a child process
(the whole ``listen`` session: reader thread, monitor loop and the real
classifier) that forwards to the same socket. Each packet is matched by its
bytes; the figure is the median one-way latency of the forwarded run minus
the baseline's (target <= 5 ms), with counts (every packet forwarded).
"""

from __future__ import annotations

import multiprocessing as mp
import socket
import threading
import time

import click
import numpy as np


def _listener(in_port: int, out_port: int, seconds: float, model: str | None, ready: mp.Event) -> None:
    """Child process: ``listen udpin:127.0.0.1:IN --forward udpout:127.0.0.1:OUT`` with the real classifier."""
    import io

    from mavclass.cli.listen_cmd import load_classifier
    from mavclass.live.session import ListenConfig, run_listen

    classifier = load_classifier(model)
    cfg = ListenConfig(connection=f"udpin:127.0.0.1:{in_port}", forward=(f"udpout:127.0.0.1:{out_port}",),
                       duration=seconds, table=False, request_streams=False, say=lambda text: None)
    ready.set()
    run_listen(cfg, classifier, stdout=io.StringIO())


def _run(packets: list[bytes], times: list[float], target: tuple[str, int], gcs: socket.socket,
         speed: float = 1.0) -> tuple[list[float], int]:
    """Send ``packets`` at their times to ``target``; latencies (s) of those that reach ``gcs``, and how
    many were sent (a packet sent twice with the same bytes is timed from its later send)."""
    sent_at: dict[bytes, float] = {}
    lat: list[float] = []
    done = threading.Event()

    def receive() -> None:
        gcs.settimeout(0.2)
        while not done.is_set():
            try:
                data = gcs.recv(65535)
            except OSError:
                continue
            t = time.perf_counter()
            t0 = sent_at.get(data)
            if t0 is not None:
                lat.append(t - t0)

    th = threading.Thread(target=receive, daemon=True)
    th.start()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start = time.perf_counter()
    for p, t in zip(packets, times, strict=True):
        delay = start + (t - times[0]) / speed - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        sent_at[p] = time.perf_counter()
        sock.sendto(p, target)
    time.sleep(0.5)
    done.set()
    th.join(2)
    sock.close()
    return lat, len(packets)


@click.command()
@click.option("--vehicles", type=click.IntRange(1, 64), default=6, show_default=True)
@click.option("--seconds", type=float, default=20.0, show_default=True, help="Seconds of telemetry per run.")
@click.option("--model", type=click.Path(exists=True, dir_okay=False), default=None)
@click.option("--seed", type=int, default=0, show_default=True)
def bench_forward(vehicles: int, seconds: float, model: str | None, seed: int) -> None:
    """Median latency added by ``listen --forward`` (vs straight loopback UDP), while it classifies."""
    from mavclass.bench.live_bench import split_fleet, udp_queue
    from mavclass.live.session import free_udp_port
    from sim.mavlink.encoder import encode_stream
    from sim.mavlink.fleet import class_names, fly_fleet

    spec = split_fleet(vehicles, list(class_names()))
    fleet = fly_fleet(spec, "missions", seconds + 12.0, 25.0, 25.0, declare="true", seed=seed)
    stream = list(encode_stream([f.vehicle for f in fleet]))
    warm = [p for t, p in stream if t - stream[0][0] < 12.0]  # fills the first windows: classifying from then on
    times = [t for t, _ in stream][len(warm):]
    packets = [p for _, p in stream][len(warm):]
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    out_port = gcs.getsockname()[1]
    click.echo(f"{len(packets)} packets of {vehicles} vehicles over {seconds:g} s, each run at real time")
    base, n_base = _run(packets, times, ("127.0.0.1", out_port), gcs)
    in_port = free_udp_port()
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    child = ctx.Process(target=_listener, args=(in_port, out_port, seconds + 30.0, model, ready), daemon=True)
    child.start()
    try:
        if not ready.wait(120):
            raise click.ClickException("the listener process did not start in 2 min")
        deadline = time.monotonic() + 30
        while udp_queue(in_port) is None and time.monotonic() < deadline:
            time.sleep(0.05)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for p in warm:  # the warm-up at 10x, unmeasured: the monitor is classifying when measuring starts
            sock.sendto(p, ("127.0.0.1", in_port))
            time.sleep(0.1 / 25.0 / max(1, vehicles))
        sock.close()
        fwd, n_fwd = _run(packets, times, ("127.0.0.1", in_port), gcs)
    finally:
        child.terminate()
        child.join(5)
        gcs.close()
    if not base or not fwd:
        raise click.ClickException("no packet came back")
    b50, f50 = float(np.median(base)) * 1e3, float(np.median(fwd)) * 1e3
    click.echo(f"straight loopback   p50 {b50:6.3f} ms  p99 {np.percentile(base, 99) * 1e3:6.3f} ms  "
               f"({len(base)}/{n_base} packets)")
    click.echo(f"through the listener p50 {f50:6.3f} ms  p99 {np.percentile(fwd, 99) * 1e3:6.3f} ms  "
               f"({len(fwd)}/{n_fwd} packets forwarded)")
    click.echo(f"added by --forward: median {f50 - b50:.3f} ms (target <= 5 ms); ratio {f50 / b50:.1f}x the baseline")
