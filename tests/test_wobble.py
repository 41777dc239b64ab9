"""The airframe wobble of the autopilot world: in its band, at its amplitude, and kinematically
consistent (rates are the attitude's derivative, the thrust turns with the airframe)."""

from __future__ import annotations

import numpy as np

from sim.mavlink.autopilot_world import AutopilotRanges, autopilot_telemetry, draw_world
from sim.mavlink.wobble import GRAVITY, WOBBLE_BAND_HZ, _euler_matrix, add_wobble, band_limited

RATE = 100.0


def _hover(seconds: float = 60.0, roll_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A still hover 20 m up (a steady lean of ``roll_deg``, as into a side wind): the truth is known."""
    t = np.arange(int(seconds * RATE)) / RATE
    st = np.zeros((t.size, 12))
    st[:, 2] = -20.0
    st[:, 6] = np.deg2rad(roll_deg)
    st[:, 8] = 0.4
    return t, st


def test_the_process_lives_in_its_band_at_unit_sd() -> None:
    x = band_limited(6000, 1 / RATE, WOBBLE_BAND_HZ, np.random.default_rng(0), slope=1.6)
    assert np.allclose(x.std(axis=0), 1.0) and np.allclose(x.mean(axis=0), 0.0, atol=0.05)
    power = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(6000, 1 / RATE)
    inside = power[(f >= 0.75 * WOBBLE_BAND_HZ[0]) & (f <= 1.25 * WOBBLE_BAND_HZ[1])].sum(0)
    assert (inside / power.sum(0) > 0.999).all()
    # the slope puts more of the angle below 2 Hz than above it
    assert (power[(f >= 0.5) & (f < 2)].sum(0) > power[(f >= 2) & (f < 5)].sum(0)).all()


def test_wobble_moves_the_attitude_by_its_amplitude_and_rates_are_its_derivative() -> None:
    t, st = _hover()
    out = add_wobble(t, st, 2.0, np.random.default_rng(1))
    delta = np.rad2deg(out[:, 6:9] - st[:, 6:9])
    assert np.allclose(delta.std(axis=0), [2.0, 2.0, 1.0], rtol=1e-6)
    # near level the body rates are the Euler-angle rates
    euler_dot = np.gradient(out[:, 6:9], 1 / RATE, axis=0)
    assert np.abs(out[:, 9] - euler_dot[:, 0]).max() < 0.05 * np.abs(euler_dot[:, 0]).max()
    assert np.abs(out[:, 10] - euler_dot[:, 1]).max() < 0.05 * np.abs(euler_dot[:, 1]).max()


def test_the_thrust_turns_with_the_airframe() -> None:
    """The body-frame specific force stays what it was (the thrust is fixed in the body): the
    world acceleration wobbles with the tilt, as on a real airframe, and nothing drifts away."""
    t, st = _hover(roll_deg=8.0)
    st[:, 3:6] = 0.0
    out = add_wobble(t, st, 2.0, np.random.default_rng(2))
    accel = np.gradient(out[:, 3:6], 1 / RATE, axis=0)
    body = np.einsum("tji,tj->ti", _euler_matrix(out[:, 6:9]), accel - [0.0, 0.0, GRAVITY])
    before = np.einsum("tji,tj->ti", _euler_matrix(st[:, 6:9]), -np.array([[0.0, 0.0, GRAVITY]]).repeat(t.size, 0))
    inner = slice(200, -200)  # the detrended integrals' ends
    err = np.abs(body - before)[inner].max(axis=0)
    tilted = GRAVITY * np.deg2rad(2.0)  # what a wobble of the attitude alone would put on the body axes
    assert (err < 0.1 * tilted).all(), err
    assert np.abs(accel[inner, :2]).std() > 0.3 * tilted  # the vehicle does move with its tilt
    assert np.abs(out[:, 0:3] - st[:, 0:3]).max() < 0.2  # metres: wobble, not a wander


def test_no_wobble_leaves_the_flight_as_it_was() -> None:
    t, st = _hover(10.0)
    assert np.array_equal(add_wobble(t, st, 0.0, np.random.default_rng(3)), st)
    calm = AutopilotRanges(wobble=(0.0, 0.0))
    w = draw_world(np.random.default_rng(4), calm)
    assert w.wobble == 0.0
    shaky = draw_world(np.random.default_rng(4), AutopilotRanges(wobble=(1.0, 3.0)))
    assert 1.0 <= shaky.wobble <= 3.0
    a = autopilot_telemetry(t, st, w, np.random.default_rng(5))
    b = autopilot_telemetry(t, st, type(shaky)(**{**shaky.as_dict(), "wobble": 0.0}), np.random.default_rng(5))
    c = autopilot_telemetry(t, st, shaky, np.random.default_rng(5))
    assert not np.array_equal(b.attitude, c.attitude)
    assert a.attitude.shape[1] == c.attitude.shape[1] == 6


def test_the_shipped_limits_allow_for_a_wobbling_airframe() -> None:
    """Rotorcraft missions through the autopilot world (0-3 deg of wobble drawn per flight, as real
    airframes shake) are judged, not refused: few windows and no flight `unfamiliar`, none
    confidently wrong. Limits fitted without the wobble (session 12's) refuse many more."""
    from dataclasses import replace

    from mavclass.model.classifier import Classifier
    from mavclass.telemetry.fastpath import windows_from_batch
    from mavclass.telemetry.motion import not_wing_borne
    from mavclass.training.evaluation import flight_labels
    from mavclass.training.sources import simulate
    from mavclass.verdicts.validity import gate_windows
    from mavclass.verdicts.verdict import judge_windows

    clf = Classifier.load()
    batches = [b for b in simulate("missions", 3, 50.0, 100.0, 4_242, clf.class_names, start="beginning")
               if b.airframe != "fixed-wing"]
    unfamiliar = {}
    for name, cal in (("shipped", clf.calibration),
                      ("no wobble", replace(clf.calibration, residual_limit={
                          "quadcopter": 1.21, "fixed-wing": 2.91, "helicopter": 0.507}))):
        labels = []
        for b in batches:
            wb = windows_from_batch(b, rng=np.random.default_rng(7), seconds=clf.window_seconds, rate=clf.rate,
                                    hop=clf.window_seconds / 2, telemetry_world="autopilot")
            res = clf.classify(wb)
            v = judge_windows(res.losses, res.informative, gate_windows(wb), clf.class_names, clf.gamma, cal,
                              wing_reasons=not_wing_borne(wb.states))
            labels += [lab for lab in v.labels if lab != "invalid"]
        unfamiliar[name] = labels.count("unfamiliar") / len(labels)
    assert unfamiliar["shipped"] <= 0.05 < unfamiliar["no wobble"], unfamiliar
    flights = flight_labels(clf, batches, np.random.default_rng(8), telemetry_world="autopilot")
    assert (flights["label_verdict"] != "unfamiliar").all(), flights
    wrong = flights[(flights["confidence_verdict"] >= 0.9) & (flights["label_verdict"] == "fixed-wing")]
    assert wrong.empty, wrong
