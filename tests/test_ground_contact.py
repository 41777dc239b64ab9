"""Rotorcraft ground contact: a vehicle standing on the ground is exactly still (so the classifier
can call it static), leaves it smoothly and comes back to it when it lands."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from mavclass.telemetry.motion import motion_score
from sim.airframes import get_airframe
from sim.autopilot.mission_plan import Leg, MissionPlan, MissionProgress
from sim.autopilot.rotor_missions import GROUND_Z
from sim.autopilot.rotorcraft import RotorcraftAutopilot
from sim.integrate import rollout
from sim.scenarios.missions import WIND_LIMITS, MissionFlight, fly_missions, mission_batch
from sim.wind import random_wind

ROTORCRAFT = ("quadcopter", "helicopter")


@functools.cache
def _whole(airframe: str) -> MissionFlight:
    """Whole flights from the mission start at 100 Hz: parked, take-off, climb (shared by tests)."""
    return fly_missions(airframe, 30, 12.0, 100.0, np.random.default_rng(4), start="beginning")


def _parked(f: MissionFlight) -> np.ndarray:
    """(N, T) samples with every analytic derivative exactly 0."""
    return (f.batch.derivatives == 0.0).all(axis=2)


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_beginning_starts_parked_at_the_mission_start(airframe: str) -> None:
    f = _whole(airframe)
    s0 = f.batch.states[:, 0]
    np.testing.assert_array_equal(s0[:, 0:3], f.plan.start)
    assert (s0[:, 2] == GROUND_Z).all()
    assert not s0[:, 3:8].any() and not s0[:, 9:12].any()
    assert (f.leg[:, 0] == 0).all() and _parked(f)[:, 0].all()
    assert all(name.endswith("@takeoff") for name in f.batch.scenarios)


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_parked_vehicle_is_exactly_still_in_gusty_wind(airframe: str) -> None:
    f = _whole(airframe)
    gust = f.wind - f.wind_estimate[:, None, :]
    assert gust.std() > 0.05 and np.linalg.norm(f.wind_estimate, axis=1).max() > 0.5  # it is windy
    n = 50  # 0.5 s: every idle hold lasts at least that long
    s, d = f.batch.states[:, :n], f.batch.derivatives[:, :n]
    assert _parked(f)[:, :n].all()
    np.testing.assert_array_equal(s, np.broadcast_to(s[:, :1], s.shape))  # not a bit of wobble
    assert (motion_score(s, d) < 1.0).all()
    # the whole parked stretch of each vehicle, however long, is static too
    for i in range(len(s)):
        k = int(np.argmin(_parked(f)[i]))
        assert k >= n
        assert motion_score(f.batch.states[i, :k], f.batch.derivatives[i, :k]) < 1.0


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_takeoff_from_parked_is_continuous(airframe: str) -> None:
    f = _whole(airframe)
    s = f.batch.states
    parked = _parked(f)
    lift = np.argmin(parked, axis=1)  # first sample off the ground
    assert (lift > 0).all()  # every vehicle took off within the recording
    assert not parked[np.arange(len(s))[:, None], np.minimum(lift[:, None] + np.arange(50), s.shape[1] - 1)].any()
    step = np.abs(np.diff(s, axis=1)).max(axis=(0, 1))
    # per 10 ms sample: no jump in position, velocity, attitude or rates anywhere (take-off included)
    assert (step[0:3] < 0.1).all() and (step[3:6] < 0.1).all(), step
    assert (step[6:9] < 0.03).all() and (step[9:12] < 0.1).all(), step
    rows = np.arange(len(s))
    first = s[rows, lift]
    assert np.abs(first[:, 3:6]).max() < 0.05 and np.abs(first[:, 2] - GROUND_Z).max() < 1e-3  # from rest
    later = s[rows, np.minimum(lift + 300, s.shape[1] - 1)]
    assert (later[:, 2] < GROUND_Z - 1.0).mean() > 0.8  # and it climbs
    assert s[..., 2].max() <= GROUND_Z + 0.01  # never into the ground


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_derivatives_zero_while_parked_and_match_the_states_elsewhere(airframe: str) -> None:
    f = _whole(airframe)
    s, d, t = f.batch.states, f.batch.derivatives, f.batch.time
    parked = _parked(f)
    assert 0.02 < parked.mean() < 0.9
    assert not d[parked].any()
    # away from the ground transitions (one-sided steps of the acceleration) the analytic
    # derivatives are the slopes of the recorded states
    edge = np.zeros_like(parked)
    change = parked[:, 1:] != parked[:, :-1]
    for k in range(-2, 3):
        edge[:, max(k, 0):change.shape[1] + min(k, 0)] |= change[:, max(-k, 0):change.shape[1] - max(k, 0)]
    edge[:, [0, -1]] = True
    slope = np.gradient(s, t, axis=1)
    free = ~edge & ~parked
    assert np.abs(slope[..., 0:3] - d[..., 0:3])[free].max() < 1e-3
    assert np.abs(slope[..., 3:6] - d[..., 3:6])[free].max() < 0.1
    # (rad/s^2: the central slope's error grows with the angular jerk of gusts, up to 12 m/s winds)
    assert np.abs(slope[..., 9:12] - d[..., 9:12])[free].max() < 0.7


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_landing_ends_parked(airframe: str) -> None:
    """A vehicle hovering 3 m up on its landing leg touches down and parks, in gusts."""
    n = 12
    rng = np.random.default_rng(2)
    starts = np.column_stack([rng.uniform(-5, 5, (n, 2)), np.full(n, -3.0)])
    legs = [[Leg((float(p[0]), float(p[1]), GROUND_Z), float(rng.uniform(0.6, 1.5)), "land")] for p in starts]
    plan = MissionPlan.from_legs(["land"] * n, starts, legs)
    pr = MissionProgress(plan)
    field = random_wind(n, 30.0, rng, *WIND_LIMITS[airframe])
    x0 = np.zeros((n, 12))
    x0[:, 0:3] = starts
    x0[:, 8] = rng.uniform(-np.pi, np.pi, n)
    frame = get_airframe(airframe)
    ap = RotorcraftAutopilot(frame, pr, np.zeros(n, bool), x0[:, 8], wind_estimate=field.mean)
    # 8 s: every vehicle touches down within ~5.1 s (measured), then stays parked for the rest
    ro = rollout(frame, x0, ap, dt=0.01, n_samples=800, wind=field, ground=ap.ground)
    s, d = ro.states, ro.derivatives
    parked = (d == 0.0).all(axis=2)
    assert ap.parked.all() and parked[:, -1].all() and pr.holding.all()
    k = np.argmax(parked, axis=1)  # touchdown sample
    assert k.max() <= s.shape[1] - 200  # parked for the last 2 s at least
    rows = np.arange(n)
    end = s[:, -1]
    assert (end[:, 2] == GROUND_Z).all() and not end[:, 3:8].any() and not end[:, 9:12].any()
    np.testing.assert_array_equal(end, s[rows, k])  # parked from touchdown on, nothing moves
    assert (parked[:, None, :] >= (np.arange(s.shape[1]) >= k[:, None])[:, None, :]).all()
    np.testing.assert_allclose(end[:, 0:2], starts[:, 0:2], atol=0.6)  # on the landing spot
    before = s[rows, k - 1]
    assert np.abs(before[:, 2] - GROUND_Z).max() < 0.05  # a small step at touchdown
    assert np.linalg.norm(before[:, 3:6], axis=1).max() < 0.5  # ~LAND_SPEED, gusts add a little
    assert motion_score(s[:, -100:], d[:, -100:]).max() < 1.0


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_random_starts_on_the_ground_start_parked(airframe: str) -> None:
    b = mission_batch(airframe, 150, 1.0, 50.0, np.random.default_rng(7))
    idle = np.array([name.endswith(("@takeoff", "@landed")) for name in b.scenarios])
    on_ground = (b.states[:, 0, 2] == GROUND_Z) & (b.derivatives[:, 0] == 0.0).all(axis=1)
    assert on_ground.sum() >= 3
    assert (idle | ~on_ground).all()  # parked ones are named for a ground phase
    assert not b.states[on_ground, 0, 3:8].any()


@pytest.mark.parametrize("start", ["random", "beginning"])
def test_same_seed_same_flights(start: str) -> None:
    # dt = 0.02 s: repeatability does not depend on the step, the step count is the cost
    a = fly_missions("quadcopter", 8, 3.0, 50.0, np.random.default_rng(3), dt=0.02, start=start)
    b = fly_missions("quadcopter", 8, 3.0, 50.0, np.random.default_rng(3), dt=0.02, start=start)
    np.testing.assert_array_equal(a.batch.states, b.batch.states)
    np.testing.assert_array_equal(a.batch.derivatives, b.batch.derivatives)
    np.testing.assert_array_equal(a.batch.controls, b.batch.controls)
    assert a.batch.scenarios == b.batch.scenarios


def test_unknown_start_is_an_error() -> None:
    with pytest.raises(ValueError, match="start"):
        fly_missions("quadcopter", 2, 1.0, 50.0, np.random.default_rng(0), start="middle")


def test_start_passes_through_generate_batch_and_fly_fleet() -> None:
    from sim.mavlink.fleet import fly_fleet
    from sim.scenarios import generate_batch

    b = generate_batch("missions", "helicopter", 3, 1.0, 50.0, np.random.default_rng(1), start="beginning")
    assert (b.states[:, 0, 2] == GROUND_Z).all() and not b.derivatives[:, 0].any()
    (v,) = fly_fleet([("quadcopter", 1)], duration=1.0, seed=1, sim_rate=50.0, start="beginning")
    assert v.states[0, 2] == GROUND_Z and v.scenario.endswith("@takeoff")
    with pytest.raises(ValueError, match="missions"):
        generate_batch("paper", "quadcopter", 1, 1.0, 50.0, np.random.default_rng(1), start="beginning")
