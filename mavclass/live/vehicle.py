"""What the live monitor reads from a link's vehicle entry (a Track, or a table entry holding one):
its key, stream rates, newest sample, age and window fill, tolerant of either shape."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def _vehicles_of(snap: Any) -> Iterable[Any]:
    if isinstance(snap, dict):
        return snap.values()
    vehicles = getattr(snap, "vehicles", snap)
    return vehicles.values() if isinstance(vehicles, dict) else vehicles


def _track_of(vehicle: Any) -> Any:
    return getattr(vehicle, "track", vehicle)


def _key(vehicle: Any) -> tuple[int, int]:
    track = _track_of(vehicle)
    key = getattr(track, "key", None)
    if key is not None:
        return (int(key[0]), int(key[1]))
    return (int(track.system_id), int(track.component_id))


def _attr(obj: Any, name: str, default: Any) -> Any:
    value = getattr(obj, name, default)
    return value() if callable(value) else value


def _newest_sample_time(vehicle: Any) -> float | None:
    """Vehicle-clock time (ms) of the newest sample in either stream, or None."""
    track = _track_of(vehicle)
    times = [s.last_time for s in (getattr(track, "position", None), getattr(track, "attitude", None))
             if s is not None and len(s)]
    return float(max(times)) if times else None


def _last_received_wall(vehicle: Any) -> float | None:
    t = _attr(vehicle, "last_seen", None)
    if t is None:
        t = _attr(_track_of(vehicle), "last_seen", None)
    return None if t is None else float(t)


def _age(vehicle: Any, now: float) -> float | None:
    seen = _last_received_wall(vehicle)
    return None if seen is None else max(0.0, now - seen)


def _rates(track: Any) -> dict[str, float]:
    rates = _attr(track, "rates", None)
    return {str(k): float(v) for k, v in dict(rates or {}).items()}


def _window_fill(track: Any, seconds: float) -> float:
    """Share of a window the latest segment of both streams covers (0..1)."""
    if seconds <= 0:
        return 0.0
    spans = []
    for stream in (getattr(track, "position", None), getattr(track, "attitude", None)):
        if stream is None or len(stream) < 2:
            return 0.0
        t, seg = stream.time_ms, stream.segment
        t = t[seg == seg[-1]]
        spans.append((t[-1] - t[0]) / 1000.0 if len(t) >= 2 else 0.0)
    return float(min(1.0, max(0.0, min(spans) / seconds)))
