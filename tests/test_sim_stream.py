"""The streamed simulator: chunked flights equal whole ones, endless streams renew missions in bounded
memory, and a ``--speed 0`` recording carries the simulated time."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pytest
from chunked_flights import chunked_states
from click.testing import CliRunner
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sim.chunked import start_flights
from sim.mavlink import live_fleet
from sim.mavlink.fleet import fly_fleet
from sim.mavlink.live_fleet import StreamingFleet
from sim.scenarios import generate_batch

FLEET = [("quadcopter", 1), ("fixed-wing", 1), ("helicopter", 1)]


def flown(chunks: list, vehicle: int) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle's whole (time, states) from the chunks (each chunk repeats the previous last sample)."""
    t = np.concatenate([chunks[0].truth[vehicle][0][:1]] + [c.truth[vehicle][0][1:] for c in chunks])
    x = np.concatenate([chunks[0].truth[vehicle][1][:1]] + [c.truth[vehicle][1][1:] for c in chunks])
    return t, x


def test_a_streamed_fleet_flies_exactly_what_fly_fleet_flies_whatever_the_chunks():
    fleet = StreamingFleet(FLEET, duration=1.5, seed=3)
    chunks = list(fleet.chunks())
    whole = fly_fleet(FLEET, duration=1.5, seed=3, start="beginning")
    for i, f in enumerate(whole):
        t, x = flown(chunks, i)
        assert np.array_equal(t, f.time) and np.array_equal(x, f.states), f"vehicle {i + 1} differs"
        assert fleet.scenarios[i] == f.scenario and fleet.vehicles[i].declared_type == f.vehicle.declared_type
    # other chunk sizes: the same packets, byte for byte (message clocks are drawn message by message)
    other = StreamingFleet(FLEET, duration=1.5, seed=3, chunk_s=0.37, first_chunk_s=0.05)
    assert [p for c in other.chunks() for p in c.packets] == [p for c in chunks for p in c.packets]
    assert len(chunks) == 4 and sum(len(c.packets) for c in chunks) > 3 * 2 * 1.4 * 25 * 0.95


@pytest.mark.parametrize("family, kind, start", [("missions", "quadcopter", "random"), ("paper", "quadcopter", "random")])
def test_chunked_flights_from_a_random_mission_point_and_paper_runs_equal_whole_ones(family, kind, start):
    whole = generate_batch(family, kind, 2, 1.5, 100.0, np.random.default_rng(8), start=start)
    flights = start_flights(family, kind, 2, 1.5, 100.0, np.random.default_rng(8), start=start)
    assert np.array_equal(chunked_states(flights, (7, 60, 82)), whole.states)
    assert flights.scenarios == whole.scenarios


def test_an_endless_stream_gives_new_missions_and_stays_in_bounded_memory(monkeypatch):
    monkeypatch.setattr(live_fleet, "MISSION_LIMIT_S", 0.4)  # cut missions short: renewals come at once
    monkeypatch.setattr(live_fleet, "GENERATION_S", 1.0)
    fleet = StreamingFleet([("quadcopter", 1), ("fixed-wing", 1)], duration=None, seed=11, chunk_s=0.1,
                           first_chunk_s=0.1)
    first = [g.flights.drawn.record() for g in fleet._groups]
    it = fleet.chunks()
    chunks = [next(it) for _ in range(6)]
    used = []
    tracemalloc.start()
    try:
        for _ in range(2):  # anything kept per sample would grow by ~28 kB over 4 chunks
            for _ in range(4):
                next(it)
            gc.collect()
            used.append(tracemalloc.get_traced_memory()[0])
    finally:
        tracemalloc.stop()
    assert fleet.renewals >= 3, "vehicles get new missions"
    # ... flown by the same vehicles: every drawn airframe parameter and autopilot limit is kept
    for g, before in zip(fleet._groups, first, strict=True):
        after = g.flights.drawn.record()
        assert after.keys() == before.keys() and all(np.array_equal(after[k], before[k]) for k in before)
    assert used[1] - used[0] < 12_000, f"memory grew by {used[1] - used[0]} bytes over 4 chunks"
    # the quadcopter idles on the ground when cut (its idle hold is longer than 0.4 s for this seed):
    # it carries on where it stood, on the same clock; the fixed-wing reboots (time_boot_ms drops)
    t_q, x_q = flown(chunks, 0)
    assert np.abs(np.diff(x_q[:, :3], axis=0)).max() < 1e-9, "a parked quadcopter stays put across missions"
    boots = [[], []]
    parser = mavlink2.MAVLink(None)
    for c in chunks:
        for _, p in c.packets:
            m = parser.parse_char(p)
            if m.get_type() == "ATTITUDE":
                boots[m.get_srcSystem() - 1].append(m.time_boot_ms)
    assert np.all(np.diff(boots[0]) > 0) and np.any(np.diff(boots[1]) < 0)


