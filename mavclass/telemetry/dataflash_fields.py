"""What single DataFlash records say, field by field: shared by the indexed reader
(:mod:`mavclass.telemetry.dataflash_index`) and the message-by-message one
(:mod:`mavclass.telemetry.dataflash`), so the two read status and parameters alike."""

from __future__ import annotations

from typing import Any

EVENTS = {10: ("armed", 1.0), 11: ("armed", 0.0), 18: ("landed", 1.0), 28: ("landed", 0.0)}
"""EV ids: ARMED, DISARMED, LAND_COMPLETE, NOT_LANDED -> (status field, value)."""


def time_ms(m: Any) -> float | None:
    """A record's own time in ms (TimeUS in newer logs, TimeMS in older ones), None without one."""
    t = getattr(m, "TimeUS", None)
    if t is not None:
        return t / 1000.0
    t = getattr(m, "TimeMS", None)
    return None if t is None else float(t)


def num(m: Any, name: str) -> float:
    """A numeric field, NaN when the record lacks it."""
    v = getattr(m, name, None)
    return float("nan") if v is None else float(v)


def add_status_record(name: str, m: Any, last_t: float, events: list, cap: int) -> float | None:
    """Append the status events of an EV, ARM or STAT record to ``events`` (at most ``cap``);
    returns the time the record sets as the latest (EV and ARM without a time of their own take
    ``last_t``), or None when it sets none."""
    if name in ("EV", "ARM"):
        own = time_ms(m)
        t = last_t if own is None else own
        ev = EVENTS.get(int(m.Id)) if name == "EV" else ("armed", 1.0 if int(m.ArmState) else 0.0)
        if ev is not None and len(events) < cap:
            events.append((t, ev[0], ev[1]))
        return t
    t = time_ms(m)  # STAT, ArduPlane's own flight state: Armed, isFlying
    if t is None or len(events) >= cap:
        return None
    events.append((t, "armed", 1.0 if num(m, "Armed") > 0 else 0.0))
    flying = num(m, "isFlying")
    if flying == flying:
        events.append((t, "landed", 0.0 if flying > 0 else 1.0))
    return t


def tracked_parameter(m: Any) -> tuple[str, float] | None:
    """(name, value) of a PARM record the readers keep (FRAME_CLASS, Q_ENABLE, a valid SYSID_THISMAV)."""
    pname = str(getattr(m, "Name", ""))
    if pname in ("FRAME_CLASS", "Q_ENABLE") or (pname == "SYSID_THISMAV" and 1 <= int(m.Value) <= 255):
        return pname, float(m.Value)
    return None
