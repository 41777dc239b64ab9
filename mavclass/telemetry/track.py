"""Track: one vehicle's telemetry as bounded numpy arrays, the two MAVLink streams kept apart.

A vehicle sends LOCAL_POSITION_NED (x, y, z, vx, vy, vz) and ATTITUDE (roll,
pitch, yaw, rollspeed, pitchspeed, yawspeed) at their own rates, each stamped
with ``time_boot_ms``. They are never aligned here; the window builder
(:mod:`mavclass.telemetry.windows`) resamples them onto one grid.

Every sample passes the same checks whatever its source (live link, .tlog,
.bin, simulator fast path), and a rejected sample is counted by reason, never
raised:

- ``non_finite``: NaN or Inf in the time or any value;
- ``time_range``: negative time or beyond the uint32 ``time_boot_ms`` range;
- ``position_range`` / ``velocity_range`` / ``angle_range`` / ``rate_range``:
  physically absurd values (limits below);
- ``duplicate``: same timestamp as the last accepted sample of the stream;
- ``reordered``: older than the last accepted sample by at most
  :data:`REBOOT_TOLERANCE_MS` (dropped, not inserted: windows resample anyway);
- ``stray_time``: a single sample more than the tolerance in the past or
  future of the stream's clock that the next sample does not confirm (a
  delayed or spoofed packet); a short run on another clock that the old
  clock then continues (a clock jump revoked); up to
  :data:`LATE_AHEAD_MAX` samples accepted just ahead of a run of
  :data:`LATE_RUN` late ones (a packet forged a little in the future);
- ``capacity``: a file stream beyond its cap (the ring of a live Track
  forgets its oldest samples instead, which is not a drop).

Time going back by more than :data:`REBOOT_TOLERANCE_MS`, confirmed by the
next sample, is a reboot (a forward jump, once confirmed, is a gap the
window builder splits at): the stream starts a new segment (``segment``
counts reboots per stream; the window builder pairs the two streams'
segments by index) and nothing is ever differenced across it.

Appends are cheap: single samples are staged in a small list of tuples and
checked and copied into the numpy buffers in blocks (vectorised); the
buffers grow by doubling up to the cap, or act as a ring for live links.
"""

from __future__ import annotations

import time as _time
from array import array
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .status import StatusSeries

REBOOT_TOLERANCE_MS = 1000.0
"""Time going back by more than this (ms) is a reboot; less is a late (reordered) packet."""
REBOOT_CONFIRM_MS = 5000.0
"""A reboot is confirmed by a next sample at most this much later on the new clock."""
JUMP_REVOKE_SAMPLES = 64
"""A confirmed clock jump is revoked if the old clock goes on within this many samples (see Stream._order)."""
LATE_RUN = 3
"""This many late (reordered) samples in a row, new and increasing, unmask the strays accepted ahead of them."""
LATE_AHEAD_MAX = 4
"""At most this many accepted samples are dropped as strays ahead of a late run."""

MAX_TIME_MS = float(2**32)
POSITION_LIMIT_M = 1e6
VELOCITY_LIMIT_MS = 500.0
ANGLE_LIMIT_RAD = 2.0 * np.pi + 0.01
RATE_LIMIT_RADS = 100.0

TRACKED_PARAMETERS = frozenset({"Q_ENABLE"})
"""Vehicle parameters a Track keeps (Q_ENABLE = 1: an ArduPlane quadplane, declared "vtol")."""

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


