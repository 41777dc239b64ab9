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

Storage and its costs: :mod:`mavclass.telemetry.stream`.
"""

from __future__ import annotations

import time as _time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavclass.telemetry.clock import (
    JUMP_REVOKE_SAMPLES,
    LATE_AHEAD_MAX,
    LATE_RUN,
    REBOOT_CONFIRM_MS,
    REBOOT_TOLERANCE_MS,
)
from mavclass.telemetry.status import StatusSeries
from mavclass.telemetry.stream import (
    ANGLE_LIMIT_RAD,
    ATTITUDE_FIELDS,
    FILE_CAPACITY,
    LIVE_CAPACITY,
    MAX_TIME_MS,
    POSITION_FIELDS,
    POSITION_LIMIT_M,
    RATE_LIMIT_RADS,
    VELOCITY_LIMIT_MS,
    Stream,
    attitude_stream,
    position_stream,
)

__all__ = ["Track", "Stream", "total_dropped", "position_stream", "attitude_stream", "TRACKED_PARAMETERS",
           "FILE_CAPACITY", "LIVE_CAPACITY", "MAX_TIME_MS", "POSITION_LIMIT_M", "VELOCITY_LIMIT_MS",
           "ANGLE_LIMIT_RAD", "RATE_LIMIT_RADS", "POSITION_FIELDS", "ATTITUDE_FIELDS", "REBOOT_TOLERANCE_MS",
           "REBOOT_CONFIRM_MS", "JUMP_REVOKE_SAMPLES", "LATE_RUN", "LATE_AHEAD_MAX"]

TEXTS_KEPT = 8
"""STATUSTEXT lines a live Track keeps (the newest): text a vehicle sends, bounded."""

TRACKED_PARAMETERS = frozenset({"Q_ENABLE"})
"""Vehicle parameters a Track keeps (Q_ENABLE = 1: an ArduPlane quadplane, declared "vtol")."""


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
    # live only: the last STATUSTEXT lines (wall time, severity, text), at most TEXTS_KEPT; shown by the web page
    texts: list[tuple[float, int, str]] = field(default_factory=list)
    origin: tuple[float, float, float] | None = None  # lat, lon, alt of the first fix of a GLOBAL_POSITION_INT stream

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
        from mavclass.telemetry.declared import declared_name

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
            from mavclass.telemetry.declared import declared_name

            self.declared = declared_name(self.mav_type, self.parameters)

    # ---- reading -----------------------------------------------------------
    @property
    def declared_class(self) -> str | None:
        """The class of what the vehicle declares: "quadcopter" (any multirotor), "fixed-wing",
        "helicopter", "vtol", or None (see :func:`mavclass.telemetry.declared.declared_class`)."""
        from mavclass.telemetry.declared import declared_class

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
            parameters=dict(self.parameters), texts=list(self.texts), origin=self.origin,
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
