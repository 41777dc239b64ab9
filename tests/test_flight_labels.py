"""Whole-flight scores: ``evaluate --flight-seconds`` labels simulated flights as ``mavclass label`` labels logs."""

import json

import numpy as np
import pandas as pd
import pytest
import torch
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.training.evaluation import flight_accuracy

torch.set_num_threads(1)


def test_flight_accuracy_counts_right_flights_per_class_and_vote():
    flights = pd.DataFrame({
        "class": ["quadcopter", "quadcopter", "helicopter", "helicopter", "helicopter"],
        "label_loss": ["quadcopter", "quadcopter", "helicopter", "quadcopter", "helicopter"],
        "label_majority": ["helicopter", "quadcopter", "quadcopter", "quadcopter", "ambiguous"],
    })
    table = flight_accuracy(flights)
    assert table.loc["quadcopter", "loss"] == 1.0 and table.loc["quadcopter", "majority"] == 0.5
    assert table.loc["helicopter", "loss"] == pytest.approx(2 / 3) and table.loc["helicopter", "majority"] == 0.0
    assert table.loc["all", "loss"] == pytest.approx(4 / 5) and table.loc["all", "majority"] == pytest.approx(1 / 5)
    assert list(table["flights"]) == [2, 3, 5]


def test_confident_flights_share_and_accuracy():
    from mavclass.training.evaluation import confident_flights

    flights = pd.DataFrame({
        "class": ["quadcopter", "helicopter", "helicopter", "fixed-wing"],
        "label_loss": ["quadcopter", "quadcopter", "helicopter", "fixed-wing"],
        "confidence_loss": [0.95, 0.91, 0.5, 1.0],
        "label_majority": ["quadcopter", "helicopter", "helicopter", "fixed-wing"],
        "confidence_majority": [0.6, 0.7, np.nan, 0.99],
    })
    table = confident_flights(flights, 0.9).set_index("vote")
    assert table.loc["loss", "confident_flights"] == 3 and table.loc["loss", "share_confident"] == 0.75
    assert table.loc["loss", "accuracy_confident"] == pytest.approx(2 / 3)  # one confident flight is wrong
    assert table.loc["majority", "confident_flights"] == 1 and table.loc["majority", "accuracy_confident"] == 1.0


def test_classification_subset_keeps_windows_aligned():
    from mavclass.model.classifier import Classifier
    from mavclass.training.sources import evaluation_windows

    clf = Classifier.load(None)
    lw = evaluation_windows("missions", 2, 4, "estimated", 4.0, clf.class_names)  # short windows: cheaper flights
    whole = clf.classify(lw.windows)
    idx = np.array([4, 1])
    part = whole.subset(idx)
    again = clf.classify(lw.windows.subset(idx))
    np.testing.assert_allclose(part.losses, again.losses, rtol=1e-5)
    assert part.labels == again.labels and part.paper_labels == again.paper_labels
    assert list(part.informative) == list(again.informative)


def test_flight_accuracy_coarse_columns_count_rotorcraft_right_for_either_rotorcraft():
    flights = pd.DataFrame({
        "class": ["quadcopter", "helicopter", "helicopter", "fixed-wing"],
        "label_verdict": ["rotorcraft", "rotorcraft", "quadcopter", "rotorcraft"],
    })
    table = flight_accuracy(flights)
    assert table.loc["all", "verdict"] == 0.0  # no flight got its exact class
    assert table.loc["quadcopter", "verdict_coarse"] == 1.0
    assert table.loc["helicopter", "verdict_coarse"] == 1.0  # a wrong rotorcraft class is right at the coarse level
    assert table.loc["fixed-wing", "verdict_coarse"] == 0.0  # rotorcraft for a fixed-wing is wrong at any level
    assert table.loc["all", "verdict_coarse"] == pytest.approx(3 / 4)


def test_evaluate_scores_whole_flights_through_the_verdict_layer(tmp_path):
    out = tmp_path / "e.json"
    # 4-s windows for the per-window report and 11-s flights (one 10-s window of the model is the
    # least): the steps simulated are the cost, the flights' scoring is the point
    res = CliRunner().invoke(cli, ["evaluate", "--family", "missions", "--per-class", "2", "--seed", "6",
                                   "--window", "4", "--flight-seconds", "11", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "whole flights (11 s from the mission start" in res.output
    flights = json.loads(out.read_text())["flights"]
    acc = flights["accuracy"]
    assert set(acc) == {"quadcopter", "fixed-wing", "helicopter", "all"}
    assert acc["all"]["flights"] == 6
    for row in acc.values():  # one rule (the verdict layer): exact, and coarse (rotorcraft right for either)
        assert 0.0 <= row["verdict"] <= row["verdict_coarse"] <= 1.0
        assert "loss" not in row and "majority" not in row
    assert acc["fixed-wing"]["verdict"] == 1.0  # rotorcraft against fixed-wing is never in doubt
    split = [flights[k]["all"]["flights"] for k in ("accuracy_with_manoeuvre", "accuracy_without_manoeuvre")
             if k in flights]
    assert sum(split) == 6  # every flight in exactly one of the two
    assert {r["vote"] for r in flights["confident"]} == {"verdict"}
    assert 0.0 <= flights["expected_calibration_error"] <= 1.0
    assert sum(b["count"] for b in flights["reliability"]["bins"]) == flights["reliability"]["count"]


@pytest.mark.parametrize("argv", [
    ["--family", "paper", "--flight-seconds", "30"],
    ["--family", "missions", "--flight-seconds", "4"],  # shorter than one 10-s window
])
def test_flight_seconds_user_errors_are_clean(argv):
    res = CliRunner().invoke(cli, ["evaluate", "--per-class", "1", *argv])
    assert res.exit_code == 2 and "--flight-seconds" in res.output and "Traceback" not in res.output
