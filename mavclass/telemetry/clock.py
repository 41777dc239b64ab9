"""The clock of one telemetry stream: reboots, gaps, late, duplicate and stray samples (``Stream._order``).

Time going back by more than :data:`REBOOT_TOLERANCE_MS`, confirmed by the
next sample, is a reboot (a forward jump, once confirmed, is a gap the
window builder splits at): the stream starts a new segment and nothing is
ever differenced across it. A single sample off the stream's clock that the
next one does not confirm is a stray (a delayed or spoofed packet). The
storage of the samples is :class:`mavclass.telemetry.stream.Stream`, which
inherits this.
"""

from __future__ import annotations

import numpy as np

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


class StreamClock:
    """Segments of arriving samples (the state lives on the Stream: last time, segment, jump anchor)."""

    last_time: float
    current_segment: int
    _anchor: float | None
    _anchor_back: bool
    _young: int
    _hist: list[float]
    _late_run: list[float]
    _unstore: int

    def _count(self, reason: str, n: int) -> None:  # pragma: no cover - Stream defines it
        raise NotImplementedError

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
