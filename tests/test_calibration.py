"""Confidence calibration (mavclass.verdicts.calibration): its stored form, its place in model files, its fits."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mavclass.model.features import get_feature_set
from mavclass.model.modelfile import ModelBundle, ModelFileError, Normaliser, load_model, save_model
from mavclass.model.network import PIRNN
from mavclass.verdicts.calibration import (
    Calibration,
    fit_flight_exponent,
    fit_temperature,
    flight_probabilities,
    reliability,
    residual_limits,
    softmax_losses,
    window_probabilities,
)

torch.set_num_threads(1)
CLASSES = ["quadcopter", "fixed-wing", "helicopter"]


def _sample(rng: np.random.Generator, p: np.ndarray) -> np.ndarray:
    """One class index per row of probabilities ``p``."""
    return (rng.uniform(size=(len(p), 1)) < p.cumsum(1)).argmax(1)


def _calibration() -> Calibration:
    return Calibration(window_temperature=2.5, flight_exponent=0.4, floor=0.01,
                       residual_limit={"quadcopter": 0.7, "fixed-wing": 1.2, "helicopter": 0.9},
                       split_classes=["quadcopter", "helicopter"], split_temperature=4.0, split_exponent=0.2,
                       fitted_on={"seeds": [1, 2], "flights": 60},
                       clean_limit={"quadcopter": 0.5, "fixed-wing": 1.0, "helicopter": 0.4})


def test_to_dict_from_dict_round_trip():
    cal = _calibration()
    doc = cal.to_dict()
    assert doc["window_temperature"] == 2.5 and doc["residual_limit"]["fixed-wing"] == 1.2
    back = Calibration.from_dict(doc)
    assert back == cal and back.fitted
    assert Calibration.from_dict(None) == Calibration() and not Calibration().fitted
    assert Calibration.from_dict({}) == Calibration()


@pytest.mark.parametrize("key, value", [
    ("window_temperature", 0.0), ("window_temperature", -1.0), ("window_temperature", float("inf")),
    ("window_temperature", float("nan")),
    ("flight_exponent", 1.5), ("flight_exponent", -0.1),
    ("floor", 0.5), ("floor", -0.01),
    ("split_temperature", 0.0), ("split_exponent", 2.0),
    ("residual_limit", {"quadcopter": -1.0}), ("residual_limit", {"quadcopter": float("inf")}),
    ("clean_limit", {"helicopter": 0.0}),
])
def test_from_dict_rejects_values_that_make_no_sense(key, value):
    doc = _calibration().to_dict()
    doc[key] = value
    with pytest.raises(ValueError):
        Calibration.from_dict(doc)


def _bundle(calibration: Calibration) -> ModelBundle:
    torch.manual_seed(0)
    fs = get_feature_set("body-v1")
    norm = Normaliser(torch.randn(fs.n_inputs), torch.rand(fs.n_inputs) + 0.5, torch.randn(12), torch.rand(12) + 0.5)
    return ModelBundle(PIRNN(fs.n_inputs, 3), norm, torch.ones(12), list(CLASSES), fs.key, 10.0, 25.0,
                       calibration=calibration)


def test_a_model_file_keeps_its_calibration(tmp_path):
    from mavclass.model.classifier import Classifier

    cal = _calibration()
    path = save_model(_bundle(cal), tmp_path / "m.pt")
    assert load_model(path).calibration == cal
    assert Classifier.load(path).calibration == cal
    plain = save_model(_bundle(Calibration()), tmp_path / "plain.pt")
    assert load_model(plain).calibration == Calibration()


def test_a_model_file_with_a_bad_calibration_is_a_clear_error(tmp_path):
    bad = _calibration()
    bad.floor = 0.7  # not validated until loaded
    path = save_model(_bundle(bad), tmp_path / "bad.pt")
    with pytest.raises(ModelFileError, match="floor"):
        load_model(path)


def test_fit_temperature_recovers_a_known_temperature():
    rng = np.random.default_rng(0)
    gamma, t_true = 10.0, 2.5
    losses = rng.uniform(0.0, 1.0, (6000, 3))
    p = softmax_losses(losses, gamma / t_true)
    truth = _sample(rng, p)
    t_fit = fit_temperature(losses, truth, gamma)
    assert t_fit == pytest.approx(t_true, rel=0.1)
    # and a sharper truth gives a lower temperature
    p_sharp = softmax_losses(losses, gamma / 0.5)
    sharp = _sample(rng, p_sharp)
    assert fit_temperature(losses, sharp, gamma) == pytest.approx(0.5, rel=0.15)


def test_fit_flight_exponent_prefers_less_than_independence_for_copied_windows():
    """Flights whose windows are copies of one window carry one window's worth of evidence: a ~ 0."""
    rng = np.random.default_rng(1)
    gamma, n = 10.0, 20
    losses = rng.uniform(0.0, 0.5, (3000, 3))
    truth = _sample(rng, softmax_losses(losses, gamma))
    a = fit_flight_exponent(losses, np.full(len(losses), float(n)), truth, gamma, 1.0)
    assert 0.0 <= a < 0.15


