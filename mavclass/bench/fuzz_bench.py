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
import struct
import tempfile
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from pathlib import Path

import click
import numpy as np

PNG_HEAD = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"
_ABSURD = (float("nan"), float("inf"), float("-inf"), 1e30, -1e30, 3.4e38)


class HostileTraffic:
    """Hostile MAVLink datagrams, drawn from a seeded generator.

    ``honest`` (optional) is a deque the honest sender appends its packets
    to; they come back duplicated, delayed (reordered) or bit-flipped.
    ``ids`` bounds the flood of (system, component) ids (up to 65536).
    """

    KINDS = ("random", "random_header", "truncated", "bitflip", "bad_crc", "absurd", "flood", "reboot",
             "duplicate", "reordered", "bad_signature", "other_message", "concatenated", "v1_flood")

    def __init__(self, seed: int = 0, honest: deque | None = None, ids: int = 65536,
                 honest_ids: frozenset[int] = frozenset()) -> None:
        from pymavlink.dialects.v10 import common as mavlink1
        from pymavlink.dialects.v20 import common as mavlink2

        self.rng = np.random.default_rng(seed)
        self.honest = honest
        self.ids = int(ids)
        self.honest_ids = honest_ids  # system ids never used by the flood (their Tracks must stay intact)
        self._m1, self._m2 = mavlink1, mavlink2
        self._mavs: dict[tuple[int, int, int], object] = {}
        self._clock: dict[tuple[int, int], int] = {}
        self.counts: Counter[str] = Counter()

    # ---- helpers -------------------------------------------------------------
    def _flood_id(self) -> tuple[int, int]:
        while True:
            k = int(self.rng.integers(self.ids))
            sysid, compid = k % 256, k // 256 % 256
            if sysid not in self.honest_ids:
                return sysid, compid

    def _mav(self, sysid: int, compid: int, v1: bool = False):
        key = (sysid, compid, int(v1))
        mav = self._mavs.get(key)
        if mav is None:
            if len(self._mavs) > 4096:
                self._mavs.clear()
            mod = self._m1 if v1 else self._m2
            mav = mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)
            self._mavs[key] = mav
        return mav

    def _valid(self, v1: bool | None = None, absurd: bool = False, sysid: int | None = None) -> bytes:
        r = self.rng
        if v1 is None:
            v1 = bool(r.integers(4) == 0)
        if sysid is None:
            sysid, compid = self._flood_id()
        else:
            compid = 1
        mav = self._mav(sysid, compid, v1)
        key = (sysid, compid)
        t = self._clock.get(key, int(r.integers(0, 2**31)))
        t = (t + int(r.integers(1, 100))) % (2**32)
        self._clock[key] = t
        if len(self._clock) > 100_000:
            self._clock.clear()
        vals = r.normal(0, 3, 6).tolist()
        if absurd:
            for i in r.choice(6, size=int(r.integers(1, 4)), replace=False):
                vals[int(i)] = _ABSURD[int(r.integers(len(_ABSURD)))]
        kind = int(r.integers(3))
        if kind == 0:
            msg = mav.attitude_encode(t, *vals)
        elif kind == 1:
            msg = mav.local_position_ned_encode(t, *vals)
        else:
            msg = mav.heartbeat_encode(int(r.integers(0, 50)), int(r.integers(0, 20)), 0, 0, 4)
        try:
            return msg.pack(mav)
        except (struct.error, OverflowError, ValueError):  # pymavlink cannot pack this value: send junk
            return bytes(r.integers(0, 256, 20, dtype=np.uint8))

    def _honest_packet(self) -> bytes | None:
        if not self.honest:
            return None
        try:
            return self.honest[int(self.rng.integers(len(self.honest)))]
        except IndexError:
            return None

    # ---- one datagram ----------------------------------------------------------
    def datagram(self, kind: str | None = None) -> bytes:
        """One hostile datagram of ``kind`` (default: drawn at random); counted in ``counts``."""
        r = self.rng
        if kind is None:
            kind = self.KINDS[int(r.integers(len(self.KINDS)))]
        self.counts[kind] += 1
        if kind == "random":
            return bytes(r.integers(0, 256, int(r.integers(1, 300)), dtype=np.uint8))
        if kind == "random_header":
            head = bytes([0xFD if r.integers(2) else 0xFE, int(r.integers(256)), int(r.integers(256))])
            return head + bytes(r.integers(0, 256, int(r.integers(0, 280)), dtype=np.uint8))
        if kind == "truncated":
            p = self._valid()
            return p[: int(r.integers(1, len(p)))]
        if kind == "bitflip":
            p = bytearray(self._honest_packet() or self._valid())
            for _ in range(int(r.integers(1, 4))):
                i = int(r.integers(len(p)))
                p[i] ^= 1 << int(r.integers(8))
            return bytes(p)
        if kind == "bad_crc":
            p = bytearray(self._honest_packet() or self._valid())
            p[-1] ^= int(r.integers(1, 256))
            return bytes(p)
        if kind == "absurd":
            return self._valid(absurd=True)
        if kind in ("flood", "v1_flood"):
            return self._valid(v1=kind == "v1_flood")
        if kind == "reboot":  # a flood id whose clock jumps back
            sysid, compid = self._flood_id()
            self._clock[(sysid, compid)] = int(r.integers(0, 5000))
            return self._valid(v1=False)
        if kind in ("duplicate", "reordered"):
            if self.honest:
                n = len(self.honest)
                idx = -1 if kind == "duplicate" or n < 2 else -int(r.integers(2, min(n, 10) + 1))
                try:
                    return self.honest[idx]
                except IndexError:
                    pass
            return self._valid()
        if kind == "bad_signature":
            p = bytearray(self._valid(v1=False))
            p[2] |= 0x01  # claims to be signed
            return bytes(p) + bytes(r.integers(0, 256, 13, dtype=np.uint8))
        if kind == "other_message":
            sysid, compid = self._flood_id()
            mav = self._mav(sysid, compid)
            return mav.sys_status_encode(*(int(x) for x in r.integers(0, 100, 13))).pack(mav)
        # concatenated: valid and garbage packets glued in one datagram
        parts = [self._valid() if r.integers(2) else bytes(r.integers(0, 256, int(r.integers(1, 40)), dtype=np.uint8))
                 for _ in range(int(r.integers(2, 6)))]
        return b"".join(parts)

    def pool(self, n: int) -> list[bytes]:
        """n datagrams (pre-generated, so sending is not limited by generation)."""
        return [self.datagram() for _ in range(n)]


