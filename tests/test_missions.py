"""The `missions` scenario family: closed-loop flights stay physical and follow their missions."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from sim.airframes import get_airframe
from sim.autopilot import quad_motor_speeds
from sim.autopilot.rotorcraft import heli_controls
from sim.scenarios.missions import MissionFlight, fly_missions, mission_batch
from sim.wind import random_wind

ROTORCRAFT = ("quadcopter", "helicopter")
AIRFRAMES = ("quadcopter", "fixed-wing", "helicopter")
DEG = np.pi / 180.0


def _since_change(a: np.ndarray, dt: float) -> np.ndarray:
    """(N, T) seconds since each row's value last changed (the recording start counts as a change)."""
    n, t = a.shape
    changed = np.ones((n, t), bool)
    changed[:, 1:] = a[:, 1:] != a[:, :-1]
    idx = np.where(changed, np.arange(t), 0)
    np.maximum.accumulate(idx, axis=1, out=idx)
    return (np.arange(t) - idx) * dt


def assert_physical(f: MissionFlight) -> None:
    """The bounds of the brief: what such aircraft fly, and actuators within their ranges."""
    b = f.batch
    s = b.states
    assert np.isfinite(s).all() and np.isfinite(b.derivatives).all()
    ref = f.drawn is None  # reference airframes: the paper vehicles' envelopes; else the drawn ranges
    frame = get_airframe(b.airframe) if ref else f.drawn.frame
    for k in range(0, b.controls.shape[1], 7):
        np.testing.assert_allclose(frame.clip_control(b.controls[:, k]), b.controls[:, k], atol=1e-9)
    roll, pitch = s[..., 6], s[..., 7]
    p, q, r = s[..., 9], s[..., 10], s[..., 11]
    if b.airframe in ROTORCRAFT:
        tilt = np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1, 1))
        assert tilt.max() <= (35 if ref else 50) * DEG, tilt.max() / DEG
        assert np.abs(p).max() <= (3.0 if ref else 4.5) and np.abs(q).max() <= (3.0 if ref else 4.5)
        assert np.abs(r).max() <= (2.0 if ref else 4.0)
        speed = {"quadcopter": 22.0, "helicopter": 32.0}[b.airframe]
        assert np.linalg.norm(s[..., 3:6], axis=-1).max() <= (15.0 if ref else speed)
        assert s[..., 2].max() <= 0.05  # never below the ground
    else:
        assert np.abs(roll).max() <= (45 if ref else 62) * DEG, np.abs(roll).max() / DEG
        assert np.abs(pitch).max() <= (25 if ref else 32) * DEG
        airspeed = np.linalg.norm(s[..., 3:6] - f.wind, axis=-1)
        lo, hi = (12.0, 30.0) if ref else (6.5, 34.0)
        assert lo <= airspeed.min() and airspeed.max() <= hi, (airspeed.min(), airspeed.max())
        assert np.abs(s[..., 9:12]).max() <= 2.0
        assert s[..., 2].max() < -0.5  # airborne all the time (no ground model)


@functools.cache
def _flights(airframe: str, airframes: str = "reference") -> MissionFlight:
    """50 seeded missions per airframe, long enough to pass several targets (shared by tests).

    Integrated at dt = 0.02 s (the recording's own sample interval; the default is 0.01): the
    step count, not the vehicle count, sets the cost, and the checks here are about following
    missions and staying physical, not integration error (tests/test_sim_numerics.py has those)."""
    seconds = 60.0 if airframe == "fixed-wing" else 40.0
    return fly_missions(airframe, 50, seconds, 50.0, np.random.default_rng(20261212), dt=0.02,
                        airframes=airframes)


@pytest.fixture(params=[(a, m) for m in ("reference", "random") for a in AIRFRAMES], ids=lambda p: "-".join(p))
def flights(request: pytest.FixtureRequest) -> MissionFlight:
    return _flights(*request.param)


def test_missions_stay_physical(flights: MissionFlight) -> None:
    assert_physical(flights)
    assert len(flights.batch) == 50 and flights.batch.states.shape[1] == flights.batch.time.size


