"""ALT_HOLD flights of randomised rotorcraft: hands off they stay level and drift with the wind, a lean
stick leans them to the commanded angle within their limits, the pilot keeps them near home and
slower than their top speed, and only randomised vehicles fly the ``althold`` kind."""

from __future__ import annotations

import numpy as np
import pytest
from chunked_flights import chunked_states

import sim.autopilot.rotor_missions as rotor_missions
from sim.airframes.ranges import draw_airframes
from sim.autopilot.althold import FAR_M
from sim.autopilot.mission_plan import PHASE_INDEX, Leg, MissionPlan, MissionProgress
from sim.autopilot.rotor_missions import GROUND_Z, rotor_mission, vehicle_envelope
from sim.autopilot.rotorcraft import RotorcraftAutopilot
from sim.chunked import start_flights
from sim.integrate import rollout
from sim.scenarios import generate_batch
from sim.scenarios.missions import setup_missions
from sim.wind import WindField

ROTORCRAFT = ("quadcopter", "helicopter")
DEG = np.pi / 180.0
DT = 0.02
CENTRED = (0.0, 0.0, 0.0, 0.0)


def _fly(airframe: str, spells: list[list[tuple[float, tuple]]], seconds: float, wind: np.ndarray,
         seed: int, offset: np.ndarray | None = None, speed_max: float | None = None) -> tuple:
    """Vehicles hovering 30 m up (``offset`` from home), flying their ALT_HOLD spells (seconds, stick)
    and then RTL and LAND, in a steady ``wind`` (N, 3). Returns (states (N, T, 12) at 50 Hz, autopilot,
    drawn vehicles)."""
    n = len(spells)
    drawn = draw_airframes(airframe, n, np.random.default_rng(seed))
    limits = dict(drawn.limits)
    if speed_max is not None:
        limits["speed_max"] = np.full(n, speed_max)
    home = np.array([0.0, 0.0, GROUND_Z])
    off = np.zeros((n, 3)) if offset is None else offset
    legs = []
    for i, ss in enumerate(spells):
        p0 = tuple(home + off[i] + [0.0, 0.0, -30.0])
        legs.append([Leg(p0, 0.0, "althold", hold=s, stick=st) for s, st in ss]
                    + [Leg(tuple(home + [0.0, 0.0, -30.0]), 4.0, "cruise"), Leg(tuple(home), 1.0, "land")])
    plan = MissionPlan.from_legs(["althold"] * n, np.tile(home, (n, 1)), legs)
    x0 = np.zeros((n, 12))
    x0[:, 0:3] = plan.target[:, 0]
    if airframe == "helicopter":
        x0[:, 6] = drawn.frame.hover_trim()[0]
    ap = RotorcraftAutopilot(drawn.frame, MissionProgress(plan), np.zeros(n, bool), np.zeros(n),
                             wind_estimate=wind, limits=limits)
    field = WindField(wind, np.zeros((n, 2, 3)), 1000.0)
    run = rollout(drawn.frame, x0, ap, dt=DT, n_samples=int(round(seconds / DT)) + 1, wind=field, ground=ap.ground)
    for k in range(0, run.controls.shape[1], 5):
        np.testing.assert_allclose(drawn.frame.clip_control(run.controls[:, k]), run.controls[:, k], atol=1e-9)
    return run.states, ap, drawn


