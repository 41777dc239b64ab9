"""The monitor thread's side of the live page: statuses and newest samples into the store.

Called from the listener's loop (``run_listen``'s ``on_status`` and its view tick), so it does only
cheap work: one light link snapshot (the newest sample of each vehicle), a dict per status, a few
numbers per vehicle. It never raises into the loop: a failure is counted in ``errors``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from mavclass.live.status import VehicleStatus
from mavclass.web.store import LiveStore

PUBLISH_EVERY_S = 0.5  # the page is at most this plus the server's send interval behind the listener
_A, _F = 6378137.0, 1 / 298.257223563  # WGS-84
_E2 = _F * (2 - _F)


def ned_to_latlon(north: float, east: float, origin: tuple[float, float, float]) -> tuple[float, float]:
    """Latitude and longitude (deg) of a local NED point about a geodetic origin, on the tangent plane:
    under a metre off over 2 km (tests/test_web.py), enough for a map and cheap per sample."""
    lat0 = math.radians(origin[0])
    s = math.sin(lat0)
    w = math.sqrt(1 - _E2 * s * s)
    r_meridian = _A * (1 - _E2) / w**3
    r_normal = _A / w
    lat = origin[0] + math.degrees(north / r_meridian)
    lon = origin[1] + math.degrees(east / (r_normal * max(math.cos(lat0), 1e-6)))
    return lat, lon


def latlon_offset(origin: tuple[float, float, float], ref: tuple[float, float, float]) -> tuple[float, float]:
    """North and east metres of ``origin`` about ``ref`` (tangent plane about ``ref``)."""
    lat0 = math.radians(ref[0])
    s = math.sin(lat0)
    w = math.sqrt(1 - _E2 * s * s)
    north = math.radians(origin[0] - ref[0]) * _A * (1 - _E2) / w**3
    east = math.radians(origin[1] - ref[1]) * _A / w * math.cos(lat0)
    return north, east


class LivePublisher:
    """Fills a :class:`LiveStore` from the monitor loop (``tick`` seconds between publishes)."""

    tick = PUBLISH_EVERY_S

    def __init__(self, store: LiveStore) -> None:
        self.store = store
        self.errors = 0
        self.last_error = ""
        self._ref: tuple[float, float, float] | None = None  # first global origin: the grid's common frame
        self.publishes = 0

    def on_status(self, st: VehicleStatus) -> None:
        """A fresh classification goes into the vehicle's verdict history at once."""
        if not st.classified:
            return
        try:
            self.store.add_classification(st.key, st.to_json())
        except Exception as exc:  # noqa: BLE001 - the page must never stop the listener
            self._fail(exc)

    def publish(self, monitor: Any) -> None:
        """Every vehicle's status and newest sample (called by the loop every ``tick`` s)."""
        try:
            now = time.time()
            snap = monitor.link.snapshot(last_seconds=0.0)
            docs = [st.to_json() for st in monitor.rows()]
            samples = {key: self._sample(track, now) for key, track in snap.items()}
            self.store.publish(docs, {k: s for k, s in samples.items() if s is not None}, monitor.bad_packets(), now)
            self.publishes += 1
        except Exception as exc:  # noqa: BLE001
            self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        self.errors += 1
        self.last_error = f"{type(exc).__name__}: {exc}"

    def _sample(self, track: Any, now: float) -> dict[str, Any] | None:
        """The newest position and attitude of a Track copy, in the page's frame."""
        out: dict[str, Any] = {"texts": getattr(track, "texts", ()), "t": now}
        pos, att = track.position, track.attitude
        if not len(pos):
            return out
        n, e, d, vn, ve, vd = (float(v) for v in pos.values[-1][:6])
        out["time_ms"] = float(pos.time_ms[-1])
        origin = getattr(track, "origin", None) if track.position_source == "GLOBAL_POSITION_INT" else None
        if origin is not None:
            lat, lon = ned_to_latlon(n, e, origin)
            out["lat"], out["lon"] = lat, lon
            if self._ref is None:
                self._ref = origin
            dn, de = latlon_offset(origin, self._ref)  # every global vehicle on one grid
            n, e = n + dn, e + de
        out.update(north=n, east=e, down=d, speed=math.hypot(vn, ve), climb=-vd)
        if len(att):
            out["roll"], out["pitch"], out["yaw"] = (float(v) for v in att.values[-1][:3])
        return out
