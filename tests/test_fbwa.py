"""ArduPlane FBWA for the randomised fixed-wings: the sticks' bank and pitch, the pilot who keeps the
plane flying, the ``fbwa`` mission kind (randomised vehicles only), chunked = whole flights."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from chunked_flights import chunked_states

from sim.airframes.ranges import draw_airframes
from sim.autopilot.fbwa import (
    FULL,
    IDLE,
    PTCH_LIM_MAX,
    PTCH_LIM_MIN,
    STAB_PITCH_DOWN,
    FbwaPilot,
    StickLeg,
)
from sim.autopilot.fixedwing import FixedWingAutopilot, WingGains
from sim.autopilot.mission_plan import MissionPlan, MissionProgress
from sim.autopilot.wing_missions import VEHICLE_KINDS, speed_map, stick_spell, wing_mission
from sim.chunked import start_flights
from sim.integrate import rollout
from sim.scenarios import generate_batch
from sim.scenarios.missions import setup_missions

DEG = np.pi / 180.0
FIELD = (0.0, 0.0, -90.0)
DT = 0.02


def _fly(spells: list[list[StickLeg]], seed: int, seconds: float, rate: float = 10.0):
    """Drawn planes flying the given stick spells from level flight at 90 m (calm air):
    (states (N, T, 12), airspeed (N, T), drawn vehicles, autopilot)."""
    n = len(spells)
    drawn = draw_airframes("fixed-wing", n, np.random.default_rng(seed))
    lim = drawn.limits
    plan = MissionPlan.from_legs(["fbwa"] * n, np.tile(FIELD, (n, 1)), spells)
    pr = MissionProgress(plan)
    ap = FixedWingAutopilot(drawn.frame, pr, gains=replace(WingGains(), bank_max=lim["bank_max"], lift_on_reference=True),
                            pilot=FbwaPilot.for_vehicles(plan, lim))
    v0 = 0.5 * (lim["cruise_lo"] + lim["cruise_hi"])
    x0 = np.zeros((n, 12))
    x0[:, 2] = FIELD[2]
    x0[:, 3] = v0
    x0[:, 7] = ap.alpha_for_lift(v0, np.ones(n))
    every = int(round(1.0 / (rate * DT)))
    run = rollout(drawn.frame, x0, ap, dt=DT, n_samples=int(seconds * rate), sample_every=every)
    s = run.states
    return s, np.linalg.norm(s[..., 3:6], axis=-1), drawn, ap


def _spell(duration: float, roll: float = 0.0, pitch: float = 0.0, throttle: float = 0.5,
           hold: bool = False, ramp: float = 0.2) -> StickLeg:
    return StickLeg(FIELD, 15.0, "cruise", duration=duration, roll=roll, pitch=pitch, throttle=throttle,
                    ramp=ramp, hold_height=hold)


def test_bank_stick_banks_to_the_limit_and_turns_and_centred_sticks_level_the_wings() -> None:
    spells = [[_spell(8.0, roll=side, hold=True), _spell(8.0, hold=True)] for side in (1.0, -1.0, 1.0, -1.0)]
    s, _, drawn, _ = _fly(spells, seed=4, seconds=15.0)
    bank_max = drawn.limits["bank_max"]
    roll, course = s[..., 6], np.arctan2(s[..., 4], s[..., 3])
    side = np.array([1.0, -1.0, 1.0, -1.0])
    turning = roll[:, 30:80] * side[:, None]  # 3-8 s into the turn spell
    assert (turning.max(axis=1) > 0.9 * bank_max).all(), (turning.max(axis=1) / DEG, bank_max / DEG)
    assert (turning.max(axis=1) < bank_max + 3 * DEG).all()
    assert (turning.min(axis=1) > 0.0).all()
    turned = np.unwrap(course[:, :80], axis=1)
    assert (side * (turned[:, -1] - turned[:, 0]) > 90 * DEG).all()  # it turns, the way the stick says
    assert (np.abs(roll[:, 125:150]) < 3 * DEG).all(), np.abs(roll[:, 125:150]).max() / DEG  # wings level again


def test_pitch_stick_and_throttle_give_arduplanes_fbwa_targets() -> None:
    """Pitch stick to PTCH_LIM_MAX / PTCH_LIM_MIN, STAB_PITCH_DOWN at low throttle, stall prevention."""
    spells = [[_spell(5.0, pitch=1.0, throttle=FULL), _spell(20.0, hold=True)]] * 3
    s, airspeed, drawn, ap = _fly(spells, seed=5, seconds=5.0)
    pitch = s[..., 7]
    assert (pitch.max(axis=1) > PTCH_LIM_MAX - 2 * DEG).all() and pitch.max() < PTCH_LIM_MAX + 1 * DEG
    assert (s[:, -1, 5] < -2.0).all()  # climbing
    pilot = ap.pilot
    n = len(spells)
    fast = 2.0 * pilot.airspeed_min
    trim = pilot.trim_throttle(ap)

    def targets(roll: float, pitch_s: float, throttle: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        sticks = np.stack([np.full(n, roll), np.full(n, pitch_s), throttle], axis=1)
        return pilot.fbwa_targets(ap, sticks, v)

    bank, p, thr = targets(1.0, -1.0, trim, fast)
    np.testing.assert_allclose(bank, drawn.limits["bank_max"])
    np.testing.assert_allclose(p, PTCH_LIM_MIN)
    np.testing.assert_allclose(thr, trim)
    _, p_idle, _ = targets(0.0, 0.0, np.zeros(n), fast)
    np.testing.assert_allclose(p_idle, -STAB_PITCH_DOWN)
    _, p_up, _ = targets(0.0, 0.5, trim, fast)
    np.testing.assert_allclose(p_up, 0.5 * PTCH_LIM_MAX)
    slow_bank, _, _ = targets(-1.0, 0.0, trim, 0.9 * pilot.airspeed_min)
    np.testing.assert_allclose(slow_bank, -25 * DEG)  # below AIRSPEED_MIN: 25 deg at most
    mid_bank, _, _ = targets(1.0, 0.0, trim, 1.1 * pilot.airspeed_min)
    np.testing.assert_allclose(mid_bank, np.minimum(np.maximum(np.arccos(1 / 1.1**2), 25 * DEG),
                                                    drawn.limits["bank_max"]))


def test_the_pilot_keeps_the_plane_flying_through_a_long_fbwa_flight() -> None:
    """Random spells plus the worst a careless pilot could hold (nose up at idle, a dive at full
    throttle, a long turn at the limit, flying straight away): airspeed stays above 1.2 x stall
    and within the top speed, height within 30-150 m, the plane near its field."""
    rng = np.random.default_rng(12)
    drawn = draw_airframes("fixed-wing", 4, np.random.default_rng(6))
    careless = [_spell(10.0, pitch=1.0, throttle=IDLE), _spell(8.0, pitch=-1.0, throttle=FULL),
                _spell(15.0, roll=1.0, throttle=IDLE), _spell(30.0, throttle=FULL, hold=True)]
    spells = []
    for i in range(4):
        v = speed_map(drawn.limits["cruise_lo"][i], drawn.limits["cruise_hi"][i])
        spells.append([careless[i]] + [stick_spell(rng, np.array(FIELD), 0.5, v) for _ in range(12)])
    s, airspeed, drawn, _ = _fly(spells, seed=6, seconds=40.0)
    stall, top = drawn.limits["stall"][:, None], drawn.limits["cruise_hi"][:, None]
    assert (airspeed > 1.2 * stall).all(), (airspeed / stall).min()
    assert (airspeed < 1.1 * top).all(), (airspeed / top).max()
    h = -s[..., 2]
    assert 30.0 < h.min() and h.max() < 150.0, (h.min(), h.max())
    assert np.hypot(s[..., 0], s[..., 1]).max() < 650.0
    assert np.abs(s[..., 6]).max() < drawn.limits["bank_max"].max() + 5 * DEG


def test_fbwa_kind_only_for_randomised_vehicles() -> None:
    rng = np.random.default_rng(3)
    kinds = [wing_mission(rng, 60.0, manual=True)[0] for _ in range(300)]
    assert "fbwa" in VEHICLE_KINDS and 0.08 < kinds.count("fbwa") / 300 < 0.25
    assert "fbwa" not in {wing_mission(rng, 60.0)[0] for _ in range(300)}
    ref = setup_missions("fixed-wing", 40, 1.0, 50.0, np.random.default_rng(2), airframes="reference", start="beginning")
    assert "fbwa" not in ref.plan.kinds and ref.autopilot.pilot is None
    drawn = setup_missions("fixed-wing", 40, 1.0, 50.0, np.random.default_rng(2), start="beginning")
    assert "fbwa" in drawn.plan.kinds and drawn.autopilot.pilot is not None
    fbwa = np.array([k == "fbwa" for k in drawn.plan.kinds])
    assert (drawn.autopilot.pilot.manual.any(axis=1) == fbwa).all()  # stick legs in the fbwa missions only


def test_chunked_fbwa_flights_equal_whole_ones() -> None:
    seed = 3  # one of these ten vehicles starts in FBWA
    whole = generate_batch("missions", "fixed-wing", 10, 2.0, 50.0, np.random.default_rng(seed), dt=DT)
    flights = start_flights("missions", "fixed-wing", 10, 2.0, 50.0, np.random.default_rng(seed), dt=DT)
    pilot = flights.autopilot.pilot
    assert pilot is not None and pilot.active.any()  # some vehicles fly FBWA here
    assert np.array_equal(chunked_states(flights, (13, 40, 46)), whole.states)
    assert flights.scenarios == whole.scenarios
    assert any(name.startswith("mission:fbwa@") for name in whole.scenarios)
