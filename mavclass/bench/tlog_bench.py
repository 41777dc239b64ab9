"""``mavclass bench tlog``: reading a .tlog into Tracks vs pymavlink alone iterating the same file.

Baseline: ``mavutil.mavlink_connection(path)`` and ``recv_msg()`` until the
end, counting messages (what any pymavlink script pays to see every
message). Ours: :func:`mavclass.telemetry.tlog.read_tlog`, which also routes
the telemetry into per-vehicle Tracks. Both run in this process on the same
file, alternating, ``--repeat`` times; medians are reported. The generated
file holds several vehicles with HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE and
some other common messages (SYS_STATUS, GPS_RAW_INT, VFR_HUD) as a real
telemetry log does.
"""

from __future__ import annotations

import statistics
import struct
import tempfile
import time
from pathlib import Path

import click
import numpy as np


def write_bench_tlog(path: Path, vehicles: int = 6, seconds: float = 120.0, rate: float = 25.0, seed: int = 0) -> int:
    """A multi-vehicle .tlog of smooth synthetic flights encoded by pymavlink; returns the message count."""
    from pymavlink.dialects.v20 import common as mavlink2

    rng = np.random.default_rng(seed)
    records: list[tuple[int, bytes]] = []
    for v in range(vehicles):
        mav = mavlink2.MAVLink(None, srcSystem=v + 1, srcComponent=1)
        boot = int(rng.integers(20_000, 600_000))
        phase = rng.uniform(0, 6)
        n = int(seconds * rate)
        for k in range(n):
            t = k / rate
            ms = boot + int(round(1000 * t)) + int(rng.integers(-2, 3))
            a = 0.2 * t + phase
            records.append((ms, mav.local_position_ned_encode(
                ms, 40 * np.sin(a), 40 * np.cos(a), -20.0, 8 * np.cos(a), -8 * np.sin(a), 0.0).pack(mav)))
            records.append((ms + 7, mav.attitude_encode(
                ms + 7, 0.2 * np.sin(t), 0.05, float((a + np.pi) % (2 * np.pi) - np.pi), 0.1, 0.0, 0.2).pack(mav)))
            if k % int(rate) == 0:
                records.append((ms + 3, mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)))
                records.append((ms + 4, mav.sys_status_encode(0, 0, 0, 500, 12000, 0, 80, 0, 0, 0, 0, 0, 0).pack(mav)))
            if k % int(rate // 5 or 1) == 0:
                records.append((ms + 5, mav.gps_raw_int_encode(ms * 1000, 3, 0, 0, 0, 100, 100, 800, 0, 12).pack(mav)))
                records.append((ms + 6, mav.vfr_hud_encode(8.0, 8.0, 90, 50, 20.0, 0.0).pack(mav)))
    records.sort(key=lambda r: r[0])
    with open(path, "wb") as f:
        for ms, pkt in records:
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + ms * 1000) + pkt)
    return len(records)


def pymavlink_iterate(path: Path) -> int:
    """Baseline: pymavlink alone opening the file and returning every message."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    n = 0
    recv = conn.recv_msg
    while recv() is not None:
        n += 1
    conn.close()
    return n


def measure(path: Path, repeat: int = 5) -> dict:
    """Median seconds of the baseline and of read_tlog on one file, alternating runs."""
    from mavclass.telemetry.tlog import read_tlog

    base, ours = [], []
    n_msgs = 0
    samples = 0
    pymavlink_iterate(path)  # warm the page cache and imports for both
    for _ in range(repeat):
        t0 = time.perf_counter()
        n_msgs = pymavlink_iterate(path)
        base.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        tracks = read_tlog(path)
        ours.append(time.perf_counter() - t0)
        samples = sum(len(t.position) + len(t.attitude) for t in tracks.values())
    b, o = statistics.median(base), statistics.median(ours)
    return {
        "messages": n_msgs, "vehicles": len(tracks), "samples": samples,
        "pymavlink_s": b, "read_tlog_s": o,
        "pymavlink_msgs_per_s": n_msgs / b, "read_tlog_msgs_per_s": n_msgs / o, "ratio": b / o,
    }


@click.command("tlog")
@click.option("--vehicles", default=6, show_default=True, help="Vehicles in the generated tlog.")
@click.option("--seconds", default=120.0, show_default=True, help="Flight length per vehicle (s).")
@click.option("--rate", default=25.0, show_default=True, help="LOCAL_POSITION_NED and ATTITUDE rate (Hz).")
@click.option("--repeat", default=5, show_default=True, help="Timed runs of each reader (median).")
@click.option("--file", "file_", type=click.Path(exists=True, dir_okay=False), default=None,
              help="Benchmark this .tlog instead of a generated one.")
def bench_tlog(vehicles: int, seconds: float, rate: float, repeat: int, file_: str | None) -> None:
    """Tlog reading rate vs pymavlink alone (target: ratio >= 0.8)."""
    with tempfile.TemporaryDirectory() as tmp:
        if file_ is None:
            path = Path(tmp) / "bench.tlog"
            write_bench_tlog(path, vehicles, seconds, rate)
        else:
            path = Path(file_)
        r = measure(path, repeat)
    click.echo(f"file: {'generated' if file_ is None else file_}, {r['messages']} messages, "
               f"{r['vehicles']} vehicles, {r['samples']} samples kept; median of {repeat} runs")
    click.echo(f"pymavlink alone : {r['pymavlink_msgs_per_s']:10.0f} messages/s ({r['pymavlink_s']:.3f} s)")
    click.echo(f"read_tlog       : {r['read_tlog_msgs_per_s']:10.0f} messages/s ({r['read_tlog_s']:.3f} s)")
    verdict = "ok" if r["ratio"] >= 0.8 else "BELOW TARGET"
    click.echo(f"ratio           : {r['ratio']:.3f} (target >= 0.8: {verdict})")
