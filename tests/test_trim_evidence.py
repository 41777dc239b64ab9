"""The tail rotor's flight-level evidence (issue 20): a body-fixed roll trim is told from a
world-fixed wind lean only when the heading changes, and the verdict layer joins it to the
network's split; an unfamiliar vehicle whose windows agree on the coarse kind says that kind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavclass.telemetry.trim import N_PARAMS, heading_spread_deg, trim_rows
from mavclass.verdicts.calibration import Calibration, fit_coarse_ratio
from mavclass.verdicts.trim_evidence import (
    N_FOLDS,
    TrimEvidence,
    TrimFit,
    fit_se_scale,
    helicopter_share,
    pool_flight,
    split_rotorcraft,
)
from mavclass.verdicts.verdict import (
    ROTORCRAFT,
    UNFAMILIAR,
    VehicleEvidence,
    judge_vehicle,
    judge_windows,
)

RATE, SECONDS = 25.0, 10.0
NAMES = ["quadcopter", "fixed-wing", "helicopter"]


def steady_windows(trim_deg: float, headings_deg: list[float], wind=(4.0, -2.0), drag=0.03, noise_deg=0.3,
                   seed: int = 0, heights: list[float] | None = None) -> np.ndarray:
    """(W, S, 12) windows of slow steady flight, one heading each, leaning against a world-fixed wind
    through a linear drag (lean = drag (v - wind)) plus a body-fixed roll ``trim_deg``. With
    ``heights`` each window flies at its own height and the wind grows as sqrt(h / 60 m) (SITL's
    default wind profile; a real surface-layer wind grows with height too)."""
    rng = np.random.default_rng(seed)
    n = int(RATE * SECONDS)
    out = np.zeros((len(headings_deg), n, 12))
    for i, h in enumerate(headings_deg):
        psi = math.radians(h)
        v = rng.uniform(-2.0, 2.0, 2)
        here = np.asarray(wind) * (1.0 if heights is None else math.sqrt(min(heights[i], 60.0) / 60.0))
        if heights is not None:
            out[i, :, 2] = -heights[i]
        lean = drag * (v - here)  # world N, E
        c, s = math.cos(psi), math.sin(psi)
        u = c * lean[0] + s * lean[1]
        w = -s * lean[0] + c * lean[1] + math.tan(math.radians(trim_deg))
        pitch = -math.atan(u) + math.radians(noise_deg) * rng.standard_normal(n)
        roll = np.arctan(w * np.cos(pitch)) + math.radians(noise_deg) * rng.standard_normal(n)
        out[i, :, 3:5] = v
        out[i, :, 6], out[i, :, 7], out[i, :, 8] = roll, pitch, psi
    return out


def _fit(states: np.ndarray) -> TrimFit | None:
    rows = trim_rows(states, np.zeros_like(states), RATE)
    return pool_flight(rows, np.arange(len(states)), np.arange(len(states)) * SECONDS, SECONDS).fit()


HEADINGS = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, 20.0, 200.0]


def test_a_body_fixed_trim_is_recovered_beside_the_wind_when_the_heading_turns():
    fit = _fit(steady_windows(3.0, HEADINGS))
    assert fit is not None and abs(fit.roll_trim_deg - 3.0) < max(3 * fit.se_deg, 0.2), fit
    assert fit.heading_spread_deg >= 300
    assert helicopter_share(fit) > 0.9
    quad = _fit(steady_windows(0.0, HEADINGS, seed=1))
    assert quad is not None and abs(quad.roll_trim_deg) < 0.3 and helicopter_share(quad) < 0.15


def test_a_wind_growing_with_height_is_not_read_as_a_trim():
    """A flight that turns as it climbs through a wind that grows with height: a constant-wind fit
    reads the change as a body-fixed lean (in SITL, TradHelis in 6-8 m/s fitted 1-1.5 deg for
    their 2.5); the gradient terms take it out, for the helicopter and the multirotor alike."""
    headings = [i * 18.0 for i in range(20)]
    heights = [4.0 + 2.0 * i for i in range(20)]
    wind = (10.0, 0.0)
    heli = _fit(steady_windows(2.5, headings, wind=wind, heights=heights, noise_deg=0.2))
    assert heli is not None and abs(heli.roll_trim_deg - 2.5) < 0.3, heli
    quad = _fit(steady_windows(0.0, headings, wind=wind, heights=heights, noise_deg=0.2, seed=3))
    assert quad is not None and abs(quad.roll_trim_deg) < 0.3, quad
    assert helicopter_share(heli) > 0.8 and helicopter_share(quad) < 0.15


def test_the_wind_lean_is_the_one_at_the_height_flown():
    """A flight that stays high: the fitted wind is W0 + W1 h, and the wind lean reported (and
    weighed) is the one at the flight's own height, not W0 extrapolated to the track's zero."""
    headings = [i * 18.0 for i in range(20)]
    heights = [38.0 + (i % 5) for i in range(20)]
    wind, drag = (8.0, 0.0), 0.03
    fit = _fit(steady_windows(0.0, headings, wind=wind, drag=drag, heights=heights, noise_deg=0.2))
    here = drag * wind[0] * math.sqrt(40.0 / 60.0)  # the lean the wind gives at 40 m (sqrt profile)
    expected = math.degrees(math.atan(here))
    assert fit is not None and fit.wind_lean_deg == pytest.approx(expected, rel=0.2), (fit, expected)


def test_a_helicopter_on_its_skids_is_left_out_of_the_trim():
    """Standing on its gear a helicopter sits level, whatever its trim and the wind: bins within
    GROUND_HEIGHT of the lowest point seen are left out, so its minutes on the ground before
    take-off do not pull the trim towards a multirotor's."""
    air = steady_windows(2.5, HEADINGS * 2, heights=[20.0] * 20, noise_deg=0.2)
    ground = steady_windows(0.0, [0.0, 90.0, 180.0, 270.0] * 5, wind=(0.0, 0.0), drag=0.0, noise_deg=0.05, seed=7)
    ground[..., 3:5] = 0.0
    ground[..., 2] = 0.0  # the lowest point: on the ground
    flight = np.concatenate([ground, air])
    derivs = np.zeros_like(flight)
    times = np.arange(len(flight)) * SECONDS

    def fit(ground_down):
        return pool_flight(trim_rows(flight, derivs, RATE, ground_down), np.arange(len(flight)), times, SECONDS).fit()

    kept, left_out = fit(None), fit(0.0)
    assert kept is not None and left_out is not None
    assert abs(left_out.roll_trim_deg - 2.5) < 0.3, left_out
    assert abs(kept.roll_trim_deg - 2.5) > 0.5, kept  # the ground time read as a level hover
    assert helicopter_share(left_out) > 0.9 > helicopter_share(kept)
    # never seen on the ground (armed throughout, or no status): only bins that rest as on the
    # gear are left out there, so the same ground time still goes
    unseen = pool_flight(trim_rows(flight, derivs, RATE, 0.0, ground_seen=False), np.arange(len(flight)),
                         times, SECONDS).fit()
    assert unseen is not None and abs(unseen.roll_trim_deg - 2.5) < 0.3, unseen