def test_actuators_move_smoothly(flights: MissionFlight) -> None:
    """No actuator steps, even when a target switches (shaped commands): bounded change per
    20 ms sample and bounded angular accelerations."""
    b = flights.batch
    step = np.abs(np.diff(b.controls, axis=1)).max(axis=1)  # (N, 4)
    limit = np.array({"quadcopter": [20.0] * 4,  # rad/s of motor speed (hover 202)
                      "helicopter": [1.0, 0.2, 0.03, 0.03],  # N, N, rad, rad
                      "fixed-wing": [0.03, 0.03, 0.03, 0.03]}[b.airframe])  # throttle, rad
    ap = b.airframe_params
    if ap is not None:  # drawn vehicles: a tenth of each actuator's scale per sample
        if b.airframe == "quadcopter":
            scale = ap["omega_max"][:, None] * np.ones(4)
        elif b.airframe == "helicopter":
            scale = (ap["m"] * 9.81)[:, None] * [1, 1, 0, 0] + [0, 0, 0.5, 0.5]
        else:
            scale = np.ones((len(b), 4))
        limit = 0.1 * scale
    assert (step <= limit).all(), step.max(axis=0)
    # rad/s^2; drawn multirotors have ATC_ACCEL limits up to 3400 deg/s^2
    assert np.abs(b.derivatives[..., 9:12]).max() < (15.0 if ap is None else 60.0)


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_rotorcraft_follow_legs_and_hold(airframe: str) -> None:
    f = _flights(airframe)
    s = f.batch.states
    dt = f.batch.time[1]
    rows = np.arange(len(f.plan))[:, None]
    tgt = f.plan.target[rows, f.leg]
    prev = np.where((f.leg > 0)[..., None], f.plan.target[rows, np.maximum(f.leg - 1, 0)],
                    f.plan.start[:, None, :])
    seg = tgt - prev
    length = np.linalg.norm(seg, axis=-1, keepdims=True)
    unit = seg / np.maximum(length, 1e-9)
    rel = s[..., 0:3] - prev
    along = np.clip(np.sum(rel * unit, axis=-1, keepdims=True), 0.0, length)
    off_leg = np.linalg.norm(rel - along * unit, axis=-1)
    settled = _since_change(f.leg * 2 + f.holding, dt) > 8.0
    flying = settled & ~f.holding
    holding = settled & f.holding
    assert flying.sum() > 1000 and holding.sum() > 500
    assert off_leg[flying].max() < 1.5, off_leg[flying].max()
    assert np.linalg.norm(s[..., 0:3] - tgt, axis=-1)[holding].max() < 1.0

    # every target left behind was actually reached: hold points closely, fly-through points nearby
    n_adv = 0
    for i, k in zip(*np.nonzero(f.leg[:, 1:] != f.leg[:, :-1]), strict=True):
        old = f.leg[i, k]
        d = np.linalg.norm(s[i, k, 0:3] - f.plan.target[i, old])
        tol = 0.7 if f.plan.hold[i, old] > 0 else 5.0
        assert d < tol, (i, k, d)
        n_adv += 1
    assert n_adv >= 25  # about one target or more per vehicle in 40 s


