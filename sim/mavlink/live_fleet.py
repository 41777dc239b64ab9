"""A streamed fleet: vehicles flown a chunk at a time, their MAVLink packed chunk by chunk, for ever if asked.

Why: a ground station should see telemetry within a second of ``mavclass sim``
starting, for a flight of any length. :class:`StreamingFleet` sets up each
class's batch as :func:`sim.mavlink.fleet.fly_fleet` does (same seed, same
random draws, same trajectories, see :mod:`sim.chunked`) and then integrates
one chunk (``CHUNK_S`` of flight; from ``FIRST_CHUNK_S``, doubling) at a time; the
streamer sends a chunk while the next one is being flown. Memory is bounded:
a chunk's arrays, plus one mission set-up per class.

What differs from ``fly_fleet`` (documented, tested): message send times come
from per-vehicle clocks drawn message by message (:class:`MessageClock`), so
they are the same whatever the chunk size but not the draws of ``fly_fleet``'s
whole-flight schedule; the trajectories (the truth) are bit-identical for the
missions family (paper: see :mod:`sim.chunked`).

Long and endless streams: a flight is set up for ``GENERATION_S`` seconds (the
missions are planned for at least 60 s, the wind record is ``GENERATION_S``
long and plays back and forth after that: a longer record costs start-up time,
it is made up front). When every vehicle of a class has finished its mission
(rotorcraft landed and parked, fixed-wing circling its last point), or after
``MISSION_LIMIT_S`` (paper runs: ``GENERATION_S``), the class
gets new missions (a stream of at most ``GENERATION_S`` is one set-up, as in ``fly_fleet``) from the beginning, moved and turned to start where each
vehicle is, flown by the same vehicles: a randomised airframe keeps its parameters (a helicopter its
tail rotor's trim) from one mission to the next, as a real one does after a battery swap, so the
flight-level evidence of :mod:`mavclass.verdicts.trim_evidence` sees one vehicle, not a new one
every minute; a rotorcraft also in the same air (its wind record is kept, fixed in the world: a
site's mean wind does not turn between two missions; a fixed-wing, which reboots, gets new air). A rotorcraft parked on the ground before and after carries on
seamlessly; any other vehicle (a fixed-wing, which has no ground to land on, or
a flight cut off) reboots: its ``time_boot_ms`` starts again, as after a battery
swap, so a reader starts a new segment rather than see a jump.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from ..airframes.fixedwing import FixedWing
from ..chunked import ChunkedFlights, start_flights
from .encoder import AUTOPILOTS, EmittedVehicle, PacketEncoder, declared_mav_type
from .schedule import HEARTBEAT_RATE_HZ, MessageClock, VehicleTelemetry, chunk_telemetry, wrap_pi

GENERATION_S = 30.0
MISSION_LIMIT_S = 300.0
CHUNK_S = 1.0
FIRST_CHUNK_S = 0.1
SIM_RATE = 100.0


@dataclass
class StreamChunk:
    """One chunk of the stream: packets with their stream time (s), in send order."""

    t_end: float
    packets: list[tuple[float, bytes]]
    truth: list[tuple[np.ndarray, np.ndarray]]  # per vehicle: stream time (T,) and states (T, 12) flown


def _empty_telemetry(boot_ms: int) -> VehicleTelemetry:
    z = np.zeros(0, np.int64)
    return VehicleTelemetry(z, np.zeros((0, 6), np.float32), z, np.zeros((0, 6), np.float32), z, boot_ms)


def _moved(x: np.ndarray, yaw: float, shift: np.ndarray) -> np.ndarray:
    """States (T, 12) turned by ``yaw`` about the vertical and moved horizontally by ``shift`` (2,)."""
    if yaw == 0.0 and not shift.any():
        return x
    c, s = math.cos(yaw), math.sin(yaw)
    out = np.array(x)
    for i in (0, 3):
        out[:, i] = c * x[:, i] - s * x[:, i + 1]
        out[:, i + 1] = s * x[:, i] + c * x[:, i + 1]
    out[:, 0] += shift[0]
    out[:, 1] += shift[1]
    out[:, 8] = wrap_pi(x[:, 8] + yaw)
    return out


class _Group:
    """The vehicles of one class, flown as one batch."""

    def __init__(self, kind: str, members: list[int], flights: ChunkedFlights) -> None:
        self.kind, self.members, self.flights = kind, members, flights
        self.first_sample = 0  # stream sample of the set-up's first sample
        self.yaw = np.zeros(len(members))
        self.shift = np.zeros((len(members), 2))
        self.last: np.ndarray | None = None  # last sample sent (N, 12), as moved


class StreamingFleet:
    """``fly_fleet``'s vehicles as an endless (``duration=None``) or finite stream of packet chunks.

    Parameters as :func:`sim.mavlink.fleet.fly_fleet`; ``start`` defaults to "beginning" (vehicles
    start their missions: a rotorcraft idles on the ground, then takes off), which needs no warm-up
    integration, so the first packet goes out at once; "random" joins each mission at a random
    point after a 3-s warm-up, as the training data does.
    """

    def __init__(self, vehicles: Sequence[tuple[str, int]], family: str = "missions", duration: float | None = None,
                 position_rate: float = 25.0, attitude_rate: float = 25.0, declare: str = "true",
                 seed: int | None = 0, jitter: float = 0.1, autopilot: str = "ardupilotmega", first_sysid: int = 1,
                 start: str = "beginning", wind: str | None = None, chunk_s: float = CHUNK_S,
                 first_chunk_s: float = FIRST_CHUNK_S) -> None:
        if duration is not None and not duration > 0:
            raise ValueError("duration must be positive (None: endless)")
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}")
        if family == "paper":
            start = "random"  # the paper's runs have no mission to begin
        self.family, self.wind, self.duration = family, wind, duration
        self.step_s = 1.0 / SIM_RATE
        self.chunk = max(int(round(chunk_s * SIM_RATE)), 1)
        self.first_chunk = max(int(round(first_chunk_s * SIM_RATE)), 1)
        self.total = None if duration is None else max(int(round(duration * SIM_RATE)), 1)
        rng = np.random.default_rng(seed)
        self._traj_rng, self._tel_rng, id_rng = (np.random.default_rng(s) for s in rng.integers(2**63, size=3))
        self.vehicles: list[EmittedVehicle] = []
        self.scenarios: list[str] = []
        self.renewals = 0  # new missions given so far
        self._groups: list[_Group] = []
        self._clocks: list[tuple[MessageClock, MessageClock, MessageClock]] = []
        first_seconds = GENERATION_S if duration is None or duration > GENERATION_S else duration
        sysid = first_sysid
        for kind, n in vehicles:
            if n == 0:
                continue
            flights = start_flights(family, kind, n, max(first_seconds, 0.03), SIM_RATE, self._traj_rng,
                                    start=start, wind=wind)
            members = list(range(len(self.vehicles), len(self.vehicles) + n))
            self._groups.append(_Group(kind, members, flights))
            for i in range(n):
                boot = int(self._tel_rng.integers(20_000, 1_200_000))
                self.vehicles.append(EmittedVehicle(sysid, kind, declared_mav_type(kind, declare, id_rng),
                                                    _empty_telemetry(boot), AUTOPILOTS[autopilot]))
                self.scenarios.append(flights.scenarios[i])
                self._clocks.append(tuple(MessageClock(r, jitter, np.random.default_rng(self._tel_rng.integers(2**63)))
                                          for r in (position_rate, attitude_rate, HEARTBEAT_RATE_HZ)))
                sysid += 1
        if not self.vehicles:
            raise ValueError("no vehicles to fly")
        self._boot = [v.telemetry.boot_ms for v in self.vehicles]
        self._encoder = PacketEncoder(self.vehicles)
        self.sample = 0  # stream sample of the last chunk's end

    def chunks(self) -> Iterator[StreamChunk]:
        """Fly and pack chunk after chunk until ``duration`` (for ever if None)."""
        size = self.first_chunk
        while self.total is None or self.sample < self.total - 1:
            m = size if self.total is None else min(size, self.total - 1 - self.sample)
            size = min(2 * size, self.chunk)  # chunks grow to CHUNK_S: the next one is flown while one is sent
            tels: list[VehicleTelemetry] = [v.telemetry for v in self.vehicles]
            truth: list = [None] * len(self.vehicles)
            for g in self._groups:
                _, states = g.flights.advance(m)
                k = np.arange(g.flights.sample - m, g.flights.sample + 1)
                tau = (g.first_sample + k) * self.step_s
                moved = np.stack([_moved(states[j], g.yaw[j], g.shift[j]) for j in range(len(g.members))])
                g.last = moved[:, -1]
                for j, vi in enumerate(g.members):
                    tels[vi] = chunk_telemetry(tau, moved[j], self._clocks[vi], self._boot[vi])
                    truth[vi] = (tau, moved[j])
            self.sample += m
            packets = list(self._encoder.encode(self.vehicles, tels))
            yield StreamChunk(self.sample * self.step_s, packets, truth)
            for g in self._groups:
                self._maybe_renew(g)

    def _maybe_renew(self, g: _Group) -> None:
        """New missions for a class whose vehicles have all finished, or whose set-up time is up."""
        flown = g.flights.sample * self.step_s
        limit = GENERATION_S if self.family == "paper" else MISSION_LIMIT_S
        if self.total is not None and (self.sample >= self.total - 1 or self.duration <= GENERATION_S):
            return  # one set-up covers the whole flight, as fly_fleet's does
        if not (g.flights.finished().all() or flown >= limit - 1e-9):
            return
        was_parked = g.flights.parked()
        start = "random" if self.family == "paper" else "beginning"
        args = (self.family, g.kind, len(g.members), GENERATION_S, SIM_RATE)
        air = None
        if g.flights.air is not None and not isinstance(g.flights.airframe, FixedWing):
            # the same air, fixed in the world: the new missions are turned to start at each vehicle's
            # heading, so their wind is turned back by as much. A rotorcraft's start does not depend
            # on the wind, so a probe of the same draws gives the turn before the set-up that uses it.
            probe = start_flights(*args, copy.deepcopy(self._traj_rng), start=start, wind=self.wind,
                                  drawn=g.flights.drawn)
            turn = np.array([float(wrap_pi(np.array(g.last[j][8] - probe.state[j][8]))) for j in range(len(g.members))])
            air = g.flights.air.turned(turn - g.yaw)
        new = start_flights(*args, self._traj_rng, start=start, wind=self.wind, drawn=g.flights.drawn,
                            air=air)  # the same vehicles fly them (a rotorcraft in the same air)
        now_parked = new.parked()
        for j, vi in enumerate(g.members):
            x0, last = new.state[j], g.last[j]
            yaw = float(wrap_pi(np.array(last[8] - x0[8])))
            c, s = math.cos(yaw), math.sin(yaw)
            g.yaw[j] = yaw
            g.shift[j] = last[:2] - np.array([c * x0[0] - s * x0[1], s * x0[0] + c * x0[1]])
            if not (was_parked[j] and now_parked[j]):  # not a seamless join: the autopilot reboots
                uptime = int(self._tel_rng.integers(5_000, 30_000))
                self._boot[vi] = uptime - int(round(self.sample * self.step_s * 1000.0))
            self.scenarios[vi] = new.scenarios[j]
        g.flights, g.first_sample = new, self.sample
        self.renewals += len(g.members)