def _tilt(s: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(np.cos(s[..., 6]) * np.cos(s[..., 7]), -1.0, 1.0))


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_hands_off_it_stays_level_and_drifts_with_the_wind(airframe: str) -> None:
    """Centred sticks in a steady wind: level (a helicopter at its roll trim), height held, and the
    ground velocity goes downwind towards the wind's as a drag-damped body's does (no position hold).
    Then RTL starts from wherever it drifted to."""
    n, spell = 4, 10.0
    rng = np.random.default_rng(31)
    ang = rng.uniform(-np.pi, np.pi, n)
    speed = 4.0
    wind = np.stack([speed * np.cos(ang), speed * np.sin(ang), np.zeros(n)], axis=1)
    s, ap, drawn = _fly(airframe, [[(spell, CENTRED)]] * n, spell + 1.0, wind, seed=5)
    t = np.arange(s.shape[1]) * DT
    during = (t > 3.0) & (t < spell)
    level = 0.0 if airframe == "quadcopter" else drawn.frame.hover_trim()[0]
    roll_err = np.abs(s[:, during, 6] - np.broadcast_to(level, (n,))[:, None])
    assert roll_err.max() < 1.5 * DEG and np.abs(s[:, during, 7]).max() < 1.5 * DEG, (roll_err.max() / DEG)
    assert np.abs(s[:, during, 2] + 30.2).max() < 0.3  # height held
    # ground velocity of a level body with linear drag: w (1 - exp(-k_v/m t))
    kv_m = np.broadcast_to(drawn.frame.params.k_drag_linear / drawn.frame.params.m, (n,))
    expected = wind[:, None, :2] * (1.0 - np.exp(-kv_m[:, None, None] * t[None, during, None]))
    v = s[:, during, 3:5]
    assert np.abs(v - expected).max() < 0.35 + 0.1 * speed
    down = np.einsum("ntk,nk->nt", v, wind[:, :2]) / speed
    assert (down[:, -1] > 0.9 * np.linalg.norm(expected[:, -1], axis=1)).all()
    assert (np.linalg.norm(v, axis=2) < speed + 0.3).all()
    drift = np.linalg.norm(s[:, int(spell / DT), 0:2], axis=1)
    assert (drift > 0.3 * speed * spell * (1.0 - np.exp(-kv_m * spell))).all()  # it went with the wind
    # RTL after the spell starts from where the vehicle was when the pilot switched
    pr = ap.progress
    assert (pr.leg == 1).all()
    k_switch = int(round(spell / DT))
    assert np.abs(pr.previous() - s[:, k_switch, 0:3]).max() < 0.2


@pytest.mark.parametrize("airframe", ROTORCRAFT)
def test_a_lean_burst_reaches_the_commanded_lean_within_the_limit_then_brakes(airframe: str) -> None:
    n = 5
    rng = np.random.default_rng(7)
    direction = rng.uniform(-np.pi, np.pi, n)
    spells = [[(2.0, (1.0, d, 0.0, 0.0)), (3.5, (1.0, np.nan, 0.0, 0.0))] for d in direction]
    s, _, drawn = _fly(airframe, spells, 5.5, np.zeros((n, 3)), seed=9, speed_max=60.0)
    tilt_max = drawn.limits["tilt_max"]
    trim = np.abs(drawn.frame.hover_trim()[0]) if airframe == "helicopter" else np.zeros(n)
    burst = slice(0, int(2.0 / DT))
    peak = _tilt(s[:, burst]).max(axis=1)
    assert (peak > tilt_max - trim - 1.5 * DEG).all(), (peak - tilt_max) / DEG
    assert (_tilt(s).max(axis=1) < tilt_max + trim + 1.5 * DEG).all(), (_tilt(s).max(axis=1) - tilt_max) / DEG
    # it went where the stick pointed (from the nose, yaw held at 0) ...
    v_end = s[:, int(2.0 / DT), 3:5]
    cos = (v_end[:, 0] * np.cos(direction) + v_end[:, 1] * np.sin(direction)) / np.linalg.norm(v_end, axis=1)
    assert (cos > 0.97).all() and (np.abs(s[:, :, 8]).max() < 10 * DEG)
    # ... and the brake stopped it
    assert (np.linalg.norm(s[:, -1, 3:5], axis=1) < 0.2 * np.linalg.norm(v_end, axis=1) + 0.3).all()
    assert np.abs(s[..., 9:11]).max() < 4.5 and np.abs(s[:, :, 2] + 30.2).max() < 1.0


