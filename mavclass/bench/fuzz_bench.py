"""``mavclass bench fuzz``: hostile packets into a live link and corrupted logs into the readers.

Part 1 (live): an honest simulated fleet streams over loopback UDP to a
LiveLink while another process sends ``--packets`` hostile datagrams to the
same port (random bytes, truncated / bit-flipped / wrong-CRC MAVLink 1 and 2
packets, valid packets with NaN, Inf or absurd values, clocks going back,
duplicated and reordered copies of the honest packets, floods from thousands
of (system, component) ids, bogus signatures). The hostile sender keeps at
most ``--window`` datagrams in flight (it waits for the link to catch up), so
the figure is what the link sustains, not what the kernel throws away.
Figures: crashes (reader error), hostile datagrams/s handled, RSS growth,
drops by reason, whether every honest Track is complete and identical to a
clean reception, and the labels of the honest vehicles with the shipped model.

Part 2 (``--fill``): the memory worst case, valid samples from 256 ids that
all stay in the table, fed in-process in a fresh process.

Part 3 (``--signed``): correctly signed packets and as many unsigned,
wrong-key, replayed and altered ones into a link with a signing key: the
shares accepted and rejected.

Part 4 (files): ``--logs`` corrupted variants of the sample logs in ``logs/``
(empty, truncated at a random byte, bit flips, overwritten stretches, a PNG
renamed, huge timestamps, no messages, duplicated stretches) through
``read_log``: every variant must end in Tracks or a one-line
TelemetryFileError; anything else is a failure (a traceback in the CLI).

The generators live here and are shared by the fuzz tests.
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
from collections import Counter, deque
from pathlib import Path

import click
import numpy as np

from mavclass.bench.hostile_inputs import (
    PNG_HEAD,
    HostileTraffic,
    corrupt_log,
    read_outcome,
    sample_logs,
)
from mavclass.bench.live_fuzz import (
    _rss_mb,
    clean_reception,
    label_honest,
    majority,
    run_live_fuzz,
    tracks_identical,
)

__all__ = ["PNG_HEAD", "HostileTraffic", "clean_reception", "corrupt_log", "label_honest", "majority",
           "read_outcome", "run_live_fuzz", "sample_logs", "tracks_identical"]


def run_fill(packets: int, vehicles: int = 256) -> dict:
    """Worst case for memory: ``packets`` valid samples round-robin from ``vehicles`` ids (each one passes
    every check and stays in the table), fed straight into a link; RSS growth of this process."""
    from pymavlink.dialects.v20 import common as mavlink2

    from mavclass.telemetry.live import LiveLink

    link = LiveLink("udpin:127.0.0.1:0", start=False, max_vehicles=vehicles)
    mavs = [mavlink2.MAVLink(None, srcSystem=1 + i % 255, srcComponent=1 + i // 255) for i in range(vehicles)]
    rss0 = _rss_mb()
    t0 = time.monotonic()
    n = k = 0
    try:
        while n < packets:
            now = 1e6 + 0.02 * k
            for m in mavs:
                if k % 2:
                    pkt = m.attitude_encode(1000 + 20 * k, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03).pack(m)
                else:
                    pkt = m.local_position_ned_encode(1000 + 20 * k, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3).pack(m)
                link.feed(pkt, now=now)
            n += len(mavs)
            k += 1
        stats = link.stats()
        samples = sum(len(t.position) + len(t.attitude) for t in link.snapshot(last_seconds=None).values())
    finally:
        link.stop()
    return {"packets": n, "seconds": time.monotonic() - t0, "rss_growth_mb": _rss_mb() - rss0,
            "vehicles": stats["vehicles"], "samples_kept": samples}


def run_signing_fuzz(n: int, window: int = 500) -> dict:
    """n correctly signed packets (3 vehicles) and n each of unsigned, wrong-key, replayed and altered
    signed ones, interleaved, over loopback into a LiveLink with the key: accepted and rejected shares."""
    from pymavlink.dialects.v20 import common as mavlink2

    from mavclass.telemetry.live import LiveLink
    from mavclass.telemetry.signing import enable_signing

    key, rng = "bench key", np.random.default_rng(0)
    good = [enable_signing(mavlink2.MAVLink(None, srcSystem=s, srcComponent=1), key) for s in (1, 2, 3)]
    wrong = enable_signing(mavlink2.MAVLink(None, srcSystem=1, srcComponent=1), "guessed")
    plain = mavlink2.MAVLink(None, srcSystem=2, srcComponent=1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    link = LiveLink(f"udpin:127.0.0.1:{port}", signing_key=key)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", port)
    sent = Counter()
    recent: deque[bytes] = deque(maxlen=50)
    t0 = time.monotonic()
    try:
        for k in range(n):
            ms = 1000 + 20 * (k // 3)
            mav = good[k % 3]
            pkt = mav.attitude_encode(ms, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0).pack(mav)
            out = [("signed", pkt),
                   ("unsigned", plain.attitude_encode(ms, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0).pack(plain)),
                   ("wrong_key", wrong.attitude_encode(ms, 0.1, 0.0, 0.2, 0.0, 0.0, 0.0).pack(wrong))]
            if recent:
                out.append(("replayed", recent[int(rng.integers(len(recent)))]))
            altered = bytearray(pkt)
            altered[int(rng.integers(10, len(altered)))] ^= 1 << int(rng.integers(8))
            out.append(("altered", bytes(altered)))
            recent.append(pkt)
            for kind, dg in out:
                sock.sendto(dg, addr)
                sent[kind] += 1
            total = sum(sent.values())
            while total - link.datagrams > window:
                time.sleep(0.0005)
        total = sum(sent.values())
        deadline = time.monotonic() + 10
        while link.datagrams < total and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
        accepted = sum(t.attitude.accepted for t in link.snapshot(last_seconds=None).values())
        bad = link.bad_packets()
        stats = link.stats()
    finally:
        link.stop()
        sock.close()
    rejected = sum(bad.get(r, 0) for r in ("unsigned", "bad_signature", "replay", "stale_timestamp", "bad_crc"))
    return {"sent": dict(sent), "accepted_samples": accepted, "signed_accepted": stats["signed_accepted"],
            "rejected": rejected, "dropped": bad, "seconds": time.monotonic() - t0,
            "keys": sorted(link.keys()), "lost": total - link.datagrams}


def _fill_child(packets: int, vehicles: int, queue) -> None:
    queue.put(run_fill(packets, vehicles))


def run_fill_isolated(packets: int, vehicles: int = 256) -> dict:
    """:func:`run_fill` in a fresh process, so its RSS is not blurred by what ran before."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_fill_child, args=(packets, vehicles, queue), daemon=True)
    proc.start()
    try:
        return queue.get(timeout=1800)
    finally:
        proc.join(10)


