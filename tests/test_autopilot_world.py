"""The autopilot telemetry world: seeded, inside its ranges, GPS steps at the GPS rate, bounded drift,
and the default world untouched."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from sim.mavlink.autopilot_world import (
    DEG,
    TELEMETRY_WORLDS,
    AutopilotRanges,
    autopilot_telemetry,
    draw_world,
    estimator_error,
    hold_repeats,
)
from sim.mavlink.schedule import vehicle_telemetry


def _line_flight(seconds: float = 20.0, rate: float = 100.0, speed: float = 5.0, accel: float = 0.0):
    """A level flight north at ``speed`` m/s (plus ``accel`` m/s^2), wings level: the truth is known."""
    t = np.arange(int(seconds * rate) + 1) / rate
    st = np.zeros((t.size, 12))
    st[:, 0] = speed * t + 0.5 * accel * t**2
    st[:, 3] = speed + accel * t
    st[:, 2] = -30.0
    return t, st


def _world(**changes):
    w = draw_world(np.random.default_rng(5))
    return type(w)(**{**w.as_dict(), **changes})


def test_seeded_draws_and_telemetry_are_reproducible() -> None:
    t, st = _line_flight()
    a = autopilot_telemetry(t, st, draw_world(np.random.default_rng(1)), np.random.default_rng(2), boot_ms=50_000)
    b = autopilot_telemetry(t, st, draw_world(np.random.default_rng(1)), np.random.default_rng(2), boot_ms=50_000)
    c = autopilot_telemetry(t, st, draw_world(np.random.default_rng(1)), np.random.default_rng(3), boot_ms=50_000)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.attitude, b.attitude)
    assert np.array_equal(a.position_time_ms, b.position_time_ms)
    assert not np.array_equal(a.attitude, c.attitude)


def test_draws_honour_their_ranges() -> None:
    ranges = AutopilotRanges()
    rng = np.random.default_rng(0)
    worlds = [draw_world(rng, ranges) for _ in range(400)]
    for f in fields(ranges):
        lo, hi = getattr(ranges, f.name)
        if f.name == "level_bias":
            vals = np.array([abs(getattr(w, k)) for w in worlds for k in ("roll_bias", "pitch_bias")])
        else:
            vals = np.array([getattr(w, f.name) for w in worlds])
        assert vals.min() >= lo and vals.max() <= hi, f.name
        assert vals.max() - vals.min() > 0.5 * (hi - lo), f"{f.name}: draws do not spread over the range"
    assert {np.sign(w.roll_bias) for w in worlds} == {-1.0, 1.0}
    narrow = AutopilotRanges(attitude_rate=(10.0, 10.0), hold_share=(0.0, 0.0))
    assert all(draw_world(rng, narrow).attitude_rate == 10.0 for _ in range(5))


def test_message_rates_follow_the_world() -> None:
    t, st = _line_flight(seconds=60.0)
    w = _world(attitude_rate=40.0, position_rate=3.0, jitter=0.2)
    tel = autopilot_telemetry(t, st, w, np.random.default_rng(0))
    span = 60.0
    assert abs(tel.attitude_time_ms.size / span - 40.0) < 1.0
    assert abs(tel.position_time_ms.size / span - 3.0) < 0.2


def test_position_steps_at_the_gps_rate() -> None:
    """The estimate error is smooth between fusions and jumps at them: its second difference peaks there."""
    t, st = _line_flight(seconds=30.0, accel=0.2)
    for gps_rate in (5.0, 8.0):
        w = _world(gps_rate=gps_rate, gps_pos_noise=0.5, accel_noise=0.02, gain=0.3)
        ep, _, fuse = estimator_error(t, st, w, np.random.default_rng(4))
        assert abs(fuse.size / 30.0 - gps_rate) < 0.2
        jumps = np.abs(np.diff(ep[:, 0]))
        at_fusion = jumps[fuse[fuse > 0] - 1]
        between = np.delete(jumps, fuse[fuse > 0] - 1)
        assert np.median(at_fusion) > 5 * np.median(between)


def test_lag_shows_as_a_position_lag_in_steady_flight() -> None:
    """Fused toward a fix ``lag`` s old, the estimate trails a steady 5 m/s flight by about 5 * lag."""
    t, st = _line_flight(seconds=60.0, speed=5.0)
    for lag in (0.1, 0.3):
        w = _world(gps_lag=lag, gps_pos_noise=0.05, gps_vel_noise=0.03, accel_noise=0.02, gain=0.3)
        ep, _, _ = estimator_error(t, st, w, np.random.default_rng(1))
        assert ep[t > 20, 0].mean() == pytest.approx(-5.0 * lag, abs=0.1)


def test_baro_drift_stays_bounded() -> None:
    """The vertical error wanders like the baro's random walk: over 10 min within a few times its sd."""
    t, st = _line_flight(seconds=600.0, rate=20.0)
    ends = []
    for seed in range(40):
        w = _world(baro_drift=1.0, baro_noise=0.2, accel_noise=0.02, gain=0.3)
        ep, _, _ = estimator_error(t, st, w, np.random.default_rng(seed))
        assert np.abs(ep[:, 2]).max() < 5.0
        ends.append(ep[-1, 2])
    assert 0.5 < np.std(ends) < 1.6  # sd 1 m after 600 s, by construction of the range


