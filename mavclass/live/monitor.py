"""The live classification loop: LiveLink snapshot -> latest window per vehicle -> one batched
classify call -> a :class:`VehicleStatus` per vehicle, for the table and for JSON lines.

The latest window gives the live label; the vehicle's "since seen" verdict is built from
label's window grid (:mod:`mavclass.live.evidence`), classified in the same call, so it does
not depend on the refresh pace or a replay's speed.

Kept apart from the CLI so tests, the demo and the benchmark drive the same loop.
Everything here is bounded by the link's vehicle table: statuses of vehicles the
link has evicted are dropped too.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mavclass.live.evidence import EvidenceGrid
from mavclass.live.status import CLASSIFICATION_FIELDS, JsonLineSink, VehicleStatus  # re-exported
from mavclass.live.vehicle import (
    _age,
    _attr,
    _key,
    _last_received_wall,
    _newest_sample_time,
    _rates,
    _track_of,
    _vehicles_of,
    _window_fill,
)
from mavclass.telemetry.motion import not_wing_borne
from mavclass.telemetry.trim import trim_rows
from mavclass.verdicts.evidence import AMBIGUOUS as AMBIGUOUS  # re-exported
from mavclass.verdicts.validity import gate_windows, ground_reference, ground_seen
from mavclass.verdicts.verdict import (
    DEFAULT_CONFIG,
    VehicleEvidence,
    VerdictConfig,
    judge_vehicle,
    judge_windows,
)
from mavclass.verdicts.verdict import (
    is_mismatch as is_mismatch,  # re-exported: the one mismatch rule
)

MISMATCH_CONFIDENCE = DEFAULT_CONFIG.confident  # a verdict must be this sure to contradict the declared type
REQUEST_AGAIN = 30.0  # seconds before asking an autopilot again for streams that stay slow

__all__ = ["AMBIGUOUS", "CLASSIFICATION_FIELDS", "JsonLineSink", "MISMATCH_CONFIDENCE", "Monitor", "VehicleStatus",
           "is_mismatch", "run_monitor"]


# --- the loop ---------------------------------------------------------------------------------


class Monitor:
    """Re-evaluates each vehicle's latest window as data arrives, batching vehicles per call.

    ``link`` is a LiveLink (or anything with ``snapshot()`` returning vehicles); the
    window builder and the classifier are the shared ones. A vehicle is
    re-classified when it has new samples and its last evaluation is at least
    ``refresh`` wall seconds old; the longest-waiting go first, at most
    ``max_batch`` per poll. ``poll(force=True)`` (the last pass) also closes each
    vehicle's evidence: the windows at the end of its data count, as in ``label``.
    ``data_clock`` (a replay): ``refresh`` is seconds of the vehicle's own clock, so a replay at any
    speed is judged as often per second of flight as a live vehicle.
    """

    def __init__(self, link: Any, classifier: Any, window_seconds: float | None = None,
                 refresh: float = 0.5, mismatch_threshold: float = MISMATCH_CONFIDENCE,
                 request_streams: bool = True, latest_window: Callable | None = None,
                 max_batch: int | None = None, poll_interval: float = 0.1, data_clock: bool = False) -> None:
        self.link = link
        self.data_clock = data_clock
        self._polls = threading.Condition()  # polls started / finished (wait_for_poll)
        self.polls_started = self.polls_done = 0
        self.classifier = classifier
        self.class_names = list(classifier.class_names)
        self.window_seconds = float(window_seconds or classifier.window_seconds)
        self.rate = float(classifier.rate)
        self.refresh = refresh
        self.mismatch_threshold = mismatch_threshold
        self.config = VerdictConfig(confident=mismatch_threshold)
        self.request_streams = request_streams
        self.max_batch = max_batch  # windows per classify call (None: enough for 2x the refresh rate)
        self.poll_interval = poll_interval  # how often the loop polls (sizes the automatic cap)
        if latest_window is None:
            from mavclass.telemetry.windows import latest_window as _lw
            latest_window = _lw
        self._latest_window = latest_window
        self.status: dict[tuple[int, int], VehicleStatus] = {}
        self._last_eval: dict[tuple[int, int], tuple[float, float]] = {}  # key -> (wall, newest sample t)
        self._requested: dict[tuple[int, int], float] = {}  # key -> wall time of the last stream request
        self._last_try: dict[tuple[int, int], float] = {}  # key -> wall time of a window attempt that failed
        self._evidence: dict[tuple[int, int], VehicleEvidence] = {}  # key -> its windows' verdicts and loss sums
        self._ground: dict[tuple[int, int], float] = {}  # key -> lowest point seen (NED down, m)
        self._grid = EvidenceGrid(self.window_seconds, self.rate)  # the evidence windows: label's grid
        self._copy_seconds = self.window_seconds + 3.0  # what a window needs, with context and margin
        self.classify_calls = 0
        self.errors: dict[str, int] = {}  # "stage:ExceptionType" -> count (never raised)
        self.latencies: list[float] = []  # bounded ring of recent label latencies (for the benchmark)
        self._max_latencies = 100_000

    # -- one step
    def poll(self, now: float | None = None, force: bool = False) -> list[VehicleStatus]:
        """Take a snapshot and classify the vehicles that are due; returns the fresh statuses.

        ``force`` ignores the refresh interval (vehicles still need new samples), for a last pass.
        """
        with self._polls:
            self.polls_started += 1
            number = self.polls_started
        try:
            return self._poll(now, force)
        finally:
            with self._polls:
                self.polls_done = number
                self._polls.notify_all()

    def wait_for_poll(self, after: int, timeout: float) -> bool:
        """Until a poll that started after poll number ``after`` has finished (False at ``timeout``):
        a replay sends its next step once what it sent is judged."""
        with self._polls:
            return self._polls.wait_for(lambda: self.polls_done > after, timeout)

    def _poll(self, now: float | None, force: bool) -> list[VehicleStatus]:
        now = time.time() if now is None else now
        # two phases: a light copy of every vehicle (newest samples only) says who is due; only
        # those are then copied with a window's worth of data (plus derivative context and margin)
        fetch = getattr(self.link, "track", None)
        snap = self.link.snapshot(last_seconds=0.0 if fetch is not None else self._copy_seconds)
        vehicles = list(_vehicles_of(snap))
        alive = {_key(v) for v in vehicles}
        for key in list(self.status):
            if key not in alive:  # evicted by the link: forget it too (bounded memory)
                self.status.pop(key, None)
                self._last_eval.pop(key, None)
                self._last_try.pop(key, None)
                self._requested.pop(key, None)
                self._evidence.pop(key, None)
                self._ground.pop(key, None)
                self._grid.forget(key)
        candidates: list[tuple[float, int, Any, VehicleStatus]] = []
        for n, v in enumerate(vehicles):
            key = _key(v)
            prev = self.status.get(key)
            try:
                st = self._base_status(v, now)
            except Exception as exc:  # noqa: BLE001 - a malformed track is skipped, counted
                self._count_error("status", exc)
                continue
            if prev is not None:  # rates and fill are measured on full copies, kept in between
                st.rates, st.window_fill = prev.rates, prev.window_fill
            if prev is not None and prev.label is not None:  # keep the last label until a new one
                for name in CLASSIFICATION_FIELDS:
                    setattr(st, name, getattr(prev, name))
                self._set_mismatch(st)  # the declared type may have changed
            self.status[key] = st
            self._maybe_request_streams(v, key, now, st.rates)
            newest = _newest_sample_time(v)
            last = self._last_eval.get(key)
            if last is not None and ((not force and not self._refresh_due(now, newest, last))
                                     or newest is None or newest <= last[1]) \
                    and not (force and self._grid.pending(key)):  # the last pass closes the evidence
                continue
            tried = self._last_try.get(key)
            if not force and not self.data_clock and tried is not None and now - tried < self.refresh:
                continue  # its last attempt gave no window: do not rebuild it every poll
            candidates.append((-math.inf if last is None else last[0], n, v, st))
        # the longest-waiting first, at most max_batch per poll: one poll stays short, so a label's
        # latency stays bounded however many vehicles became due together
        candidates.sort(key=lambda c: (c[0], c[1]))
        cap = self.max_batch or max(4, math.ceil(1.5 * len(vehicles) * self.poll_interval / self.refresh))
        spare = cap  # evidence windows this poll may add to the batch
        due: list[tuple[Any, Any, VehicleStatus, Any]] = []
        for _, _, v, st in candidates:
            if len(due) >= cap and not force:
                break
            if fetch is not None:
                try:
                    v = fetch(st.key, self._copy_seconds, since_ms=self._grid.history_start(st.key))
                except Exception as exc:  # noqa: BLE001
                    self._count_error("fetch", exc)
                    v = None
                if v is None:  # evicted meanwhile
                    continue
            try:
                st.rates, st.window_fill = _rates(_track_of(v)), _window_fill(_track_of(v), self.window_seconds)
            except Exception as exc:  # noqa: BLE001
                self._count_error("status", exc)
            window = self._window(v)
            if window is not None:
                # evidence windows share the batch within the same cap (a fleet that took off together
                # completes its grid windows together); those left over wait for the vehicle's next turn
                ev = self._evidence_windows(st.key, v, force, spare) if force or spare > 0 else None
                spare -= len(ev) if ev is not None else 0
                due.append((v, window, st, ev))
                self._last_try.pop(st.key, None)
            else:
                self._last_try[st.key] = now
        if not due:
            return []
        from mavclass.telemetry.windowbatch import WindowBatch

        # one call: every due vehicle's latest window (its live label), then their new evidence windows
        parts = [w for _, w, _, _ in due] + [e for _, _, _, e in due if e is not None]
        try:
            batch = WindowBatch.concat(parts)
            cls = self.classifier.classify(batch)
        except Exception as exc:  # noqa: BLE001 - counted; the vehicles are retried next poll
            self._count_error("classify", exc)
            return []
        self.classify_calls += 1
        gate: list[str] = []
        for part, v in zip(parts, [v for v, _, _, _ in due] + [v for v, _, _, e in due if e is not None], strict=True):
            try:
                # the lowest point seen since the vehicle was first seen (the copy may be a recent part)
                track = _track_of(v)
                seen = ground_reference(track)
                low = self._ground.get(_key(v))
                if seen is not None and (low is None or seen > low):
                    low = self._ground[_key(v)] = seen
                gate += gate_windows(part, track, ground_down=math.nan if low is None else low)
            except Exception as exc:  # noqa: BLE001 - a gate that cannot judge lets the window through
                self._count_error("gate", exc)
                gate += [""] * len(part)
        gamma = float(self.classifier.gamma)
        calibration = getattr(self.classifier, "calibration", None)
        verdicts = judge_windows(cls.losses, cls.informative, gate, self.class_names, gamma, calibration, self.config,
                                 not_wing_borne(batch.states))
        done = time.time()
        fresh = []
        j = len(due)  # the first evidence window in the batch
        for i, (v, window, st, ev_windows) in enumerate(due):
            st.label, st.reason = verdicts.labels[i], verdicts.reasons[i]
            st.confidences = {c: float(p) for c, p in zip(self.class_names, verdicts.probabilities[i], strict=True)}
            st.label_confidence = float(verdicts.confidences[i])
            st.motion = float(window.motion[0])
            st.spread = float(window.spread[0])
            evidence = self._evidence.setdefault(st.key, VehicleEvidence(len(self.class_names)))
            t_end = float(window.t_start[0] + window.seconds)
            trim = (trim_rows(ev_windows.states, ev_windows.derivatives, ev_windows.rate, self._ground.get(_key(v)),
                              ground_seen(_track_of(v)) is True) if ev_windows is not None and len(ev_windows) else None)
            for k in range(len(ev_windows) if ev_windows is not None else 0):
                evidence.add_window(verdicts.labels[j], float(verdicts.confidences[j]), cls.losses[j],
                                    verdicts.reasons[j], float(ev_windows.t_start[k] + ev_windows.seconds),
                                    float(ev_windows.seconds), bool(ev_windows.manoeuvring[k]), self.config,
                                    trim, k, verdicts.coarse[j])
                j += 1
            vv = judge_vehicle(evidence, self.class_names, gamma, calibration, st.declared, self.config)
            st.flight_label, st.flight_probabilities, st.flight_reason = vv.label, vv.probabilities, vv.reason
            st.flight_confidence = vv.confidence if math.isfinite(vv.confidence) else None
            st.flight_windows = evidence.windows
            st.flight_manoeuvring = evidence.manoeuvring
            fit = vv.trim
            st.flight_roll_trim_deg = fit.roll_trim_deg if fit is not None else None
            st.flight_roll_trim_se_deg = fit.se_deg if fit is not None else None
            st.flight_heading_spread_deg = fit.heading_spread_deg if fit is not None else None
            st.t_window_end = t_end
            self._set_mismatch(st)
            received = _last_received_wall(v)
            st.latency = (done - received) if received is not None else None
            st.time = done
            st.classified = True
            if st.latency is not None and len(self.latencies) < self._max_latencies:
                self.latencies.append(st.latency)
            self._last_eval[st.key] = (now, _newest_sample_time(v) or 0.0)
            fresh.append(st)
        return fresh

    def _refresh_due(self, now: float, newest: float | None, last: tuple[float, float]) -> bool:
        """A vehicle's last evaluation is ``refresh`` old: wall seconds, or with ``data_clock`` seconds of
        its own sample clock (ms), so that a fast replay is not judged a few times only."""
        if self.data_clock:  # 0.8: a replay step of refresh s may end a sample short of it
            return newest is not None and newest - last[1] >= 0.8 * self.refresh * 1000.0
        return now - last[0] >= self.refresh

    def _set_mismatch(self, st: VehicleStatus) -> None:
        """Both flags: the latest window's verdict, and the evidence since first seen, against the declared class."""
        st.mismatch = is_mismatch(st.declared, st.label, st.confidence, self.class_names, self.config)
        st.flight_mismatch = is_mismatch(st.declared, st.flight_label, st.flight_confidence, self.class_names,
                                         self.config)

    def _evidence_windows(self, key: tuple[int, int], vehicle: Any, final: bool, spare: int) -> Any | None:
        """The vehicle's new evidence windows on the label grid (:mod:`mavclass.live.evidence`), or None."""
        parts = []
        try:
            while True:  # the last pass takes every window left; a normal one a few per vehicle
                w = self._grid.due(key, _track_of(vehicle), final=final, limit=32 if final else max(1, min(spare, 4)))
                if w is None or not len(w):
                    break
                parts.append(w)
                if not final:
                    break
        except Exception as exc:  # noqa: BLE001 - hostile data must never stop the listener
            self._count_error("evidence", exc)
            return None
        if not parts:
            return None
        from mavclass.telemetry.windowbatch import WindowBatch

        w = parts[0] if len(parts) == 1 else WindowBatch.concat(parts)
        ok = np.isfinite(w.states).all(axis=(1, 2)) & np.isfinite(w.derivatives).all(axis=(1, 2))
        return w if ok.all() else (w.subset(ok) if ok.any() else None)

    def _window(self, vehicle: Any) -> Any | None:
        """The vehicle's latest full window, or None (not enough data, or unusable data)."""
        track = _track_of(vehicle)
        try:
            w = self._latest_window(track, self.window_seconds, self.rate)
        except Exception as exc:  # noqa: BLE001 - hostile data must never stop the listener
            self._count_error("window", exc)
            return None
        if w is None or len(w) == 0:
            return None
        if not (np.all(np.isfinite(w.states)) and np.all(np.isfinite(w.derivatives))):
            return None
        return w.subset(np.array([len(w) - 1])) if len(w) > 1 else w

    def _count_error(self, stage: str, exc: BaseException) -> None:
        """Errors by stage and exception type (a bounded set of keys), for the table and tests."""
        key = f"{stage}:{type(exc).__name__}"
        self.errors[key] = self.errors.get(key, 0) + 1

    def _base_status(self, vehicle: Any, now: float) -> VehicleStatus:
        sysid, compid = _key(vehicle)
        track = _track_of(vehicle)
        declared = _attr(track, "declared", None)
        declared_class = getattr(track, "declared_class", None)
        if not isinstance(declared_class, str):
            declared_class = declared if declared in self.class_names else None
        return VehicleStatus(
            time=now, system_id=sysid, component_id=compid,
            declared=declared_class,
            declared_name=declared,
            mav_type=_attr(track, "mav_type", None),
            age=_age(vehicle, now),
            messages=int(sum(dict(_attr(track, "message_counts", {}) or {}).values())),
        )

    def _maybe_request_streams(self, vehicle: Any, key: tuple[int, int], now: float,
                               rates: dict[str, float]) -> None:
        """Ask an autopilot for the two streams at the model's rate, as ground stations do.

        Once when it appears, then again every ``REQUEST_AGAIN`` s while either
        stream stays below 80% of the rate (a reboot forgets the request).
        """
        if not self.request_streams:
            return
        last = self._requested.get(key)
        if last is not None:
            if now - last < REQUEST_AGAIN:
                return
            if rates and min(rates.values()) >= 0.8 * self.rate:
                return
        track = _track_of(vehicle)
        autopilot = _attr(track, "autopilot", None)
        if autopilot is None or autopilot == 8:  # MAV_AUTOPILOT_INVALID: not an autopilot
            return
        request = getattr(self.link, "request_message_interval", None)
        if request is None:
            return
        self._requested[key] = now
        try:
            request(key[0], key[1], self.rate)
        except Exception:  # noqa: BLE001 - a failed request must never stop the listener
            pass

    def bad_packets(self) -> dict[str, int]:
        """The link's drop counters by reason, plus this loop's own errors (prefixed ``monitor:``)."""
        counts = getattr(self.link, "bad_packets", None)
        if callable(counts):
            counts = counts()
        out = dict(counts or {})
        out.update({f"monitor:{k}": v for k, v in self.errors.items()})
        return out

    def rows(self) -> list[VehicleStatus]:
        """Current status of every vehicle, sorted by system id (for the table)."""
        return [self.status[k] for k in sorted(self.status)]