def run_log_fuzz(n: int, seed: int = 0, folder: str | os.PathLike | None = None) -> dict:
    """n corrupted variants of the sample logs through read_log; outcome counts and every crash."""
    rng = np.random.default_rng(seed)
    logs = sample_logs(folder)
    blobs = [(p, p.read_bytes()) for p in logs]
    outcomes: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    reasons: Counter[str] = Counter()
    crashes: list[str] = []
    rss0 = _rss_mb()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mavclass-fuzz-") as tmp:
        for i in range(n):
            src, data = blobs[i % len(blobs)]
            kind, bad = corrupt_log(data, rng)
            path = Path(tmp) / f"v{i}{src.suffix}"
            path.write_bytes(bad)
            outcome, text = read_outcome(path)
            outcomes[outcome] += 1
            kinds[kind] += 1
            if outcome == "error":
                reasons[text.split(": ", 1)[-1].split(" (")[0][:90]] += 1
            if outcome == "crash":
                crashes.append(f"{src.name} {kind}: {text}")
            path.unlink()
    return {"variants": n, "outcomes": dict(outcomes), "kinds": dict(kinds), "reasons": dict(reasons),
            "crashes": crashes, "seconds": time.monotonic() - t0, "rss_growth_mb": _rss_mb() - rss0}


@click.command()
@click.option("--packets", type=click.IntRange(0), default=1_000_000, show_default=True,
              help="Hostile datagrams sent into the live link (0: skip the live part).")
@click.option("--logs", "n_logs", type=click.IntRange(0), default=1000, show_default=True,
              help="Corrupted variants of the sample logs read (0: skip).")
@click.option("--window", type=click.IntRange(1), default=1000, show_default=True,
              help="Hostile datagrams in flight at most (the sender waits for the link).")
@click.option("--seconds", type=float, default=120.0, show_default=True,
              help="Longest honest flight, streamed in real time (it stops when the hostile traffic is over).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--classify/--no-classify", default=True, show_default=True,
              help="Label the honest vehicles with the shipped model.")
@click.option("--fill", type=click.IntRange(0), default=1_000_000, show_default=True,
              help="Worst case for memory: this many valid samples from 256 ids, in a fresh process (0: skip).")
@click.option("--signed", type=click.IntRange(0), default=20_000, show_default=True,
              help="Signed packets sent to a link with a signing key, each with 4 forgeries (0: skip).")
