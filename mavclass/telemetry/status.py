"""What a vehicle says about itself over time (armed, landed, GPS fix, estimator health), on its own clock.

The validity gate (:mod:`mavclass.verdicts.validity`) asks, for each window, what the
vehicle reported during it: a window flown disarmed, on the ground, with no
3D fix under a GPS-derived position, or with an estimator that says its
position is not valid, is not flight data. Readers (tlog, live link,
DataFlash, ULog) add values as they meet them; only changes are stored, so a
series stays small however long the log, and it is bounded all the same.

Fields (:data:`STATUS_FIELDS`), each a number:

- ``armed``: 1 armed, 0 disarmed (HEARTBEAT base_mode bit 128 of the
  autopilot component; DataFlash ARM / EV; ULog vehicle_status);
- ``landed``: 1 on the ground, 0 in the air (EXTENDED_SYS_STATE.landed_state,
  DataFlash land events, ULog vehicle_land_detected);
- ``gps_fix``: GPS fix type (0-1 none, 2 2D, 3 3D, 4+ DGPS/RTK);
- ``position_ok``: 1 when the estimator says its horizontal position is
  valid and trusted, 0 when it says it is not, is glitching or rejects its
  fixes (EKF_STATUS_REPORT / ESTIMATOR_STATUS flags and test ratios, XKF4,
  ULog xy_valid);
- ``system_status``: MAV_STATE of the HEARTBEAT (3 standby, 4 active...).

Times are ms on the vehicle's ``time_boot_ms`` clock, as the Track's streams.
A message without its own boot time (HEARTBEAT) is stamped with the latest
boot time the reader has seen from that vehicle.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

STATUS_FIELDS = ("armed", "landed", "gps_fix", "position_ok", "system_status")
MAX_CHANGES = 20_000
"""Changes kept per field; beyond it the oldest are forgotten (live) or later ones ignored (files)."""


class StatusSeries:
    """Per-field step functions of time: the value in force from each change on."""

    def __init__(self, ring: bool = False, max_changes: int = MAX_CHANGES) -> None:
        self.ring = bool(ring)
        self.max_changes = int(max_changes)
        self._t: dict[str, list[float]] = {}
        self._v: dict[str, list[float]] = {}

    def add(self, name: str, t_ms: float, value: float) -> None:
        """Note ``name`` = ``value`` at ``t_ms``; stored only if it differs from the value in force.

        Non-finite values and unknown names are ignored (a hostile packet cannot grow the table).
        A time older than the last change (a reboot, a reordered packet) restarts the field's
        history from that point, so the series stays sorted.
        """
        if name not in STATUS_FIELDS:
            return
        try:
            t, v = float(t_ms), float(value)
        except (TypeError, ValueError):
            return
        if not (np.isfinite(t) and np.isfinite(v)):
            return
        ts, vs = self._t.setdefault(name, []), self._v.setdefault(name, [])
        if ts and t < ts[-1]:
            ts.clear()
            vs.clear()
        if vs and vs[-1] == v:
            return
        if len(ts) >= self.max_changes:
            if not self.ring:
                return
            del ts[0], vs[0]
        ts.append(t)
        vs.append(v)

    def known(self, name: str) -> bool:
        """True when the vehicle reported this field at least once."""
        return bool(self._t.get(name))

    def values_between(self, name: str, t0_ms: float, t1_ms: float) -> np.ndarray:
        """Every value in force at some time in [t0_ms, t1_ms]: the one at t0 and each change up to t1.

        Empty when nothing was reported by t1 (unknown is not the same as "no").
        """
        ts, vs = self._t.get(name, []), self._v.get(name, [])
        if not ts:
            return np.zeros(0)
        i0 = bisect_right(ts, t0_ms) - 1  # the change in force at t0 (-1: none yet)
        i1 = bisect_right(ts, t1_ms)
        return np.asarray(vs[max(i0, 0):i1], dtype=float)

    def share_between(self, name: str, t0_ms: float, t1_ms: float, value: float) -> float:
        """Share of [t0_ms, t1_ms] during which ``name`` equals ``value``; time before the first
        report counts as not equal; nan when nothing was reported by t1 or the span is empty."""
        ts, vs = self._t.get(name, []), self._v.get(name, [])
        if not ts or ts[0] > t1_ms or t1_ms <= t0_ms:
            return float("nan")
        edges = [t0_ms] + [t for t in ts if t0_ms < t < t1_ms] + [t1_ms]
        total = 0.0
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            i = bisect_right(ts, a) - 1
            if i >= 0 and vs[i] == value:
                total += b - a
        return total / (t1_ms - t0_ms)

    def changes(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(times ms, values) of every stored change of one field, oldest first (empty if never reported)."""
        return (np.asarray(self._t.get(name, []), dtype=float), np.asarray(self._v.get(name, []), dtype=float))

    def copy(self) -> StatusSeries:
        out = StatusSeries(self.ring, self.max_changes)
        out._t = {k: list(v) for k, v in self._t.items()}
        out._v = {k: list(v) for k, v in self._v.items()}
        return out

    def fields(self) -> list[str]:
        return [k for k in STATUS_FIELDS if self._t.get(k)]

    def __len__(self) -> int:
        return sum(len(v) for v in self._t.values())