class Stream:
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

    def _order(self, t: np.ndarray) -> np.ndarray:
        """Segment of each sample in arrival order; -1 for dropped samples, -2 for a jump not yet confirmed.

        A jump of the clock by more than :data:`REBOOT_TOLERANCE_MS` (back: a
        reboot; forward: a gap) counts only once the next sample continues
        the new clock (within :data:`REBOOT_CONFIRM_MS`). If the old clock
        goes on instead, the jumped sample was a stray (a delayed or spoofed
        packet) and is dropped as ``stray_time``: one bad packet must not
        split a stream into segments its other stream lacks.

        A confirmed jump is still revoked if, within the next
        :data:`JUMP_REVOKE_SAMPLES` samples, the old clock goes on (a sample
        within the tolerance after the last one before the jump): a few
        replayed old packets, or forged future ones, in a row are not a reboot.
        The samples of the revoked clock are dropped as ``stray_time``
        (removed from the buffer if already stored). A real reboot is never
        revoked: its old clock does not go on.

        Likewise :data:`LATE_RUN` late samples in a row, increasing and with
        times no accepted sample has (so not replays), show that the few
        samples accepted ahead of them (at most :data:`LATE_AHEAD_MAX`) were
        strays within the tolerance: those are dropped as ``stray_time`` and
        the run's samples still in this block are kept. One such forged packet
        then costs the stream a few samples, not a second of them.
        """
        tol, confirm = REBOOT_TOLERANCE_MS, REBOOT_CONFIRM_MS
        d = np.diff(t) if self.last_time == -np.inf else np.diff(t, prepend=self.last_time)
        if ((d > 0) & (d <= tol)).all() and (self._anchor is None or not (
                (t > self._anchor) & (t <= self._anchor + tol)).any()):
            self.last_time = float(t[-1])  # the common case: regular, increasing
            if self._anchor is not None:
                self._young += t.shape[0]
                if self._young >= JUMP_REVOKE_SAMPLES:
                    self._anchor = None
            else:
                self._hist = (self._hist + t[-LATE_AHEAD_MAX - 1:].tolist())[-LATE_AHEAD_MAX - 1:]
            self._late_run = []
            return np.full(t.shape[0], self.current_segment, np.int32)
        seg = np.empty(t.shape[0], np.int32)
        last, cur = self.last_time, self.current_segment
        anchor, anchor_back, young = self._anchor, self._anchor_back, self._young
        young_idx: list[int] = []  # this block's samples on the clock a revocable jump started
        # (time, index in this block or -1 if stored) of the latest accepted samples, and of a run of late ones
        hist: list[tuple[float, int]] = [(h, -1) for h in self._hist]
        run: list[tuple[float, int]] = [(h, -1) for h in self._late_run]
        dup = late = stray = 0
        pend = -1  # index of a jumped sample waiting for confirmation
        new = 0.0  # its time
        back = False  # jumped back (a reboot) rather than forward (a gap)
        for i, ti in enumerate(t.tolist()):
            if anchor is not None and anchor < ti <= anchor + tol:  # the old clock goes on: revoke the jump
                for j in young_idx:
                    seg[j] = -1
                stray += len(young_idx)
                self._unstore += young - len(young_idx)
                if pend >= 0:
                    seg[pend] = -1
                    stray += 1
                    pend = -1
                if anchor_back:
                    cur -= 1
                last = ti
                seg[i] = cur
                anchor, young, young_idx = None, 0, []
                hist, run = [(ti, i)], []
                continue
            if pend >= 0:
                if new < ti <= new + confirm and (not back or ti < last - tol):
                    if back:
                        cur += 1
                    seg[pend] = seg[i] = cur
                    anchor, anchor_back, young, young_idx = last, back, 2, [pend, i]
                    hist, run = [], []
                    last = ti
                    pend = -1
                    continue
                if ti == new:
                    seg[i] = -1
                    dup += 1
                    continue
                if back and last - tol <= ti <= last:  # a late packet of the old clock
                    seg[i] = -1
                    late += 1
                    continue
                seg[pend] = -1  # neither clock continues the jump: it was a stray
                stray += 1
                pend = -1
            if ti > last:
                if ti > last + tol and last != -np.inf:
                    pend, new, back = i, ti, False
                else:
                    last = ti
                    seg[i] = cur
                    run = []
                    if anchor is not None:
                        young += 1
                        young_idx.append(i)
                        if young >= JUMP_REVOKE_SAMPLES:
                            anchor, young_idx = None, []
                    else:
                        hist.append((ti, i))
                        if len(hist) > LATE_AHEAD_MAX + 1:
                            del hist[0]
            elif ti < last - tol:
                pend, new, back = i, ti, True
            else:
                seg[i] = -1
                if ti == last:
                    dup += 1
                    continue
                late += 1
                if anchor is not None or not hist:
                    continue
                # a run of late samples, each new (no accepted sample has its time) and increasing, means
                # the few accepted samples ahead of them were strays (a forged or delayed packet within
                # the tolerance): drop those, keep the run's samples of this block
                run = [*run, (ti, i)] if run and ti > run[-1][0] else [(ti, i)]
                if any(ti == h for h, _ in hist):
                    run = []
                    continue
                if len(run) < LATE_RUN:
                    continue
                first = run[0][0]
                ahead = [h for h in hist if h[0] > first]
                if not 1 <= len(ahead) <= LATE_AHEAD_MAX or len(ahead) == len(hist):
                    continue
                for _, j in ahead:
                    if j >= 0:
                        seg[j] = -1
                        stray += 1
                    else:
                        self._unstore += 1  # removed and counted after this pass
                hist = [h for h in hist if h[0] <= first]
                for tr, j in run:
                    if j >= 0:
                        seg[j] = cur
                        late -= 1
                        hist.append((tr, j))
                last = run[-1][0]
                run = []
        if pend >= 0:
            seg[pend] = -2  # decided by the next sample
        self.last_time, self.current_segment = last, cur
        self._anchor, self._anchor_back, self._young = anchor, anchor_back, young
        self._hist = [h for h, _ in hist][-LATE_AHEAD_MAX - 1:]
        self._late_run = [h for h, _ in run]
        self._count("duplicate", dup)
        self._count("reordered", late)
        self._count("stray_time", stray)
        return seg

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


