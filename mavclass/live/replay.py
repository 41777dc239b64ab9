"""Replay: a .tlog sent back over loopback UDP, paced by its own record stamps (``listen --replay``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

UNPACED_BURST = 256  # packets sent back to back by an unpaced (speed 0) replay


def replay_tlog(path: str, host: str, port: int, speed: float = 1.0,
                stop: threading.Event | None = None, step: float | None = None,
                after_step: Callable[[int], None] | None = None) -> dict[str, float]:
    """Send the packets of a .tlog to ``host:port`` (UDP) at ``speed`` times the recorded pace (0: as
    fast as possible, in short bursts).

    Replay goes through the same live link as real telemetry (its reader, its
    bounded table, its counters); only the bytes' origin differs. Record
    stamps that jump backwards or far forwards are not waited for. With ``after_step``, every
    ``step`` s of the recording it is called with the packets sent so far and may hold the replay
    back (the listener judges each step: a fast replay is slowed, never judged less often).
    """
    import socket

    from pymavlink import mavutil

    stop = stop or threading.Event()
    conn = mavutil.mavlogfile(path, robust_parsing=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    began = start = time.monotonic()
    t_first: float | None = None
    step_start = 0.0
    try:
        while not stop.is_set():
            try:
                m = conn.recv_msg()
            except Exception:  # noqa: BLE001 - a damaged record ends the replay, not the listener
                break
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            ts = float(getattr(m, "_timestamp", 0.0) or 0.0)
            if t_first is None:
                t_first = step_start = ts
            if after_step is not None and step and not ts - step < step_start <= ts:
                after_step(sent)  # the listener judges what was sent; its time is not the log's
                step_start = ts
                if speed > 0:  # held back: the pace goes on from here, not in a burst to catch up
                    start = max(start, time.monotonic() - (ts - t_first) / speed)
            if speed > 0:
                due = start + (ts - t_first) / speed
                delay = due - time.monotonic()
                if delay > 5.0:  # a gap in the recording: skip ahead instead of waiting it out
                    start -= delay
                    delay = 0.0
                if delay > 0.002 and stop.wait(delay):
                    break
            elif sent % UNPACED_BURST == UNPACED_BURST - 1:  # speed 0: as fast as possible, but let the
                time.sleep(0.001)  # listener's reader drain its socket buffer now and then
            sock.sendto(m.get_msgbuf(), (host, port))
            sent += 1
    finally:
        sock.close()
        conn.close()
    return {"packets": sent, "wall_seconds": time.monotonic() - began}
