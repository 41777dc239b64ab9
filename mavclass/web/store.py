"""The live page's data: a small thread-safe store the monitor publishes into and the web server reads.

Why a store: the monitor loop must never wait for a browser. It writes a few numbers per vehicle
under a short lock (:class:`LiveStore`); the server thread copies what it needs under the same lock
and encodes it outside. Memory is bounded: at most ``max_vehicles`` vehicles, each with rings of
fixed size (:class:`Ring`) whose older half is thinned when full, so a long flight keeps its whole
shape at a coarser step instead of growing.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

TRACK_COLUMNS = ("seq", "t", "north", "east", "down", "lat", "lon", "speed", "climb", "roll", "pitch", "yaw",
                 "label")
"""Columns of a vehicle's track ring: one row per publish (wall time t, local NED metres, lat/lon when the
vehicle reports a global position, ground speed and climb m/s, attitude rad, the live verdict's code)."""
TRACK_POINTS = 400
HISTORY_POINTS = 300
SPANS_KEPT = 30
MAX_VEHICLES = 256
MAX_LABELS = 64  # distinct verdict names coded (a hostile loop cannot grow the vocabulary)


class Ring:
    """Rows of floats, at most ``cap``; when full, the older half is thinned to every other row.

    Column 0 is a sequence number (the store's version when the row was added), so a reader can ask
    for the rows it has not seen (:meth:`since`)."""

    def __init__(self, columns: int, cap: int) -> None:
        self.data = np.full((cap, columns), np.nan)
        self.n = 0

    def append(self, row: Sequence[float]) -> None:
        if self.n == len(self.data):
            half = self.n // 2
            keep = np.concatenate([np.arange(0, half, 2), np.arange(half, self.n)])
            self.data[: len(keep)] = self.data[keep]
            self.n = len(keep)
        self.data[self.n] = row
        self.n += 1

    def rows(self) -> np.ndarray:
        return self.data[: self.n]

    def since(self, seq: int) -> np.ndarray:
        rows = self.rows()
        return rows[rows[:, 0] > seq]

    @property
    def last(self) -> np.ndarray | None:
        return self.data[self.n - 1] if self.n else None


class VehicleFeed:
    """One vehicle on the page: its latest status, track, verdict history, notable windows, texts."""

    def __init__(self, n_classes: int) -> None:
        self.status: dict[str, Any] = {}
        self.track = Ring(len(TRACK_COLUMNS), TRACK_POINTS)
        # seq, t, t_window_end, label, confidence, p per class, since-seen label, its confidence, flags
        self.history = Ring(8 + n_classes, HISTORY_POINTS)
        self.spans: list[dict[str, Any]] = []  # invalid / unfamiliar windows, consecutive ones merged
        self.texts: list[tuple[float, int, str]] = []
        self.sample_ms: float | None = None  # vehicle clock of the newest position on the track
        self.changed = 0  # store version of the last change