def test_a_vehicle_first_heard_in_flight_keeps_its_trim_evidence():
    """A listener that joins a helicopter in flight sees its lowest point at flight height: flying
    bins there are not ground time (they move), so the trim is still fitted."""
    air = steady_windows(2.5, HEADINGS * 2, heights=[20.0] * 20, noise_deg=0.2)
    derivs, times = np.zeros_like(air), np.arange(len(air)) * SECONDS

    def fit(seen: bool):
        return pool_flight(trim_rows(air, derivs, RATE, -20.0, ground_seen=seen), np.arange(len(air)), times,
                           SECONDS).fit()

    assert fit(True) is None  # taken for the ground, had it been seen there
    joined = fit(False)
    assert joined is not None and abs(joined.roll_trim_deg - 2.5) < 0.3, joined


def test_the_calibrated_scale_widens_the_fit_s_own_error_not_the_jackknife():
    fit = TrimFit(2.0, math.nan, 0.0, 100.0, 300.0, ols_se_deg=0.1, jackknife_se_deg=0.4)
    assert fit.scaled(2.0).se_deg == pytest.approx(0.4)  # the spread between folds, as measured
    assert fit.scaled(5.0).se_deg == pytest.approx(0.5)  # the scaled covariance, when wider
    short = TrimFit(2.0, math.nan, 0.0, 30.0, 300.0, ols_se_deg=0.1)  # too few folds for a jackknife
    assert short.scaled(2.0).se_deg == pytest.approx(0.2)
    given = TrimFit(2.0, 0.3, 0.0, 30.0, 300.0)  # an error given as such, without its parts
    assert given.scaled(2.0).se_deg == pytest.approx(0.6)