def test_attitude_noise_bias_and_gyro_noise() -> None:
    t, st = _line_flight(seconds=60.0)
    w = _world(roll_bias=1.2, pitch_bias=-0.7, vibration=0.5, gyro_noise=0.01, hold_share=0.0, attitude_rate=50.0,
               wobble=0.0)
    tel = autopilot_telemetry(t, st, w, np.random.default_rng(3))
    att = tel.attitude.astype(float)
    assert att[:, 0].mean() == pytest.approx(1.2 * DEG, abs=0.05 * DEG)
    assert att[:, 1].mean() == pytest.approx(-0.7 * DEG, abs=0.05 * DEG)
    assert att[:, 0].std() == pytest.approx(0.5 * DEG, rel=0.1)
    assert att[:, 3].std() == pytest.approx(0.01, rel=0.1)


def test_held_samples_repeat_the_previous_value() -> None:
    vals = np.arange(1000, dtype=float)[:, None] * np.ones((1, 3))
    held = hold_repeats(vals, 0.2, np.random.default_rng(0))
    repeats = np.all(np.diff(held, axis=0) == 0, axis=1)
    assert 0.15 < repeats.mean() < 0.25
    assert np.all(np.diff(held[:, 0]) >= 0) and held[0, 0] == 0
    assert hold_repeats(vals, 0.0, np.random.default_rng(0)) is vals


def test_default_world_unchanged_bit_for_bit() -> None:
    """The fast path's default world is still vehicle_telemetry plus loss masks, draw for draw."""
    from mavclass.telemetry.fastpath import tracks_from_batch
    from sim.scenarios import generate_batch

    batch = generate_batch("missions", "quadcopter", 2, 12.0, 100.0, np.random.default_rng(0))
    for world in (None, "default"):
        kw = {} if world is None else {"telemetry_world": world}
        tracks = tracks_from_batch(batch, 12.5, 25.0, loss=0.1, rng=np.random.default_rng(7), boot_ms=40_000, **kw)
        rng = np.random.default_rng(7)
        for i, tr in enumerate(tracks):
            tel = vehicle_telemetry(batch.time, batch.states[i], 12.5, 25.0, 0.1, rng, 40_000)
            kp = rng.random(tel.position_time_ms.shape[0]) >= 0.1
            ka = rng.random(tel.attitude_time_ms.shape[0]) >= 0.1
            pt, pv = _stream(tr, "position")
            at, av = _stream(tr, "attitude")
            assert np.array_equal(pt, tel.position_time_ms[kp]) and np.array_equal(pv, tel.position[kp])
            assert np.array_equal(at, tel.attitude_time_ms[ka]) and np.array_equal(av, tel.attitude[ka])


def _stream(track, name: str):
    s = getattr(track, name)
    return np.asarray(s.time_ms), np.asarray(s.values)


def test_autopilot_world_through_the_fast_path() -> None:
    from mavclass.telemetry.fastpath import tracks_from_batch, windows_from_batch
    from mavclass.training.plan import TELEMETRY_WORLDS as PLAN_WORLDS
    from sim.scenarios import generate_batch

    assert PLAN_WORLDS == TELEMETRY_WORLDS
    batch = generate_batch("missions", "fixed-wing", 3, 14.0, 100.0, np.random.default_rng(1))
    a = windows_from_batch(batch, rng=np.random.default_rng(2), seconds=10.0, telemetry_world="autopilot")
    b = windows_from_batch(batch, rng=np.random.default_rng(2), seconds=10.0, telemetry_world="autopilot")
    d = windows_from_batch(batch, rng=np.random.default_rng(2), seconds=10.0)
    assert len(a) == 3 and np.array_equal(a.states, b.states)
    assert not np.allclose(a.states[..., 6], d.states[..., 6], atol=1e-4)
    with pytest.raises(ValueError, match="telemetry world"):
        tracks_from_batch(batch, telemetry_world="px4")


def test_recipe_key_and_settings() -> None:
    """A recipe names the world under [data]; a misspelt world is refused, naming the key."""
    from mavclass.training.plan import data_plan
    from mavclass.training.sources import TelemetrySettings

    assert data_plan({"families": ["missions"], "telemetry_world": "autopilot"}).telemetry_world == "autopilot"
    assert data_plan({"families": ["missions"]}).telemetry_world == "default"
    with pytest.raises(ValueError, match="data.telemetry_world"):
        data_plan({"telemetry_world": "px4"})
    assert "world" not in TelemetrySettings().as_dict()  # default settings' record unchanged
    assert TelemetrySettings(world="autopilot").as_dict()["world"] == "autopilot"
