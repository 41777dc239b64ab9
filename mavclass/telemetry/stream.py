"""Stream: one time-stamped telemetry stream of 6 float32 values, checked, segmented and bounded.

The checks and drop reasons are listed in :mod:`mavclass.telemetry.track`; the
clock logic (reboots, strays) is :class:`mavclass.telemetry.clock.StreamClock`.
Appends are cheap: single samples are staged in a small list of tuples and
checked and copied into the numpy buffers in blocks (vectorised); the
buffers grow by doubling up to the cap, or act as a ring for live links.
"""

from __future__ import annotations

from array import array

import numpy as np

from mavclass.telemetry.clock import (
    JUMP_REVOKE_SAMPLES,
    LATE_AHEAD_MAX,
    LATE_RUN,
    REBOOT_CONFIRM_MS,
    REBOOT_TOLERANCE_MS,
    StreamClock,
)

__all__ = ["Stream", "position_stream", "attitude_stream", "JUMP_REVOKE_SAMPLES", "LATE_AHEAD_MAX", "LATE_RUN",
           "REBOOT_CONFIRM_MS", "REBOOT_TOLERANCE_MS"]

MAX_TIME_MS = float(2**32)
POSITION_LIMIT_M = 1e6
VELOCITY_LIMIT_MS = 500.0
ANGLE_LIMIT_RAD = 2.0 * np.pi + 0.01
RATE_LIMIT_RADS = 100.0

FILE_CAPACITY = 2_000_000
"""Default cap of samples per stream for Tracks read from files."""

LIVE_CAPACITY = 4096
"""Default ring length per stream for live Tracks (164 s at 25 Hz, 41 s at 100 Hz)."""

_STAGE = 1024  # staged single samples before a vectorised flush
_INITIAL = 256  # initial rows of a buffer

POSITION_FIELDS = ("x", "y", "z", "vx", "vy", "vz")
ATTITUDE_FIELDS = ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")

_POSITION_LIMITS = (
    (slice(0, 3), POSITION_LIMIT_M, "position_range"),
    (slice(3, 6), VELOCITY_LIMIT_MS, "velocity_range"),
)
_ATTITUDE_LIMITS = (
    (slice(0, 3), ANGLE_LIMIT_RAD, "angle_range"),
    (slice(3, 6), RATE_LIMIT_RADS, "rate_range"),
)


