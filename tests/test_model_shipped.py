"""The shipped models load and classify a few fresh flights correctly."""

from pathlib import Path

import numpy as np
import pytest
import torch

from mavclass.model.classifier import Classifier
from mavclass.training.sources import evaluation_windows

torch.set_num_threads(1)
MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.mark.parametrize("name", ["paper.pt", "default.pt"])
def test_shipped_model_classifies_fresh_paper_flights(name):
    path = MODELS / name
    if not path.is_file():
        pytest.fail(f"{path} is not shipped")
    clf = Classifier.load(path, threads=1)
    assert clf.class_names == ["quadcopter", "fixed-wing", "helicopter"]
    assert clf.window_seconds > 0 and clf.rate > 0 and clf.gamma > 0
    # seed 4242: flights no shipped model was trained on (training seeds derive from 0)
    lw = evaluation_windows("paper", 8, 4242, "analytic", 10.0, clf.class_names, sim_rate=clf.rate)
    res = clf.classify(lw.windows)
    truth = np.array(clf.class_names)[lw.labels]
    inf = res.informative
    assert inf.sum() >= 18
    acc = np.mean(np.array(res.labels)[inf] == truth[inf])
    assert acc >= 0.9, (name, acc, list(zip(res.labels, truth, strict=True)))


def test_default_model_is_the_default():
    assert Classifier.load().path.resolve() == (MODELS / "default.pt").resolve()
