"""``mavclass bench stream``: how soon ``mavclass sim`` sends its first packet (target <= 1 s for any duration).

Each run starts ``mavclass sim --duration D`` as a new process sending to a UDP
socket of this one and times the first datagram from the process start, then
stops the simulator with SIGINT. Two baselines run in the same command: the
start-up floor (the same process with ``--help``: interpreter and imports) and
the whole-flight way the simulator worked before streaming (``fly_fleet`` of a
short flight in this process, extrapolated to D).
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import click


def _command() -> list[str]:
    script = Path(sys.executable).with_name("mavclass")  # the console script beside this interpreter
    return [str(script)] if script.exists() else [sys.executable, "-c", "from mavclass.cli.main import cli; cli()"]


def _first_packet(args: list[str], timeout: float) -> float | None:
    """Seconds from starting ``mavclass sim ARGS`` to its first UDP packet here (None: none in ``timeout``)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        start = time.perf_counter()
        proc = subprocess.Popen([*_command(), "sim", *args, "--to", f"udpout:127.0.0.1:{port}"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            sock.settimeout(timeout)
            try:
                sock.recv(65535)
                return time.perf_counter() - start
            except TimeoutError:
                return None
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _startup() -> float:
    start = time.perf_counter()
    subprocess.run([*_command(), "sim", "--help"], stdout=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


@click.command("stream")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), default=300.0, show_default=True,
              help="Flight the simulator is asked for (--duration).")
@click.option("--repeat", type=click.IntRange(min=1), default=3, show_default=True)
@click.option("--baseline-seconds", type=click.FloatRange(min=0), default=5.0, show_default=True,
              help="Whole-flight baseline: seconds of flight simulated in full, extrapolated (0 skips it).")
def bench_stream(duration: float, repeat: int, baseline_seconds: float) -> None:
    """First-packet latency of ``mavclass sim --duration D`` (3 vehicles), median of --repeat runs."""
    args = ["--duration", f"{duration:g}"]
    click.echo(f"mavclass sim {' '.join(args)}: first UDP packet after process start, {repeat} runs")
    lat = []
    for r in range(repeat):
        t = _first_packet(args, timeout=max(30.0, 2.0 * duration))
        click.echo(f"  run {r + 1}: " + ("no packet" if t is None else f"{t:.3f} s"))
        if t is not None:
            lat.append(t)
    floor = statistics.median(_startup() for _ in range(repeat))
    if not lat:
        raise click.ClickException("the simulator sent nothing")
    med = statistics.median(lat)
    click.echo(f"first packet: median {med:.3f} s (target <= 1 s); start-up floor (sim --help) median "
               f"{floor:.3f} s, so {med - floor:.3f} s of set-up and first chunk")
    if baseline_seconds:
        from sim.mavlink.fleet import fly_fleet

        spec = [("quadcopter", 1), ("fixed-wing", 1), ("helicopter", 1)]
        start = time.perf_counter()
        fly_fleet(spec, "missions", baseline_seconds, seed=0)
        whole = (time.perf_counter() - start) * duration / baseline_seconds
        click.echo(f"whole-flight baseline (fly_fleet before sending, {baseline_seconds:g} s measured, "
                   f"scaled to {duration:g} s): {whole:.1f} s to the first packet, {whole / med:.0f}x the streamed median")
    try:
        click.echo(f"  1-minute load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    except OSError:
        pass