class Stream(StreamClock):
    """One time-stamped stream of 6 float32 values, with segments at reboots and a bounded buffer.

    ``ring=True`` keeps the last ``capacity`` samples (live); otherwise
    samples beyond ``capacity`` are dropped and counted (files).
    """

    def __init__(self, limits: tuple, capacity: int = FILE_CAPACITY, ring: bool = False) -> None:
        if capacity < 1:
            raise ValueError("stream capacity must be at least 1")
        self._limits = limits
        self.capacity = int(capacity)
        self.ring = bool(ring)
        self._time = np.empty(0, np.float64)
        self._values = np.empty((0, 6), np.float32)
        self._segment = np.empty(0, np.int32)
        self._start = 0  # first valid row (ring compaction)
        self._end = 0  # one past the last valid row
        # staged samples, flat (7 doubles each: 56 bytes, not the ~290 of a tuple of Python floats)
        self._stage = array("d")
        self._carry_t: np.ndarray | None = None  # an unconfirmed reboot sample (see _order)
        self._carry_v: np.ndarray | None = None
        self._stage_len = 7 * _STAGE
        self.last_time = -np.inf  # last accepted time (ms) of the current segment
        self.current_segment = 0
        self._anchor: float | None = None  # last time before a confirmed jump that can still be revoked
        self._anchor_back = False  # that jump went back (started a segment)
        self._young = 0  # samples accepted on the jumped clock so far
        self._unstore = 0  # stored samples of a revoked jump (or strays ahead of a late run), to remove
        self._hist: list[float] = []  # times of the latest accepted samples (see _order)
        self._late_run: list[float] = []  # times of the current run of late samples
        self.received = 0  # samples offered
        self.accepted = 0  # samples stored (including those a ring later forgot)
        self.dropped: dict[str, int] = {}

    # ---- appending -------------------------------------------------------
    def push(self, t_ms: float, v0: float, v1: float, v2: float, v3: float, v4: float, v5: float) -> None:
        """Stage one sample; it is checked and stored with the next block."""
        stage = self._stage
        stage.extend((t_ms, v0, v1, v2, v3, v4, v5))
        if len(stage) >= self._stage_len:
            self.flush()

    def push_rows(self, rows: np.ndarray) -> None:
        """Stage (k, 7) rows (time, six values) exactly as k calls of :meth:`push` would: checked in the
        same blocks, so the stored samples and drop counts do not depend on how the rows came."""
        rows = np.ascontiguousarray(rows, dtype=np.float64).reshape(-1, 7)
        i, k = 0, rows.shape[0]
        while i < k:
            part = rows[i:i + max(1, (self._stage_len - len(self._stage)) // 7)]
            self._stage.frombytes(part.tobytes())
            i += part.shape[0]
            if len(self._stage) >= self._stage_len:
                self.flush()

    @property
    def stage(self) -> int:
        """Samples staged before a vectorised check (live links use fewer than files)."""
        return self._stage_len // 7

    @stage.setter
    def stage(self, n: int) -> None:
        self._stage_len = 7 * max(1, int(n))

    def _take_stage(self) -> np.ndarray:
        """The staged samples as a (k, 7) array (time, 6 values); the stage starts empty again."""
        staged, self._stage = self._stage, array("d")
        return np.frombuffer(staged, dtype=np.float64).reshape(-1, 7)

    def flush(self) -> None:
        """Check and store the staged samples."""
        if self._stage:
            block = self._take_stage()
            self.extend(block[:, 0], block[:, 1:])

    def extend(self, t_ms: np.ndarray, values: np.ndarray) -> None:
        """Check and store a block of samples (times in ms since boot, values (k, 6))."""
        t = np.asarray(t_ms, dtype=np.float64).reshape(-1)
        v = np.asarray(values, dtype=np.float64).reshape(-1, 6)
        if t.shape[0] != v.shape[0]:
            raise ValueError(f"{t.shape[0]} times for {v.shape[0]} value rows")
        if self._stage:  # keep arrival order
            block = self._take_stage()
            t = np.concatenate([block[:, 0], t])
            v = np.concatenate([block[:, 1:], v])
        if self._carry_t is not None:  # a reboot candidate waiting for its next sample
            t = np.concatenate([self._carry_t, t])
            v = np.concatenate([self._carry_v, v])
            self._carry_t = self._carry_v = None
        k = t.shape[0]
        if k == 0:
            return
        self.received += k
        keep = np.isfinite(t) & np.isfinite(v).all(axis=1)
        self._count("non_finite", k - int(keep.sum()))
        bad = keep & ((t < 0) | (t >= MAX_TIME_MS))
        self._count("time_range", int(bad.sum()))
        keep &= ~bad
        with np.errstate(invalid="ignore"):
            for cols, limit, reason in self._limits:
                bad = keep & (np.abs(v[:, cols]) > limit).any(axis=1)
                self._count(reason, int(bad.sum()))
                keep &= ~bad
        if not keep.all():
            t, v = t[keep], v[keep]
        if t.shape[0] == 0:
            return
        seg = self._order(t)
        if self._unstore:
            self._revoke_stored()
        undecided = seg == -2
        if undecided.any():  # kept aside, checked again with the next samples
            self._carry_t, self._carry_v = t[undecided], v[undecided]
            self.received -= int(undecided.sum())
        ok = seg >= 0
        if not ok.all():
            t, v, seg = t[ok], v[ok], seg[ok]
        if t.shape[0]:
            self._store(t, v, seg)

    def _revoke_stored(self) -> None:
        """Remove the stored samples of a revoked clock jump (the newest rows), counted as stray_time."""
        m = min(self._unstore, self._end - self._start)
        self._unstore = 0
        if m > 0:
            self._end -= m
            self.accepted -= m
            self._count("stray_time", m)

    def _store(self, t: np.ndarray, v: np.ndarray, seg: np.ndarray) -> None:
        k = t.shape[0]
        n = self._end - self._start
        if self.ring:
            if k >= self.capacity:
                t, v, seg = t[-self.capacity:], v[-self.capacity:], seg[-self.capacity:]
                self.accepted += k - self.capacity
                k = self.capacity
                self._start = self._end = 0
                n = 0
            elif n + k > self.capacity:  # forget the oldest
                self._start += n + k - self.capacity
                n = self.capacity - k
        else:
            room = self.capacity - n
            if k > room:
                self._count("capacity", k - room)
                t, v, seg = t[:room], v[:room], seg[:room]
                k = room
                if k == 0:
                    return
        self._reserve(k)
        e = self._end
        self._time[e:e + k] = t
        self._values[e:e + k] = v
        self._segment[e:e + k] = seg
        self._end = e + k
        self.accepted += k

    def _reserve(self, k: int) -> None:
        """Room for k more rows at the end: compact a ring, or grow by doubling."""
        size = self._time.shape[0]
        if self._end + k <= size:
            return
        n = self._end - self._start
        # a ring keeps some slack so compaction (a copy of the rows) happens once per capacity/8 appends
        limit = self.capacity + max(_INITIAL, self.capacity // 8) if self.ring else self.capacity
        want = min(max(_INITIAL, (n + k) * 3 // 2), limit)  # grow by half: bounded slack for many streams
        if want < n + k:
            want = n + k
        if want <= size and self._start > 0:  # compact in place
            s = self._start
            self._time[:n] = self._time[s:s + n]
            self._values[:n] = self._values[s:s + n]
            self._segment[:n] = self._segment[s:s + n]
        else:
            s = self._start
            time = np.empty(max(want, size), np.float64)
            values = np.empty((max(want, size), 6), np.float32)
            segment = np.empty(max(want, size), np.int32)
            time[:n] = self._time[s:s + n]
            values[:n] = self._values[s:s + n]
            segment[:n] = self._segment[s:s + n]
            self._time, self._values, self._segment = time, values, segment
        self._start, self._end = 0, n

    def _count(self, reason: str, n: int) -> None:
        if n:
            self.dropped[reason] = self.dropped.get(reason, 0) + n

    # ---- reading ---------------------------------------------------------
    @property
    def time_ms(self) -> np.ndarray:
        """(n,) float64 ms since boot (a view; copy before keeping it across appends)."""
        self.flush()
        return self._time[self._start:self._end]

    @property
    def values(self) -> np.ndarray:
        """(n, 6) float32 values as MAVLink carries them."""
        self.flush()
        return self._values[self._start:self._end]

    @property
    def segment(self) -> np.ndarray:
        """(n,) int32 segment index: the number of reboots seen before each sample."""
        self.flush()
        return self._segment[self._start:self._end]

    def __len__(self) -> int:
        return self._end - self._start + len(self._stage) // 7

    def copy(self, last_ms: float | None = None) -> Stream:
        """An independent copy, optionally only the samples of the last ``last_ms`` ms."""
        self.flush()
        out = Stream(self._limits, self.capacity, self.ring)
        s, e = self._start, self._end
        if last_ms is not None and e > s:
            # time is ordered only inside a segment: keep the last segment's recent samples
            s = s + int(np.searchsorted(self._segment[s:e], self._segment[e - 1], side="left"))
            s = s + int(np.searchsorted(self._time[s:e], self._time[e - 1] - last_ms, side="left"))
        out._time = self._time[s:e].copy()
        out._values = self._values[s:e].copy()
        out._segment = self._segment[s:e].copy()
        out._start, out._end = 0, e - s
        out.last_time, out.current_segment = self.last_time, self.current_segment
        out._anchor, out._anchor_back, out._young = self._anchor, self._anchor_back, self._young
        out._hist, out._late_run = list(self._hist), list(self._late_run)
        if self._carry_t is not None:
            out._carry_t, out._carry_v = self._carry_t.copy(), self._carry_v.copy()
        out.received, out.accepted, out.dropped = self.received, self.accepted, dict(self.dropped)
        return out


def position_stream(capacity: int = FILE_CAPACITY, ring: bool = False) -> Stream:
    """A LOCAL_POSITION_NED stream (x, y, z m; vx, vy, vz m/s)."""
    return Stream(_POSITION_LIMITS, capacity, ring)


def attitude_stream(capacity: int = FILE_CAPACITY, ring: bool = False) -> Stream:
    """An ATTITUDE stream (roll, pitch, yaw rad; body rates rad/s)."""
    return Stream(_ATTITUDE_LIMITS, capacity, ring)