def bench_fuzz(packets: int, n_logs: int, window: int, seconds: float, seed: int, classify: bool,
               fill: int, signed: int) -> None:
    """Hostile packets into a live link and corrupted logs into the readers: crashes, memory, rates."""
    import sys

    failed = False
    if packets:
        click.echo(f"live: {packets:,} hostile datagrams to a LiveLink on 127.0.0.1 while 3 honest vehicles "
                   f"fly {seconds:g} s ...")
        r = run_live_fuzz(packets, seconds, seed, window, classify=classify, honest_speed=1.0,
                          stop_with_hostile=True, progress=click.echo)
        click.echo("")
        rows = [
            ("hostile datagrams sent", f"{r['hostile_sent']:,}"),
            ("honest packets sent", f"{r['honest_sent']:,}"),
            ("datagrams handled by the link", f"{r['datagrams_handled']:,}"),
            ("lost in the kernel (buffer full)", f"{r['lost_in_kernel']:,}"),
            ("hostile datagrams/s sustained", f"{r['rate']:,.0f}"),
            ("crashes (reader error)", "0" if r["error"] is None else f"1 ({r['error']})"),
            ("RSS start / peak / growth MB", f"{r['rss_start_mb']:.0f} / {r['rss_peak_mb']:.0f} / "
                                             f"{r['rss_growth_mb']:.1f}"),
            ("vehicles in table at end / evicted", f"{r['vehicles']} / {r['evicted']:,}"),
            ("honest Tracks intact", f"{sum(r['intact'].values())}/{len(r['intact'])}"),
        ]
        for key, row in r["labels"].items():
            rows.append((f"sysid {key[0]} {row['truth']}", f"attacked: {row['attacked']}, clean: {row['clean']}"))
        w = max(len(a) for a, _ in rows)
        for a, b in rows:
            click.echo(f"  {a:<{w}}  {b}")
        click.echo("  dropped by reason: " + ", ".join(f"{k} {v:,}" for k, v in sorted(r["dropped"].items())))
        failed |= r["error"] is not None or not all(r["intact"].values())
        failed |= any(row["attacked"] != row["clean"] for row in r["labels"].values())
    if fill:
        click.echo(f"\nmemory worst case: {fill:,} valid samples round-robin from 256 ids (all kept) ...")
        f = run_fill_isolated(fill)
        click.echo(f"  RSS growth {f['rss_growth_mb']:.1f} MB for {f['samples_kept']:,} samples kept in "
                   f"{f['vehicles']} Tracks ({f['packets'] / f['seconds']:,.0f} packets/s in-process)")
    if signed:
        click.echo(f"\nsigning: {signed:,} signed packets and their forgeries into a link with the key ...")
        g = run_signing_fuzz(signed)
        sent = g["sent"]
        forged = sum(v for k, v in sent.items() if k != "signed")
        click.echo("  sent: " + ", ".join(f"{k} {v:,}" for k, v in sent.items()))
        click.echo(f"  correctly signed accepted: {g['signed_accepted']:,}/{sent['signed']:,} "
                   f"({100 * g['signed_accepted'] / sent['signed']:.2f} %), samples stored in Tracks {g['accepted_samples']:,}")
        click.echo(f"  forgeries rejected: {g['rejected']:,}/{forged:,} ({100 * g['rejected'] / max(forged, 1):.2f} %); "
                   "by reason: " + ", ".join(f"{k} {v:,}" for k, v in sorted(g["dropped"].items())))
        click.echo(f"  vehicles: {g['keys']}, lost in the kernel {g['lost']}, {g['seconds']:.1f} s")
        failed |= g["signed_accepted"] != sent["signed"] or g["rejected"] != forged or g["lost"] != 0
    if n_logs:
        click.echo(f"\nfiles: {n_logs:,} corrupted variants of the sample logs through read_log ...")
        r = run_log_fuzz(n_logs, seed)
        o = r["outcomes"]
        click.echo(f"  read (some Tracks)   {o.get('tracks', 0):,}\n  clear error          {o.get('error', 0):,}\n"
                   f"  crash / traceback    {o.get('crash', 0):,}\n  seconds              {r['seconds']:.1f} "
                   f"({n_logs / max(r['seconds'], 1e-9):,.0f} files/s)\n  RSS growth MB        {r['rss_growth_mb']:.1f}")
        click.echo("  variants: " + ", ".join(f"{k} {v}" for k, v in sorted(r["kinds"].items())))
        click.echo("  reasons:")
        for text, count in sorted(r["reasons"].items(), key=lambda kv: -kv[1]):
            click.echo(f"    {count:>5}  {text}")
        for line in r["crashes"][:20]:
            click.echo(f"  CRASH {line}")
        failed |= bool(r["crashes"])
    if failed:
        sys.exit(1)
