"""Hostile inputs for the fuzz benchmark and tests: MAVLink datagrams an attacker or a broken radio
sends (:class:`HostileTraffic`) and corrupted log files (:func:`corrupt_log`), with the outcome a
reader must give them (:func:`read_outcome`)."""

from __future__ import annotations

import os
import struct
from collections import Counter, deque
from pathlib import Path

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
    from mavclass.telemetry.tlog import TelemetryFileError, read_log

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