def test_window_and_flight_probabilities_apply_temperature_floor_and_exponent():
    losses = np.array([[0.0, 0.5, 0.1]])
    ident = window_probabilities(losses, 10.0, Calibration())
    np.testing.assert_allclose(ident, softmax_losses(losses, 10.0))
    warm = window_probabilities(losses, 10.0, Calibration(window_temperature=4.0))
    assert warm.max() < ident.max()
    floored = window_probabilities(np.array([[0.0, 50.0, 50.0]]), 10.0, Calibration(floor=0.06))
    assert floored.min() == pytest.approx(0.02) and floored.max() == pytest.approx(1 - 0.04)
    full = flight_probabilities(losses[0], 30.0, 10.0, Calibration())
    damped = flight_probabilities(losses[0], 30.0, 10.0, Calibration(flight_exponent=0.3))
    assert full.max() > damped.max() > ident.max()
    np.testing.assert_allclose([full.sum(), damped.sum()], 1.0)


def test_residual_limits_are_each_class_quantile_of_its_own_loss():
    rng = np.random.default_rng(2)
    truth = np.repeat([0, 1, 2], 1000)
    losses = rng.uniform(0.0, 1.0, (3000, 3))
    losses[truth == 1, 1] *= 3.0
    lim = residual_limits(losses, truth, CLASSES, quantile=0.9)
    assert lim["quadcopter"] == pytest.approx(0.9, abs=0.05) and lim["fixed-wing"] == pytest.approx(2.7, abs=0.15)
    assert set(lim) == set(CLASSES)


def test_reliability_of_calibrated_and_overconfident_sets():
    rng = np.random.default_rng(3)
    conf = rng.uniform(1 / 3, 1.0, 40_000)
    calibrated = reliability(conf, rng.uniform(size=conf.size) < conf)
    assert calibrated["expected_calibration_error"] < 0.02
    assert calibrated["count"] == conf.size and sum(b["count"] for b in calibrated["bins"]) == conf.size
    over = reliability(np.full(10_000, 0.99), rng.uniform(size=10_000) < 0.6)
    assert over["expected_calibration_error"] == pytest.approx(0.39, abs=0.03)
    assert over["share_at_0_9"] == 1.0 and over["accuracy_at_0_9"] == pytest.approx(0.6, abs=0.03)
    # non-finite confidences are left out; nothing left: nan
    empty = reliability(np.array([np.nan]), np.array([True]))
    assert empty["count"] == 0 and math.isnan(empty["expected_calibration_error"])


def test_labelled_logs_join_the_calibration_windows(tmp_path):
    """``calibrate --logs``: the valid, informative windows of labelled logs (SITL flights in use),
    with their true classes; a vtol row is skipped, a missing log is a clear error."""
    from pathlib import Path

    import pytest

    from mavclass.model.classifier import Classifier
    from mavclass.training.calibrate import log_calibration_losses

    logs = Path(__file__).resolve().parents[1] / "logs"
    truth = tmp_path / "truth.csv"
    truth.write_text(f"file,class,flight\n{logs / 'quadcopter.tlog'},quadcopter,yes\n"
                     f"{logs / 'fixed-wing.tlog'},fixed-wing,yes\n{logs / 'helicopter.tlog'},vtol,yes\n")
    clf = Classifier.load()
    losses, labels, info = log_calibration_losses(clf, str(truth))
    assert losses.shape[1] == 3 and len(losses) == len(labels) > 0
    assert set(labels.tolist()) == {0, 1} and info["logs"] == 2
    truth.write_text("file,class\nnowhere.tlog,quadcopter\n")
    with pytest.raises(ValueError, match="no such log"):
        log_calibration_losses(clf, str(truth))


def test_the_limits_world_widens_the_residual_limits_only(monkeypatch):
    """``calibrate --limits-world autopilot``: the same flights through the autopilot world (estimator,
    AHRS, airframe wobble) join the residual limits and coarse ratio; temperatures stay the simulator's."""
    import mavclass.training.calibrate as calibrate
    from mavclass.model.classifier import Classifier
    from mavclass.training.calibrate import fit_calibration

    flown: dict = {}  # both fits calibrate on the same flights: simulate them once
    simulate = calibrate.simulate
    monkeypatch.setattr(calibrate, "simulate", lambda *a, **k: flown.setdefault("batches", simulate(*a, **k)))
    clf = Classifier.load()
    plain = fit_calibration(clf, per_class=3, seed=5, flight_seconds=25.0)
    wide = fit_calibration(clf, per_class=3, seed=5, flight_seconds=25.0, limits_world="autopilot")
    assert wide.window_temperature == plain.window_temperature
    assert wide.split_temperature == plain.split_temperature
    for c in ("quadcopter", "helicopter"):
        assert wide.residual_limit[c] > 1.2 * plain.residual_limit[c], (c, plain.residual_limit, wide.residual_limit)
    info = wide.fitted_on["limits_world"]
    assert info["telemetry_world"] == "autopilot" and info["windows"] > 0
    assert "limits_world" not in plain.fitted_on
    assert wide.clean_limit == plain.residual_limit and not plain.clean_limit