def test_folds_that_disagree_widen_the_error():
    """A flight the model does not describe (here its trim jumps half-way, as no airframe does) gives
    folds that disagree: the jackknife error is then as wide as their spread, wider than the one
    the residuals give (the same windows pooled in one fold, where no fold can be left out)."""
    jumped = np.concatenate([steady_windows(-2.0, HEADINGS * 2, noise_deg=0.2)[:10],
                             steady_windows(2.0, HEADINGS * 2, noise_deg=0.2, seed=5)[10:]])
    rows = trim_rows(jumped, np.zeros_like(jumped), RATE)
    folds = pool_flight(rows, np.arange(20), np.arange(20) * 30.0, SECONDS).fit()
    one = TrimEvidence()
    for i in range(20):
        one.add(rows, i, 1.0, 0.0)
    residual_only = one.fit()
    assert folds is not None and residual_only is not None
    assert abs(folds.roll_trim_deg - residual_only.roll_trim_deg) < 1e-9
    assert folds.se_deg > 2 * residual_only.se_deg, (folds, residual_only)


def test_one_heading_cannot_tell_trim_from_wind():
    """Flown on one heading, a tail rotor's lean and a side wind's are the same lean: no evidence."""
    fit = _fit(steady_windows(3.0, [90.0] * 10))
    assert fit is None or fit.se_deg > 2.0 or abs(helicopter_share(fit) - 0.5) < 0.2


def test_a_trim_beyond_any_helicopter_is_no_evidence():
    assert helicopter_share(TrimFit(9.0, 0.2, 0.0, 100.0, 200.0)) == 0.5
    assert helicopter_share(None) == 0.5


def test_split_multiplies_the_networks_odds_and_keeps_the_kind():
    p = {"quadcopter": 0.3, "fixed-wing": 0.1, "helicopter": 0.6}
    out = split_rotorcraft(p, 0.8)
    assert out["fixed-wing"] == 0.1 and out["quadcopter"] + out["helicopter"] == pytest.approx(0.9)
    assert out["helicopter"] / out["quadcopter"] == pytest.approx(2.0 * 4.0)
    assert split_rotorcraft(p, 0.5) == pytest.approx(p)


def test_the_verdict_names_the_helicopter_once_the_trim_is_calibrated():
    states = steady_windows(3.5, HEADINGS * 2, seed=3)
    rows = trim_rows(states, np.zeros_like(states), RATE)
    losses = np.tile([0.05, 0.4, 0.05], (len(states), 1))  # the network: rotorcraft, split even
    verdicts = judge_windows(losses, np.ones(len(states), bool), [""] * len(states), NAMES, 10.0)
    for use, expected in ((0.0, ROTORCRAFT), (1.0, "helicopter")):
        ev = VehicleEvidence(3)
        for i in range(len(states)):
            ev.add_window(verdicts.labels[i], float(verdicts.confidences[i]), losses[i], "", (i + 1) * SECONDS,
                          SECONDS, False, trim=rows, trim_index=i)
        vv = judge_vehicle(ev, NAMES, 10.0, Calibration(trim_se_scale=use), declared_class="quadcopter")
        assert vv.label == expected, vv
        assert vv.trim is not None and vv.trim.roll_trim_deg == pytest.approx(3.5, abs=0.3)
    assert vv.mismatch  # a quadcopter claim on a named helicopter


def test_se_scale_fits_the_spread_of_zero_trim_fits():
    fits = [TrimFit(math.degrees(math.atan(z * math.tan(math.radians(0.1)))), 0.1, 0.0, 100.0, 200.0)
            for z in np.random.default_rng(0).normal(0.0, 2.5, 400)]
    assert fit_se_scale(fits) == pytest.approx(2.5, rel=0.15)
    assert fit_se_scale(fits[:3]) == 1.0