def test_fixed_wing_follows_legs_and_circles() -> None:
    f = _flights("fixed-wing")
    s = f.batch.states
    dt = f.batch.time[1]
    rows = np.arange(len(f.plan))[:, None]
    tgt = f.plan.target[rows, f.leg]
    prev = np.where((f.leg > 0)[..., None], f.plan.target[rows, np.maximum(f.leg - 1, 0)],
                    f.plan.start[:, None, :])
    radius = f.plan.radius[rows, f.leg]
    seg = (tgt - prev)[..., :2]
    unit = seg / np.maximum(np.linalg.norm(seg, axis=-1, keepdims=True), 1e-9)
    rel = (s[..., 0:3] - prev)[..., :2]
    cross = np.abs(rel[..., 0] * unit[..., 1] - rel[..., 1] * unit[..., 0])
    settled = _since_change(f.leg * 2 + f.holding, dt) > 40.0
    straight = settled & ~f.holding
    circling = settled & f.holding & (radius > 0)
    assert straight.sum() > 500 and circling.sum() > 500
    assert cross[straight].max() < 25.0, cross[straight].max()
    d_centre = np.linalg.norm((s[..., 0:3] - tgt)[..., :2], axis=-1)
    assert np.abs(d_centre - radius)[circling].max() < 25.0
    # altitude is held while circling
    assert np.abs(-s[..., 2] + tgt[..., 2])[circling].max() < 10.0
    adv = np.nonzero(f.leg[:, 1:] != f.leg[:, :-1])
    passed = []
    for i, k in zip(*adv, strict=True):
        old = f.leg[i, k]
        d = np.linalg.norm(s[i, k, 0:2] - f.plan.target[i, old, :2])
        # most pass 30 m away (the switching distance); after a sharp turn onto a short leg the
        # turn radius (up to ~85 m at 35 deg bank) can leave them further out; loiters end on the circle
        tol = f.plan.radius[i, old] + 40.0 if f.plan.radius[i, old] > 0 else 100.0
        assert d < tol, (i, k, d)
        passed.append(d)
    assert len(passed) >= 15
    assert np.median(passed) < 40.0


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_short_flights_cover_mission_phases(airframe: str) -> None:
    """Short recordings start anywhere in a mission, not only at take-off; a few sit still."""
    b = mission_batch(airframe, 200, 2.0, 50.0, np.random.default_rng(7))
    phases = {name.split("@")[1] for name in b.scenarios}
    kinds = {name.split("@")[0] for name in b.scenarios}
    assert all(name.startswith("mission:") and len(name) <= 32 for name in b.scenarios)
    assert len(kinds) >= 4
    phase = np.array([name.split("@")[1] for name in b.scenarios])
    s0 = b.states[:, 0]
    h_speed0 = np.hypot(s0[:, 3], s0[:, 4])
    if airframe in ROTORCRAFT:
        assert {"takeoff", "cruise", "hold", "land"} <= phases, phases
        speed = np.linalg.norm(b.states[..., 3:6], axis=-1).max(axis=1)
        still = np.mean(speed < 0.3)
        assert 0.0 < still < 0.3, still
        # the names match what the vehicles are doing when the recording starts
        # (< 1.5: a drawn fast quad may still be settling into a hold at the warm-up's end)
        assert (h_speed0[np.isin(phase, ["takeoff", "hold", "landed"])] < 1.5).all()
        assert (-s0[phase == "landed", 2] < 1.0).all()  # within reach_hold of the ground point
        assert np.median(h_speed0[phase == "cruise"]) > 1.0
    else:
        assert {"launch", "climb", "cruise", "loiter", "approach"} <= phases, phases
        assert np.median(np.abs(s0[phase == "loiter", 6])) > 10 * DEG
        assert (-s0[np.isin(phase, ["launch", "approach", "flare"]), 2] < 60.0).all()
    assert len(phases) >= 6


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_same_seed_same_flights(airframe: str) -> None:
    a = mission_batch(airframe, 6, 2.0, 100.0, np.random.default_rng(3))
    b = mission_batch(airframe, 6, 2.0, 100.0, np.random.default_rng(3))
    c = mission_batch(airframe, 6, 2.0, 100.0, np.random.default_rng(4))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.controls, b.controls)
    assert a.scenarios == b.scenarios
    assert not np.allclose(a.states, c.states)


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_recorded_derivatives_match_the_recorded_states(airframe: str) -> None:
    """Sample k's analytic derivative belongs to sample k (no shift between warm-up and recording)."""
    b = mission_batch(airframe, 10, 3.0, 100.0, np.random.default_rng(8))
    dt = b.time[1] - b.time[0]
    slope = np.diff(b.states[..., 0:3], axis=1) / dt
    mid = 0.5 * (b.derivatives[:, 1:, 0:3] + b.derivatives[:, :-1, 0:3])
    # the trapezoid rule on positions is good to ~1e-3 m/s here; a one-sample shift between
    # states and derivatives would show as |acceleration| * dt, up to ~0.05 m/s
    assert np.abs(slope - mid).max() < 2e-3
    shifted = np.abs(slope[:, 1:] - b.derivatives[:, 1:-1, 0:3]).max()
    assert shifted > 5e-3  # the check above can tell


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_wind_on_and_off(airframe: str) -> None:
    calm = fly_missions(airframe, 20, 5.0, 50.0, np.random.default_rng(5), wind=False)
    windy = fly_missions(airframe, 20, 5.0, 50.0, np.random.default_rng(5), wind=True)
    assert_physical(calm)
    assert_physical(windy)
    assert not calm.wind.any()
    mean_speed = np.linalg.norm(windy.wind_estimate, axis=1)
    # drawn vehicles: the wind limit scales with size (and what the vehicle can fly against)
    assert (mean_speed <= windy.drawn.limits["wind_max"] + 1e-9).all() and mean_speed.max() > 0.5
    assert mean_speed.max() <= 12.0  # the largest drawn vehicles' limit (sim/airframes/ranges.py)
    gust = windy.wind - windy.wind_estimate[:, None, :]
    assert gust.std() > 0.05 and np.abs(gust).max() < 5.0
    assert not np.allclose(calm.batch.states, windy.batch.states)


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_long_missions_stay_physical(airframe: str) -> None:
    """Long flights (integrators, yaw growing through many turns, mission ends) stay physical.

    90-120 s at dt = 0.02 s (the step count, not the vehicle count, sets the cost); the
    streaming simulator's tests fly endless renewed missions on top of this."""
    seconds = 120.0 if airframe == "fixed-wing" else 90.0  # a plane may loiter a minute on one point
    f = fly_missions(airframe, 2, seconds, 10.0, np.random.default_rng(11), dt=0.02)
    assert_physical(f)
    # the mission goes on for the whole recording (or, started in its final hold, stays landed)
    last = f.plan.n_legs - 1
    assert ((f.leg[:, -1] - f.leg[:, 0] >= 1) | (f.leg[:, 0] >= last)).all()  # (a plane may loiter long)
    assert (f.leg[:, -1] - f.leg[:, 0] >= 2).any()