def test_the_pilot_eases_off_at_the_top_speed_and_brings_it_back_from_far() -> None:
    """A long full-stick burst stays under the vehicle's top speed; a vehicle drifting away beyond
    FAR_M from home is leaned back towards it, whatever the sticks said (one batch: vehicles 0-3
    push the stick, 4-7 start near FAR_M with the wind blowing them away)."""
    n = 8
    rng = np.random.default_rng(3)
    ang = rng.uniform(-np.pi, np.pi, n)
    unit = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], axis=1)
    wind_max = draw_airframes("quadcopter", n, np.random.default_rng(13)).limits["wind_max"]
    pushed, far = np.arange(n) < 4, np.arange(n) >= 4
    wind = np.where(far[:, None], 0.9 * np.minimum(wind_max, 5.0)[:, None] * unit, 0.0)
    offset = np.where(far[:, None], (FAR_M - 2.0) * unit, 0.0)
    spells = [[(5.0, (1.0, a, 0.0, 0.0)), (15.0, CENTRED)] if p else [(20.0, CENTRED)] for a, p in zip(ang, pushed, strict=True)]
    s, _, drawn = _fly("quadcopter", spells, 20.0, wind, seed=13, offset=offset)
    top = drawn.limits["speed_max"][pushed]
    speed = np.linalg.norm(s[pushed, : int(5.0 / DT), 3:5], axis=2).max(axis=1)
    assert (speed < 1.1 * top + 0.3).all() and (speed > 0.6 * top).all(), (speed, top)  # the stick did push
    dist = np.linalg.norm(s[far, :, 0:2], axis=2)
    assert (dist.max(axis=1) < FAR_M + 30.0).all(), dist.max(axis=1)
    assert (dist[:, -1] < FAR_M - 5.0).all(), dist[:, -1]


def test_only_randomised_vehicles_fly_althold_and_its_spells_are_in_range() -> None:
    rng = np.random.default_rng(2)
    env = vehicle_envelope(10.0, 3.0)
    drawn_kinds, althold = [], []
    for _ in range(300):
        kind, start, legs, face = rotor_mission("quadcopter", rng, 60.0, env)
        drawn_kinds.append(kind)
        if kind == "althold":
            althold.append(legs)
            assert not face
    assert 0.08 < np.mean(np.array(drawn_kinds) == "althold") < 0.24
    for ref in ROTORCRAFT:
        assert all(rotor_mission(ref, rng, 60.0)[0] != "althold" for _ in range(300))
    for legs in althold:
        manual = [leg for leg in legs if leg.phase == "althold"]
        assert len(manual) >= 6 and legs[-2].phase == "cruise" and legs[-1].phase == "land"  # RTL, LAND
        assert manual[-1].stick == CENTRED  # hands off before the switch back
        st = np.array([leg.stick for leg in manual])
        lean = st[:, 0] > 0
        assert ((0 <= st[:, 0]) & (st[:, 0] <= 1) & (np.abs(st[:, 2]) <= 1) & (np.abs(st[:, 3]) <= 1)).all()
        holds = np.array([leg.hold for leg in manual])
        assert (holds[lean & ~np.isnan(st[:, 1])] <= 6.0).all() and (holds <= 20.0).all()
    # through the scenario set-up: reference airframes have no ALT_HOLD leg at all
    ref = setup_missions("quadcopter", 60, 5.0, 50.0, np.random.default_rng(4), start="beginning",
                         airframes="reference")
    assert ref.plan.stick is None and "althold" not in ref.plan.kinds
    drawn = setup_missions("helicopter", 60, 5.0, 50.0, np.random.default_rng(4), start="beginning")
    assert "althold" in drawn.plan.kinds and drawn.plan.stick is not None
    assert (drawn.plan.phase == PHASE_INDEX["althold"]).any()


def test_althold_missions_stream_bit_identically_and_name_their_phase(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rotor_missions, "VEHICLE_KIND_WEIGHTS", (0.0,) * 6 + (1.0,))
    args = ("missions", "helicopter", 3, 1.0, 50.0)
    whole = generate_batch(*args, np.random.default_rng(8))
    flights = start_flights(*args, np.random.default_rng(8))
    assert np.array_equal(chunked_states(flights, (13, 20, 16)), whole.states)
    assert all(name.startswith("mission:althold@") for name in whole.scenarios)
    assert any(name.endswith("@althold") for name in whole.scenarios)