def test_renewed_missions_keep_a_rotorcraft_s_airframe_and_its_wind_fixed_in_the_world(monkeypatch):
    """A vehicle's next mission is turned to start at its heading; its wind is turned back by as much,
    so the wind stays put in the world (the flight-level trim evidence needs one wind per flight)."""
    monkeypatch.setattr(live_fleet, "MISSION_LIMIT_S", 0.4)
    monkeypatch.setattr(live_fleet, "GENERATION_S", 1.0)
    fleet = StreamingFleet([("helicopter", 3)], duration=None, seed=5, chunk_s=0.1, first_chunk_s=0.1,
                           start="beginning")
    g = fleet._groups[0]

    def world_wind() -> np.ndarray:
        c, s = np.cos(g.yaw), np.sin(g.yaw)
        m = g.flights.air.mean
        return np.stack([c * m[:, 0] - s * m[:, 1], s * m[:, 0] + c * m[:, 1]], axis=1)

    first, params = world_wind(), g.flights.drawn.record()
    assert np.abs(first).max() > 0.5, "this seed flies in wind"
    it = fleet.chunks()
    turns = []
    for _ in range(12):
        next(it)
        turns.append(g.yaw.copy())
        assert np.allclose(world_wind(), first, atol=1e-9), (world_wind(), first)
    assert fleet.renewals >= 3 and np.ptp(np.array(turns), axis=0).max() > 0.1, "missions renewed and turned"
    assert all(np.array_equal(g.flights.drawn.record()[k], v) for k, v in params.items())


def test_sim_speed_0_recording_is_stamped_with_the_simulated_time(tmp_path):
    from mavclass.cli.main import cli

    rec = tmp_path / "f.tlog"
    res = CliRunner().invoke(cli, ["sim", "--duration", "2", "--speed", "0", "--to", "udpout:127.0.0.1:9",
                                   "--record", str(rec), "--vehicles", "quadcopter:1,helicopter:1"])
    assert res.exit_code == 0, res.output
    wall = float(res.stdout.splitlines()[-1].split(" s of flight in ")[1].split()[0])
    assert "\r" not in res.stderr, "no progress bar when stderr is not a terminal"
    conn = mavutil.mavlink_connection(str(rec))
    offsets: dict[int, list[float]] = {1: [], 2: []}
    stamps = []
    try:
        while (m := conn.recv_match(type="ATTITUDE")) is not None:
            stamps.append(m._timestamp)
            offsets[m.get_srcSystem()].append(m._timestamp - m.time_boot_ms / 1000.0)
    finally:
        conn.close()  # an unclosed handle warns later, inside whichever test collects it
    assert stamps[-1] - stamps[0] > 1.9, f"the recording spans {stamps[-1] - stamps[0]:.2f} s (flown in {wall} s)"
    for sysid, off in offsets.items():  # record stamps follow each vehicle's own clock, to the millisecond
        assert np.ptp(off) < 2e-3, (sysid, np.ptp(off))
