"""The live monitor's evidence windows: the grid ``label`` uses, whatever pace the data arrive at.

Why: a vehicle's "since seen" verdict is the mean loss over its evidence
windows. When the live loop added its latest window at each refresh, the
windows it averaged depended on the wall clock: ``listen --replay`` at
``--speed 1`` averaged a window every 0.5 s of flight, at ``--speed 10`` one
every 5 s, and ``label`` one every half window from each span's start, so the
same file could get different final verdicts. Here the live evidence is cut
by :func:`mavclass.telemetry.windows.span_windows` on the label grid: windows
of ``seconds`` every ``EVIDENCE_HOP * seconds`` from the start of each common
span, each counted once, when the data after it (``CONTEXT_S``) are in or the
span has ended. The latest window still drives the live label.

State is a few spans per vehicle (bounded); the monitor forgets it with the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavclass.telemetry.windowbatch import WindowBatch
from mavclass.telemetry.windows import _CONTEXT_S, common_spans, span_points, span_windows

EVIDENCE_HOP = 0.5  # of a window: must equal labelling.DEFAULT_HOP (a test checks)
MAX_GAP_S = 1.0  # as build_windows' default
SPANS_KEPT = 4  # remembered spans per vehicle
MAX_PER_POLL = 4  # evidence windows built per vehicle per call (the rest wait for its next one)


@dataclass
class _Span:
    segment: int
    lo: float  # ms, the span's start: the grid origin
    hi: float  # ms, the latest end seen
    next: int = 0  # index of the next window to count (its start is next * step grid points)


class EvidenceGrid:
    """Which label-grid windows of each vehicle are complete and not counted yet."""

    def __init__(self, seconds: float, rate: float, hop: float = EVIDENCE_HOP) -> None:
        self.rate = float(rate)
        self.size = int(round(seconds * rate))
        self.step = max(1, int(round(seconds * hop * rate)))
        self.ctx = int(-(-_CONTEXT_S * rate // 1))  # ceil, as span_windows
        self._spans: dict[tuple[int, int], list[_Span]] = {}
        self._closed: set[tuple[int, int]] = set()  # vehicles whose spans the final pass has closed

    def forget(self, key: tuple[int, int]) -> None:
        self._spans.pop(key, None)
        self._closed.discard(key)

    def history_start(self, key: tuple[int, int]) -> float:
        """Vehicle-clock ms from which the next :meth:`due` needs the vehicle's data in its copy
        (-inf for a vehicle not seen yet: the grid starts at its span's start)."""
        spans = self._spans.get(key)
        if not spans:
            return -math.inf
        sp = spans[-1]
        # the window's context, and a second more: the spline needs 3 samples before the grid starts
        return sp.lo + (sp.next * self.step - self.ctx) * 1000.0 / self.rate - 1000.0

    def pending(self, key: tuple[int, int]) -> bool:
        """True until the last, forced pass has closed this vehicle's spans."""
        return key not in self._closed

    def due(self, key: tuple[int, int], track, final: bool = False, limit: int = MAX_PER_POLL) -> WindowBatch | None:
        """The grid windows of ``track`` (a copy of the vehicle's latest data) ready to count, or None.

        A span is closed when a later span follows it in the copy, or at the ``final`` pass; only then
        do its last windows (edge derivatives, as in ``label``) count.
        """
        spans = common_spans(track, MAX_GAP_S)
        if final:
            self._closed.add(key)
        if not spans:
            return None
        known = self._spans.setdefault(key, [])
        dt = 1000.0 / self.rate
        batches = []
        for i, (seg, lo, hi) in enumerate(spans):
            sp = next((s for s in known if s.segment == seg and s.lo - 1.0 <= lo <= s.hi + 1.0), None)
            if sp is None:
                sp = _Span(seg, lo, hi)
                known.append(sp)
                del known[:-SPANS_KEPT]
            sp.hi = max(sp.hi, hi)
            closed = final or i < len(spans) - 1
            n = span_points(sp.lo, hi, self.rate)
            first = []
            while len(first) < limit:
                a = sp.next * self.step
                if a + self.size > n or (not closed and a + self.size + self.ctx > n):
                    break
                sp.next += 1
                if lo > sp.lo + 1e-6 and not _has_lead(track, seg, sp.lo + max(a - self.ctx, 0) * dt):
                    continue  # its data left the copy (a consumer too slow): not the same window, skipped
                first.append(a)
            if first:
                batches.append(span_windows(track, seg, sp.lo, n, first, self.size, self.rate))
        if not batches:
            return None
        return batches[0] if len(batches) == 1 else WindowBatch.concat(batches)


def _has_lead(track, segment: int, t_ms: float, lead: int = 3) -> bool:
    """Both streams of the copy hold ``lead`` samples of ``segment`` at or before ``t_ms`` (what the
    spline of :func:`mavclass.telemetry.windows.resample_grid` takes before a grid's start)."""
    for stream in (track.position, track.attitude):
        t = stream.time_ms[stream.segment == segment]
        if int(np.searchsorted(t, t_ms, side="right")) < lead:
            return False
    return True