class LiveStore:
    """What the live page shows, written by the monitor thread and read by the server thread."""

    def __init__(self, class_names: Sequence[str], meta: dict[str, Any] | None = None,
                 max_vehicles: int = MAX_VEHICLES) -> None:
        self.class_names = list(class_names)
        self.meta = dict(meta or {})
        self.max_vehicles = int(max_vehicles)
        self._lock = threading.Lock()
        self.version = 0
        self.vehicles: dict[tuple[int, int], VehicleFeed] = {}
        self.labels: list[str] = []  # verdict name <-> code (the index)
        self.bad_packets: dict[str, int] = {}
        self.updated = 0.0  # wall time of the last publish

    # ---- writing (the monitor thread) --------------------------------------------------------
    def code(self, label: str | None) -> float:
        """The number that stands for a verdict name in the rings (NaN: none yet)."""
        if not label:
            return math.nan
        try:
            return float(self.labels.index(label))
        except ValueError:
            if len(self.labels) >= MAX_LABELS:
                return math.nan
            self.labels.append(str(label))
            return float(len(self.labels) - 1)

    def _feed(self, key: tuple[int, int]) -> VehicleFeed | None:
        feed = self.vehicles.get(key)
        if feed is None and len(self.vehicles) < self.max_vehicles:
            feed = self.vehicles[key] = VehicleFeed(len(self.class_names))
        return feed

    def add_classification(self, key: tuple[int, int], doc: dict[str, Any]) -> None:
        """A fresh verdict of the vehicle's latest window (a ``VehicleStatus.to_json`` dict)."""
        with self._lock:
            feed = self._feed(key)
            if feed is None:
                return
            self.version += 1
            feed.changed = self.version
            feed.status = doc
            probs = doc.get("confidences") or {}
            row = [self.version, _num(doc.get("time")), _num(doc.get("t_window_end")), self.code(doc.get("label")),
                   _num(doc.get("confidence")), *[_num(probs.get(c)) for c in self.class_names],
                   self.code(doc.get("flight_label")), _num(doc.get("flight_confidence")),
                   float(bool(doc.get("mismatch"))) + 2.0 * float(bool(doc.get("flight_mismatch")))]
            feed.history.append(row)
            label = doc.get("label")
            if label in ("invalid", "unfamiliar"):
                _note_span(feed.spans, str(label), str(doc.get("reason") or ""), _num(doc.get("t_window_end")),
                           _num(doc.get("time")))

    def publish(self, statuses: Iterable[dict[str, Any]], samples: dict[tuple[int, int], dict[str, Any]],
                bad_packets: dict[str, int] | None = None, now: float | None = None) -> None:
        """Every vehicle's status and newest sample; vehicles not listed are gone (evicted, expired)."""
        with self._lock:
            self.version += 1
            self.updated = float(now) if now is not None else self.updated
            alive = set()
            for doc in statuses:
                key = (int(doc["system_id"]), int(doc["component_id"]))
                feed = self._feed(key)
                if feed is None:
                    continue
                alive.add(key)
                feed.status = doc
                feed.changed = self.version
                s = samples.get(key)
                if s is None:
                    continue
                feed.texts = list(s.get("texts") or ())
                ms = s.get("time_ms")
                if ms is not None and ms != feed.sample_ms:
                    feed.sample_ms = ms
                    feed.track.append([self.version, *(_num(s.get(c)) for c in TRACK_COLUMNS[1:-1]),
                                       self.code(doc.get("label"))])
            for key in [k for k in self.vehicles if k not in alive]:
                del self.vehicles[key]
            if bad_packets is not None:
                self.bad_packets = dict(bad_packets)

    # ---- reading (the server thread) ---------------------------------------------------------
    def frame(self, since: int | None) -> dict[str, Any]:
        """The page's update: every vehicle's status and the track rows after version ``since``
        (None: everything, a page's first frame). Plain lists, ready for JSON."""
        with self._lock:
            out: dict[str, Any] = {"type": "full" if since is None else "delta", "version": self.version,
                                   "updated": self.updated, "labels": list(self.labels),
                                   "bad_packets": dict(self.bad_packets), "keys": [], "vehicles": []}
            for key in sorted(self.vehicles):
                feed = self.vehicles[key]
                out["keys"].append(_key_text(key))
                if since is not None and feed.changed <= since:
                    continue
                rows = feed.track.rows() if since is None else feed.track.since(since)
                out["vehicles"].append({"key": _key_text(key), "status": feed.status,
                                        "texts": [list(t) for t in feed.texts],
                                        "track": _columns(rows, ("seq", "t", "north", "east", "lat", "lon", "yaw",
                                                                 "label"))})
        return out

    def details(self, key: tuple[int, int]) -> dict[str, Any] | None:
        """One vehicle in full (the page's selected vehicle): history, track, notable windows, texts."""
        with self._lock:
            feed = self.vehicles.get(key)
            if feed is None:
                return None
            hist = feed.history.rows().copy()
            track = feed.track.rows().copy()
            doc = {"key": _key_text(key), "status": feed.status, "labels": list(self.labels),
                   "spans": [dict(s) for s in feed.spans], "texts": [list(t) for t in feed.texts]}
        cols = ["seq", "t", "t_window_end", "label", "confidence", *[f"p_{c}" for c in self.class_names],
                "flight_label", "flight_confidence", "flags"]
        doc["history"] = _columns(hist, cols, cols)
        doc["track"] = _columns(track, TRACK_COLUMNS)
        return doc


def _note_span(spans: list[dict[str, Any]], label: str, reason: str, t_vehicle: float, t_wall: float) -> None:
    """Merge a not-judged window into the list of spans (consecutive windows with one reason are one)."""
    last = spans[-1] if spans else None
    if last is not None and last["label"] == label and last["reason"] == reason:
        last["t1"], last["wall1"], last["count"] = t_vehicle, t_wall, last["count"] + 1
        return
    spans.append({"label": label, "reason": reason, "t0": t_vehicle, "t1": t_vehicle, "wall0": t_wall,
                  "wall1": t_wall, "count": 1})
    del spans[:-SPANS_KEPT]


def _key_text(key: tuple[int, int]) -> str:
    return f"{key[0]}/{key[1]}"


def parse_key(text: str) -> tuple[int, int] | None:
    """"SYS/COMP" -> (sys, comp), None for anything else (a page asks with it)."""
    parts = str(text).split("/")
    if len(parts) != 2 or not all(p.isdigit() and len(p) <= 5 for p in parts):
        return None
    return int(parts[0]), int(parts[1])


_ROUND = {"t": 3, "t_window_end": 3, "lat": 7, "lon": 7, "seq": 0, "label": 0, "flight_label": 0, "flags": 0}


def _columns(rows: np.ndarray, names: Sequence[str], all_names: Sequence[str] = TRACK_COLUMNS) -> dict[str, list]:
    """Columns of ``rows`` by name as lists (NaN -> None), rounded for a small JSON."""
    all_names = list(all_names)
    out = {}
    for name in names:
        col = rows[:, all_names.index(name)]
        digits = _ROUND.get(name, 2 if not name.startswith("p_") else 4)
        vals = np.round(col, digits)
        out[name] = [None if not math.isfinite(v) else (int(v) if digits == 0 else float(v)) for v in vals.tolist()]
    return out


def _num(value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan
