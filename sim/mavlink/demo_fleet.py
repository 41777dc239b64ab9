"""The demo's fleet: honest vehicles plus one spoofer (the last of its class, declaring a false type).

Shared by ``mavclass demo`` (streamed as it flies) and tests that want the same
vehicles flown in full, so "the demo fleet" means one thing everywhere.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from .encoder import declared_mav_type
from .fleet import mav_type_name, parse_vehicles


def demo_spec(vehicles: str, spoof: str | None) -> tuple[list[tuple[str, int]], str | None]:
    """(class counts with the spoofer added, the spoofer's class); ValueError for a bad spec or a 0 count."""
    spec = parse_vehicles(vehicles)
    if any(n < 1 for _, n in spec):
        raise ValueError(f"every vehicle count must be >= 1 in {vehicles!r}")
    kind = None
    if spoof:
        (kind, _), = parse_vehicles(spoof)
        counts = dict(spec)
        counts[kind] = counts.get(kind, 0) + 1
        spec = list(counts.items())
    return spec, kind


def build_demo_fleet(vehicles: str, spoof: str | None, duration: float, seed: int) -> list:
    """The demo's vehicles flown in full (``fly_fleet``)."""
    from .fleet import fly_fleet

    spec, kind = demo_spec(vehicles, spoof)
    fleet = fly_fleet(spec, "missions", duration, declare="true", seed=seed)
    if kind:
        i = max(j for j, f in enumerate(fleet) if f.vehicle.kind == kind)
        false_type = declared_mav_type(kind, "spoof", np.random.default_rng(seed))
        fleet[i] = dataclasses.replace(fleet[i], vehicle=dataclasses.replace(fleet[i].vehicle, declared_type=false_type))
    return fleet


def fly_demo(spec: list[tuple[str, int]], spoof_kind: str | None, seconds: float, speed: float, seed: int,
             out: Any, stop: threading.Event, errors: list, say: Callable[[str], None], linger: float = 1.0,
             ready: threading.Event | None = None) -> None:
    """Fly and send the demo's fleet as a stream (missions joined at a random point), then set ``stop``
    ``linger`` s after the last packet so a listener classifies it. Errors go into ``errors``.

    The set-up (the missions' warm-up) runs at once; sending waits for ``ready`` (the listener is
    up), so a caller can load its model meanwhile."""
    from .live_fleet import StreamingFleet
    from .streamer import stream_fleet

    try:
        fleet = StreamingFleet(spec, "missions", seconds, seed=seed, start="random")
        if spoof_kind:
            v = [v for v in fleet.vehicles if v.kind == spoof_kind][-1]
            v.declared_type = declared_mav_type(spoof_kind, "spoof", np.random.default_rng(seed))
        for v in fleet.vehicles:
            say(f"sim: sysid {v.sysid}  {v.kind:<11s} declares {mav_type_name(v.declared_type)}")
        while ready is not None and not ready.wait(0.1):
            if stop.is_set():
                return
        stream_fleet(fleet, out, speed, stop)
        stop.wait(linger)
    except Exception as exc:  # reported by the caller as one line
        errors.append(exc)
    finally:
        stop.set()