def test_heading_spread_is_circular():
    sectors = np.zeros(36)
    sectors[[35, 0, 1]] = 1
    assert heading_spread_deg(sectors) == pytest.approx(30.0)
    assert heading_spread_deg(np.zeros(36)) == 0.0


def test_trim_evidence_stays_bounded():
    ev = TrimEvidence()
    states = steady_windows(0.0, HEADINGS)
    rows = trim_rows(states, np.zeros_like(states), RATE)
    for _ in range(50):
        for i in range(len(rows)):
            ev.add(rows, i, 1.0)
    assert ev.xtx.shape == (N_FOLDS, N_PARAMS, N_PARAMS) and ev.headings.shape == (36,)


def test_coarse_ratio_lies_beyond_every_wrong_kind():
    losses = np.array([[1.0, 10.0, 1.0], [2.0, 1.0, 2.0], [3.0, 1.0, 3.0], [1.0, 4.0, 1.2]])
    truth = np.array([0, 1, 2, 0])  # window 3: a helicopter the fixed-wing fits 3x better
    assert fit_coarse_ratio(losses, truth, NAMES, ("quadcopter", "helicopter")) == pytest.approx(4.5)
    assert fit_coarse_ratio(losses[[0, 1, 3]], truth[[0, 1, 3]], NAMES, ("quadcopter", "helicopter")) == 3.0


def test_an_unfamiliar_vehicle_with_a_clear_kind_says_the_kind_and_never_mismatch():
    losses = np.tile([2.0, 40.0, 2.1], (8, 1))  # beyond the limit, fixed-wing 20x worse
    cal = Calibration(residual_limit={"quadcopter": 0.5, "fixed-wing": 0.5, "helicopter": 0.5})
    for ratio, expected in ((0.0, UNFAMILIAR), (5.0, ROTORCRAFT)):
        cal.coarse_ratio = ratio
        v = judge_windows(losses, np.ones(8, bool), [""] * 8, NAMES, 10.0, cal)
        assert set(v.labels) == {UNFAMILIAR}
        ev = VehicleEvidence(3)
        for i in range(8):
            ev.add_window(v.labels[i], float(v.confidences[i]), losses[i], v.reasons[i], coarse=v.coarse[i])
        vv = judge_vehicle(ev, NAMES, 10.0, cal, declared_class="fixed-wing")
        assert vv.label == expected and not vv.mismatch, vv
    assert "unfamiliar" in vv.reason


def test_the_jackknife_error_is_steady_enough_to_weigh_a_trim():
    """The jackknife error of a 4-minute flight must itself be steady: over 30 flights of one helicopter
    (the same trim, wind and noise, headings drawn anew), it matches the spread of the fitted trims and
    varies little from flight to flight. Four folds gave it 3 degrees of freedom, a coefficient of
    variation near 0.4 (one SITL TradHeli's error tripled by one fold); eight give about 0.27."""
    rng = np.random.default_rng(3)
    trims, errors = [], []
    for seed in range(30):
        headings = list(rng.uniform(0.0, 360.0, 24))
        w = steady_windows(3.0, headings, noise_deg=1.0, seed=100 + seed)
        rows = trim_rows(w, np.zeros_like(w), RATE)
        fit = pool_flight(rows, np.arange(24), np.arange(24) * SECONDS, SECONDS).fit()
        assert fit is not None and math.isfinite(fit.jackknife_se_deg)
        trims.append(fit.roll_trim_deg)
        errors.append(fit.jackknife_se_deg)
    errors = np.array(errors)
    assert 0.6 < np.median(errors) / np.std(trims, ddof=1) < 1.6, (np.median(errors), np.std(trims))
    assert np.std(errors) / np.mean(errors) < 0.34, errors
    two = TrimEvidence()  # the same data in two folds only: no jackknife, the fit's own error alone
    for i in range(24):
        two.add(rows, i, 1.0, 5.0 if i % 2 else 25.0)
    fit = two.fit()
    assert int((two.fold_rows > 0).sum()) == 2 and fit is not None and math.isnan(fit.jackknife_se_deg)
