"""Model file: round trip, and damaged, truncated, mismatched or malicious files give a clear error."""

import json
import os
import stat

import numpy as np
import pytest
import torch

from mavclass.model.classifier import Classifier, resolve_model_path
from mavclass.model.features import get_feature_set
from mavclass.model.modelfile import ModelBundle, ModelFileError, Normaliser, load_model, save_model
from mavclass.model.network import PIRNN
from mavclass.telemetry.windowbatch import WindowBatch

torch.set_num_threads(1)


def _bundle() -> ModelBundle:
    torch.manual_seed(0)
    fs = get_feature_set("body-v1")
    norm = Normaliser(torch.randn(fs.n_inputs), torch.rand(fs.n_inputs) + 0.5, torch.randn(12), torch.rand(12) + 0.5)
    return ModelBundle(PIRNN(fs.n_inputs, 3), norm, torch.ones(12), ["quadcopter", "fixed-wing", "helicopter"],
                       fs.key, 10.0, 25.0, gamma=7.0, max_points=32, smoothing_seconds=0.12,
                       training={"seed": 3, "recipe": {"name": "x"}})


def _windows() -> WindowBatch:
    rng = np.random.default_rng(0)
    return WindowBatch(rng.normal(size=(5, 40, 12)), rng.normal(size=(5, 40, 12)), 25.0)


def test_round_trip(tmp_path):
    b = _bundle()
    path = save_model(b, tmp_path / "m.pt")
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))  # atomic, nothing left behind
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask  # a normal file, not the temp file's 0600
    loaded = load_model(path)
    assert loaded.class_names == b.class_names and loaded.feature_key == "body-v1"
    assert (loaded.window_seconds, loaded.rate, loaded.gamma, loaded.max_points) == (10.0, 25.0, 7.0, 32)
    assert loaded.smoothing_seconds == 0.12
    assert loaded.training["seed"] == 3
    wb = _windows()
    np.testing.assert_allclose(Classifier(loaded).classify(wb).losses, Classifier(b).classify(wb).losses, rtol=1e-6)
    clf = Classifier.load(path)
    assert clf.class_names == b.class_names and clf.window_seconds == 10.0 and clf.rate == 25.0 and clf.gamma == 7.0


def test_missing_file_names_it(tmp_path):
    with pytest.raises(ModelFileError, match="nothere.pt"):
        Classifier.load(tmp_path / "nothere.pt")


def test_truncated_and_garbage_files(tmp_path):
    path = save_model(_bundle(), tmp_path / "m.pt")
    data = path.read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="cut.pt"):
        load_model(cut)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(os.urandom(3000))
    with pytest.raises(ModelFileError, match="junk.pt"):
        load_model(junk)
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    with pytest.raises(ModelFileError):
        load_model(empty)
    assert isinstance(ModelFileError("x", "y"), ValueError)


def _resave(tmp_path, name, edit):
    path = save_model(_bundle(), tmp_path / "m.pt")
    payload = torch.load(path, weights_only=True)
    edit(payload)
    out = tmp_path / name
    torch.save(payload, out)
    return out


def test_mismatched_contents(tmp_path):
    def bad_shape(p):
        p["weights"]["layer2.weight"] = torch.zeros(64, 128)

    def bad_version(p):
        p["format_version"] = 99

    def bad_classes(p):
        meta = json.loads(p["metadata"])
        meta["class_names"] = ["a", "b"]
        p["metadata"] = json.dumps(meta)

    def bad_norm(p):
        p["input_std"] = torch.zeros(10)

    def bad_features(p):
        meta = json.loads(p["metadata"])
        meta["feature_key"] = "heading-v1"  # tried once, not a feature set this mavclass knows
        p["metadata"] = json.dumps(meta)

    def not_ours(p):
        p.pop("format")

    for edit, msg in [(bad_shape, "layer2.weight"), (bad_version, "format version"), (bad_classes, "classes"),
                      (bad_norm, "standard deviations"), (bad_features, "feature set"), (not_ours, "format marker")]:
        path = _resave(tmp_path, f"{edit.__name__}.pt", edit)
        with pytest.raises(ModelFileError, match=msg) as info:
            load_model(path)
        assert path.name in str(info.value)


class _Evil:
    def __reduce__(self):
        return (os.system, ("touch EVIL_MARKER",))


def test_pickled_code_never_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "evil.pt"
    torch.save({"format": "mavclass-pirnn", "format_version": 1, "metadata": "{}", "x": _Evil()}, path)
    with pytest.raises(ModelFileError, match="evil.pt") as info:
        load_model(path)
    assert not (tmp_path / "EVIL_MARKER").exists()
    text = str(info.value)
    assert "\n" not in text and "\x1b" not in text and "weights_only=False" not in text and "refused" in text


def test_default_path_resolution(tmp_path, monkeypatch):
    path = save_model(_bundle(), tmp_path / "chosen.pt")
    monkeypatch.setenv("MAVCLASS_MODEL", str(path))
    assert resolve_model_path(None) == path
    assert Classifier.load().path == path
