"""A fleet of simulated MAVLink vehicles: trajectories flown, telemetry scheduled, identities given.

Shared by the sample-log script, benchmarks and tests, so that "two
quadcopters and a helicopter for 60 s" means the same thing everywhere. It flies
the whole flight before returning; ``mavclass sim`` streams the same vehicles
(same seed, same trajectories) a chunk at a time instead
(:class:`sim.mavlink.live_fleet.StreamingFleet`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from .encoder import AUTOPILOTS, EmittedVehicle, declared_mav_type
from .schedule import vehicle_telemetry


@dataclass
class FlownVehicle:
    """A vehicle of the fleet plus the trajectory it flew (the truth its telemetry was made from)."""

    vehicle: EmittedVehicle
    time: np.ndarray  # (T,) s
    states: np.ndarray  # (T, 12)
    scenario: str


def class_names() -> tuple[str, ...]:
    """The simulator's classes, from the airframe registry."""
    from sim.airframes import CLASS_NAMES

    return tuple(CLASS_NAMES)


def parse_vehicles(spec: str) -> list[tuple[str, int]]:
    """``"quadcopter:2,fixed-wing:1"`` -> [("quadcopter", 2), ("fixed-wing", 1)]; a bare name counts 1."""
    known = class_names()
    out: list[tuple[str, int]] = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        name, _, count = item.partition(":")
        name = name.strip()
        if name not in known:
            raise ValueError(f"unknown vehicle class {name!r}; known: {', '.join(known)}")
        try:
            n = int(count) if count else 1
        except ValueError:
            raise ValueError(f"vehicle count must be an integer in {item!r}") from None
        if n < 0:
            raise ValueError(f"vehicle count must be >= 0 in {item!r}")
        out.append((name, n))
    total = sum(n for _, n in out)
    if not 1 <= total <= 255:
        raise ValueError(f"need 1..255 vehicles in all, got {total}")
    return out


def mav_type_name(mav_type: int) -> str:
    """'MAV_TYPE_QUADROTOR' for 2, etc."""
    entry = mavlink2.enums["MAV_TYPE"].get(mav_type)
    return entry.name if entry is not None else str(mav_type)


def fly_fleet(
    vehicles: Sequence[tuple[str, int]],
    family: str = "missions",
    duration: float = 60.0,
    position_rate: float = 25.0,
    attitude_rate: float = 25.0,
    declare: str = "true",
    seed: int | None = 0,
    jitter: float = 0.1,
    sim_rate: float | None = None,
    autopilot: str = "ardupilotmega",
    first_sysid: int = 1,
    start: str = "random",
    wind: str | None = None,
) -> list[FlownVehicle]:
    """Simulate every vehicle and give each its own system id (first_sysid, first_sysid + 1, ...).

    Trajectories come from ``sim.scenarios.generate_batch(family, class, n,
    duration, sim_rate, rng)``; ``sim_rate`` defaults to 100 Hz, the
    integration rate, and messages interpolate between those samples. ``start`` is passed
    on ("beginning": whole mission flights from the ground, for logs that start parked), and so is
    ``wind`` ("gusty" or "calm" missions; None: the family's default).
    """
    from sim.scenarios import generate_batch

    if duration <= 0:
        raise ValueError("duration must be positive")
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}")
    rate = sim_rate or 100.0
    rng = np.random.default_rng(seed)
    traj_rng, tel_rng, id_rng = (np.random.default_rng(s) for s in rng.integers(2**63, size=3))
    fleet: list[FlownVehicle] = []
    sysid = first_sysid
    for kind, n in vehicles:
        if n == 0:
            continue
        batch = generate_batch(family, kind, n, duration, rate, traj_rng, start=start, wind=wind)
        for i in range(n):
            tel = vehicle_telemetry(batch.time, batch.states[i], position_rate, attitude_rate,
                                    jitter, tel_rng)
            v = EmittedVehicle(sysid=sysid, kind=kind, declared_type=declared_mav_type(kind, declare, id_rng),
                               telemetry=tel, autopilot=AUTOPILOTS[autopilot])
            fleet.append(FlownVehicle(v, np.asarray(batch.time), np.asarray(batch.states[i]),
                                      batch.scenarios[i]))
            sysid += 1
    return fleet