# ---------------------------------------------------------------------------
# corrupted logs


def corrupt_log(data: bytes, rng: np.random.Generator, kind: str | None = None) -> tuple[str, bytes]:
    """A corrupted variant of a log's bytes: (kind, bytes)."""
    kinds = ("empty", "truncate", "bitflip", "overwrite", "png", "huge_timestamp", "zero_message",
             "duplicate_chunk", "zeros", "head_only", "random")
    if kind is None:
        kind = kinds[int(rng.integers(len(kinds)))]
    n = len(data)
    if kind == "empty":
        return kind, b""
    if kind == "truncate":
        return kind, data[: int(rng.integers(0, max(1, n)))]
    if kind == "bitflip":
        b = bytearray(data)
        for _ in range(int(rng.integers(1, 64))):
            i = int(rng.integers(n))
            b[i] ^= 1 << int(rng.integers(8))
        return kind, bytes(b)
    if kind == "overwrite":
        b = bytearray(data)
        a = int(rng.integers(n))
        k = int(rng.integers(1, 2000))
        b[a:a + k] = bytes(rng.integers(0, 256, len(b[a:a + k]), dtype=np.uint8))
        return kind, bytes(b)
    if kind == "png":
        return kind, PNG_HEAD + data[:2000]
    if kind == "huge_timestamp":
        b = bytearray(data)
        if data[:2] == b"\xa3\x95":  # DataFlash: scribble 0xFF over stretches (TimeUS fields among them)
            for _ in range(int(rng.integers(1, 50))):
                a = int(rng.integers(n))
                b[a:a + 8] = b"\xff" * len(b[a:a + 8])
        else:  # tlog: every record stamp after the first few set to the far future
            b[:8] = b"\xff" * 8
        return kind, bytes(b)
    if kind == "zero_message":
        return kind, bytes(8) + b"\x00" * int(rng.integers(0, 64))
    if kind == "duplicate_chunk":
        a = int(rng.integers(n))
        k = int(rng.integers(1, 5000))
        return kind, data[:a + k] + data[a:a + k] * int(rng.integers(1, 4)) + data[a + k:]
    if kind == "zeros":
        b = bytearray(data)
        a = int(rng.integers(n))
        b[a:] = bytes(len(b[a:]))
        return kind, bytes(b)
    if kind == "head_only":
        return kind, data[: int(rng.integers(1, 64))]
    return kind, bytes(rng.integers(0, 256, int(rng.integers(1, 4000)), dtype=np.uint8))


def read_outcome(path: str | os.PathLike) -> tuple[str, str]:
    """("tracks", summary) or ("error", one-line reason) for a file, or ("crash", traceback line) on any other
    exception: the contract of ``read_log``."""
    from ..telemetry.tlog import TelemetryFileError, read_log

    try:
        tracks = read_log(path)
    except TelemetryFileError as exc:
        text = str(exc)
        if "\n" in text or not text:
            return "crash", f"TelemetryFileError message not one line: {text!r}"
        return "error", text
    except Exception as exc:  # noqa: BLE001 - this is what the fuzz looks for
        return "crash", f"{type(exc).__name__}: {exc}"
    n = sum(len(t.position) + len(t.attitude) for t in tracks.values())
    return "tracks", f"{len(tracks)} track(s), {n} samples"


def sample_logs(folder: str | os.PathLike | None = None) -> list[Path]:
    """The sample .tlog / .bin logs shipped in logs/."""
    root = Path(folder) if folder else Path(__file__).resolve().parents[2] / "logs"
    return sorted(p for p in root.iterdir() if p.suffix in (".tlog", ".bin"))


# ---------------------------------------------------------------------------
# the benchmark


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def clean_reception(sent: list[tuple[float, bytes]]) -> dict:
    """The Tracks a LiveLink builds from exactly these (wall time, packet) datagrams, with nothing else."""
    from ..telemetry.live import LiveLink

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

    from sim.mavlink.fleet import fly_fleet
    from sim.mavlink.streamer import stream_vehicles

    from ..telemetry.live import LiveLink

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
    from ..model.classifier import Classifier
    from ..telemetry.windows import build_windows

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


def run_fill(packets: int, vehicles: int = 256) -> dict:
    """Worst case for memory: ``packets`` valid samples round-robin from ``vehicles`` ids (each one passes
    every check and stays in the table), fed straight into a link; RSS growth of this process."""
    from pymavlink.dialects.v20 import common as mavlink2

    from ..telemetry.live import LiveLink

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

    from ..telemetry.live import LiveLink
    from ..telemetry.signing import enable_signing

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