@dataclass
class Track:
    """One vehicle, keyed (system id, component id): its two telemetry streams and what it declares.

    ``mav_type`` / ``autopilot`` come from the latest HEARTBEAT of the
    vehicle's autopilot (or a log's firmware text, see ``declared``);
    ``declared`` keeps the specific name ("hexarotor", "quadplane"),
    ``declared_class`` its class ("quadcopter", "fixed-wing", "helicopter",
    "vtol"); they are reported beside the observed class, never used to
    classify. ``status`` holds what the vehicle reports about itself (armed,
    landed, GPS fix, estimator health: :mod:`mavclass.telemetry.status`),
    ``position_source`` the message the position stream came from, and
    ``parameters`` the few parameters that refine the declaration (Q_ENABLE).
    """

    key: tuple[int, int] = (0, 0)
    capacity: int = FILE_CAPACITY
    ring: bool = False
    position: Stream = field(default=None)  # type: ignore[assignment]
    attitude: Stream = field(default=None)  # type: ignore[assignment]
    mav_type: int | None = None
    autopilot: int | None = None
    declared: str | None = None  # declared class or kind name (mavclass.telemetry.declared)
    message_counts: dict[str, int] = field(default_factory=dict)
    first_seen: float | None = None  # wall time (s since epoch) of the first message
    last_seen: float | None = None  # wall time of the latest message
    source: str = ""  # where the track came from (file path, connection string)
    address: object = None  # live UDP: the (host, port) its packets come from, where replies go
    status: StatusSeries = field(default=None)  # type: ignore[assignment]  # armed, landed, fix... (status.py)
    position_source: str = ""  # what fed the position stream: LOCAL_POSITION_NED, GLOBAL_POSITION_INT, XKF1, POS, GPS...
    parameters: dict[str, float] = field(default_factory=dict)  # the few that refine the declaration (TRACKED_PARAMETERS)
    route: Any = field(default=None, repr=False, compare=False)  # a reader's routing state (routing.py); never copied

    def __post_init__(self) -> None:
        if self.position is None:
            self.position = position_stream(self.capacity, self.ring)
        if self.attitude is None:
            self.attitude = attitude_stream(self.capacity, self.ring)
        if self.status is None:
            self.status = StatusSeries(ring=self.ring)

    # ---- feeding -----------------------------------------------------------
    def seen(self, msg_type: str, wall_time: float | None = None, n: int = 1) -> None:
        """Count a message and note the wall time it arrived (now if not given)."""
        self.message_counts[msg_type] = self.message_counts.get(msg_type, 0) + n
        t = _time.time() if wall_time is None else wall_time
        if self.first_seen is None:
            self.first_seen = t
        self.last_seen = t

    def set_heartbeat(self, mav_type: int, autopilot: int | None = None) -> None:
        """Record the declared MAV_TYPE (and autopilot) of the latest HEARTBEAT."""
        from .declared import declared_name

        self.mav_type = int(mav_type)
        self.autopilot = None if autopilot is None else int(autopilot)
        self.declared = declared_name(self.mav_type, self.parameters)

    def set_parameter(self, name: str, value: float) -> None:
        """Note a vehicle parameter that refines what it declares (only :data:`TRACKED_PARAMETERS`:
        a hostile stream of PARAM_VALUEs cannot grow the Track)."""
        if name not in TRACKED_PARAMETERS:
            return
        try:
            v = float(value)
        except (TypeError, ValueError):
            return
        if v != v:  # NaN
            return
        self.parameters[name] = v
        if self.mav_type is not None:
            from .declared import declared_name

            self.declared = declared_name(self.mav_type, self.parameters)

    # ---- reading -----------------------------------------------------------
    @property
    def declared_class(self) -> str | None:
        """The class of what the vehicle declares: "quadcopter" (any multirotor), "fixed-wing",
        "helicopter", "vtol", or None (see :func:`mavclass.telemetry.declared.declared_class`)."""
        from .declared import declared_class

        return declared_class(self.declared if self.declared is not None else self.mav_type)

    @property
    def dropped(self) -> dict[str, int]:
        """Dropped samples by reason, both streams together."""
        out: dict[str, int] = {}
        for s in (self.position, self.attitude):
            s.flush()
            for k, v in s.dropped.items():
                out[k] = out.get(k, 0) + v
        return out

    def rates(self) -> dict[str, float]:
        """Mean received rates (Hz) of both streams, from ``time_boot_ms`` of the latest segment."""
        out = {}
        for name, s in (("position", self.position), ("attitude", self.attitude)):
            t, seg = s.time_ms, s.segment
            if t.shape[0] >= 2:
                t = t[seg == seg[-1]]
            out[name] = float((t.shape[0] - 1) / ((t[-1] - t[0]) / 1000.0)) if t.shape[0] >= 2 and t[-1] > t[0] else 0.0
        return out

    def segments(self) -> list[int]:
        """Segment indices present in both streams (a window never spans two)."""
        return sorted(set(np.unique(self.position.segment).tolist()) & set(np.unique(self.attitude.segment).tolist()))

    def duration(self) -> float:
        """Seconds of telemetry in both streams (sum over segments of the common span)."""
        total = 0.0
        for k in self.segments():
            pt = self.position.time_ms[self.position.segment == k]
            at = self.attitude.time_ms[self.attitude.segment == k]
            total += max(0.0, (min(pt[-1], at[-1]) - max(pt[0], at[0])) / 1000.0)
        return total

    def copy(self, last_seconds: float | None = None) -> Track:
        """An independent copy (a consumer's snapshot), optionally only the last seconds."""
        last_ms = None if last_seconds is None else 1000.0 * last_seconds
        return Track(
            key=self.key, capacity=self.capacity, ring=self.ring,
            position=self.position.copy(last_ms), attitude=self.attitude.copy(last_ms),
            mav_type=self.mav_type, autopilot=self.autopilot, declared=self.declared,
            message_counts=dict(self.message_counts), first_seen=self.first_seen,
            last_seen=self.last_seen, source=self.source, address=self.address,
            status=self.status.copy(), position_source=self.position_source,
            parameters=dict(self.parameters),
        )

    def summary(self) -> dict:
        """Plain-data description (JSON-friendly) of the track without its arrays."""
        return {
            "system_id": self.key[0], "component_id": self.key[1],
            "mav_type": self.mav_type, "autopilot": self.autopilot, "declared": self.declared,
            "declared_class": self.declared_class, "position_source": self.position_source,
            "status_fields": self.status.fields(),
            "position_samples": len(self.position), "attitude_samples": len(self.attitude),
            "segments": len(self.segments()), "rates_hz": self.rates(),
            "messages": dict(self.message_counts), "dropped": self.dropped,
            "last_seen": self.last_seen, "source": self.source,
        }

    @classmethod
    def from_arrays(
        cls,
        position_time_ms: np.ndarray,
        position: np.ndarray,
        attitude_time_ms: np.ndarray,
        attitude: np.ndarray,
        key: tuple[int, int] = (1, 1),
        mav_type: int | None = None,
        autopilot: int | None = None,
        capacity: int = FILE_CAPACITY,
        ring: bool = False,
        source: str = "",
    ) -> Track:
        """A Track straight from arrays (fast path, tests); samples pass the same checks as packets."""
        tr = cls(key=key, capacity=capacity, ring=ring, source=source)
        tr.position.extend(position_time_ms, position)
        tr.attitude.extend(attitude_time_ms, attitude)
        tr.message_counts["LOCAL_POSITION_NED"] = int(np.asarray(position_time_ms).size)
        tr.message_counts["ATTITUDE"] = int(np.asarray(attitude_time_ms).size)
        if mav_type is not None:
            tr.set_heartbeat(mav_type, autopilot)
        return tr


def total_dropped(tracks: Iterable[Track]) -> dict[str, int]:
    """Dropped samples by reason over several tracks."""
    out: dict[str, int] = {}
    for tr in tracks:
        for k, v in tr.dropped.items():
            out[k] = out.get(k, 0) + v
    return out