def run_monitor(monitor: Monitor, duration: float | None = None, stop: threading.Event | None = None,
                on_status: Callable[[VehicleStatus], None] | None = None,
                on_tick: Callable[[Monitor], None] | None = None,
                tick: float = 1.0, poll_interval: float = 0.1,
                until: Callable[[], bool] | None = None, wake: threading.Event | None = None) -> None:
    """Poll until ``duration`` s pass, ``stop`` is set, ``until()`` is true or Ctrl-C.

    ``on_tick`` runs about every ``tick`` s (the table). A last forced pass
    labels whatever arrived since the previous evaluation. KeyboardInterrupt
    ends the loop normally: callers flush and close in ``finally``. ``wake`` set polls at once
    instead of after ``poll_interval`` (a replay's handshake, :meth:`Monitor.wait_for_poll`).
    """
    start = time.monotonic()
    next_tick = start
    stop = stop or threading.Event()
    try:
        while not stop.is_set():
            t0 = time.monotonic()
            if duration is not None and t0 - start >= duration:
                break
            if until is not None and until():
                break
            if wake is not None:
                wake.clear()
            for st in monitor.poll():
                if on_status is not None:
                    on_status(st)
            if on_tick is not None and time.monotonic() >= next_tick:
                on_tick(monitor)
                next_tick += tick
                if next_tick < time.monotonic():
                    next_tick = time.monotonic() + tick
            wait = poll_interval - (time.monotonic() - t0)
            if duration is not None:
                wait = min(wait, duration - (time.monotonic() - start))
            if wait > 0:
                (wake or stop).wait(wait)
        for st in monitor.poll(force=True):
            if on_status is not None:
                on_status(st)
    except KeyboardInterrupt:
        pass
    if on_tick is not None:
        on_tick(monitor)


# --- adapters to the LiveLink snapshot / Track (the only place that knows their attribute names)