def test_wind_field_is_seeded_smooth_and_sized() -> None:
    a = random_wind(200, 120.0, np.random.default_rng(1), max_mean=6.0, gust_sigma=1.0)
    b = random_wind(200, 120.0, np.random.default_rng(1), max_mean=6.0, gust_sigma=1.0)
    np.testing.assert_array_equal(a(37.3), b(37.3))
    assert np.linalg.norm(a.mean, axis=1).max() <= 6.0 and not a.mean[:, 2].any()
    t = np.arange(0.0, 120.0, 0.05)
    w = np.stack([a(ti) for ti in t], axis=1) - a.mean[:, None, :]
    std = w[..., 0].std(axis=1)
    assert 0.1 < np.median(std) < 1.2
    assert np.abs(np.diff(w, axis=1)).max() < 0.3  # no jumps between 50 ms samples
    assert a.shifted(10.0)(5.0) == pytest.approx(a(15.0))


def test_quad_mixer_inverse_gives_the_wanted_thrust_and_torques() -> None:
    frame = get_airframe("quadcopter")
    P = frame.params
    rng = np.random.default_rng(0)
    thrust = rng.uniform(3.0, 8.0, 50)
    tau = rng.uniform(-0.05, 0.05, (50, 3)) * [1, 1, 0.2]
    w = quad_motor_speeds(frame, thrust, tau)
    x = np.zeros((50, 12))
    d = frame.derivative(x, w)
    np.testing.assert_allclose(d[:, 5], P.g - thrust / P.m, atol=1e-9)  # level: thrust straight up
    np.testing.assert_allclose(d[:, 9:12], tau / [P.Ixx, P.Iyy, P.Izz], atol=1e-9)


def test_heli_controls_give_the_wanted_thrust_and_torques() -> None:
    frame = get_airframe("helicopter")
    P = frame.params
    rng = np.random.default_rng(0)
    thrust = rng.uniform(10.0, 20.0, 50)
    tau = rng.uniform(-0.5, 0.5, (50, 3))
    u = heli_controls(frame, thrust, tau)
    d = frame.derivative(np.zeros((50, 12)), u)
    np.testing.assert_allclose(d[:, 5], P.g - thrust / P.m, atol=1e-9)
    np.testing.assert_allclose(d[:, 9:12], tau / [P.Ixx, P.Iyy, P.Izz], atol=1e-9)
