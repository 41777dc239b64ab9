"""Hostile model files: damaged, truncated, from another version, mismatched shapes, wrong format, or a
pickle that would run code. Classifier.load raises ModelFileError naming the file; no code ever runs."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from mavclass.model.classifier import Classifier
from mavclass.model.modelfile import ModelFileError

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "default.pt"


class Exploit:
    """Unpickling this creates a marker file (what a malicious model file would do, harmlessly)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def payload() -> dict:
    return torch.load(SHIPPED, map_location="cpu", weights_only=True)


def load_error(path: Path) -> str:
    with pytest.raises(ModelFileError) as info:
        Classifier.load(path, threads=1)
    text = str(info.value)
    assert str(path) in text and "\n" not in text, text  # names the file, one line
    return text


def test_shipped_model_loads() -> None:
    clf = Classifier.load(SHIPPED, threads=1)
    assert clf.class_names == ["quadcopter", "fixed-wing", "helicopter"]


@pytest.mark.parametrize("how", ["plain-pickle", "torch-save", "inside-payload"])
def test_malicious_pickle_never_runs(tmp_path: Path, how: str) -> None:
    marker = tmp_path / "pwned"
    path = tmp_path / f"evil-{how}.pt"
    if how == "plain-pickle":
        path.write_bytes(pickle.dumps(Exploit(marker)))
    elif how == "torch-save":
        torch.save(Exploit(marker), path)
    else:  # a genuine-looking model with one poisoned entry
        p = payload()
        p["training"] = Exploit(marker)
        torch.save(p, path)
    assert not marker.exists()
    text = load_error(path)
    assert not marker.exists(), "unpickling ran code from the model file"
    assert "format marker" not in text  # refused while unpickling, not after running it


def test_unsafe_pickle_error_is_one_clear_line(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save(Exploit(tmp_path / "pwned"), path)
    text = load_error(path)
    assert "\x1b" not in text and "weights_only=False" not in text and "trust" not in text, text


def test_truncated_anywhere(tmp_path: Path) -> None:
    data = SHIPPED.read_bytes()
    for n in np.unique(np.linspace(0, len(data) - 1, 25).astype(int)):
        path = tmp_path / f"cut{n}.pt"
        path.write_bytes(data[:n])
        load_error(path)


def test_bit_flips_give_a_model_or_a_clear_error(tmp_path: Path) -> None:
    """A flipped bit in the archive either fails the checks (ModelFileError) or loads finite weights."""
    data = SHIPPED.read_bytes()
    rng = np.random.default_rng(0)
    errors = 0
    for i in range(40):
        b = bytearray(data)
        for j in rng.integers(0, len(b), 4):
            b[int(j)] ^= 1 << int(rng.integers(8))
        path = tmp_path / f"flip{i}.pt"
        path.write_bytes(bytes(b))
        try:
            clf = Classifier.load(path, threads=1)
        except ModelFileError as exc:
            assert str(path) in str(exc)
            errors += 1
            continue
        assert all(torch.isfinite(t).all() for t in clf.network.state_dict().values())
    assert errors > 0


def test_wrong_format_files(tmp_path: Path) -> None:
    cases = {
        "empty.pt": b"",
        "picture.pt": b"\x89PNG\r\n\x1a\n" + b"\x00" * 100,
        "text.pt": b'{"format": "mavclass-pirnn"}',
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        load_error(tmp_path / name)
    torch.save(torch.zeros(3), tmp_path / "tensor.pt")
    assert "format marker" in load_error(tmp_path / "tensor.pt")
    assert "no such file" in load_error(tmp_path / "missing.pt")


def test_other_version_and_bad_contents(tmp_path: Path) -> None:
    def variant(name: str, change) -> Path:
        p = payload()
        change(p)
        path = tmp_path / name
        torch.save(p, path)
        return path

    assert "version" in load_error(variant("v3.pt", lambda p: p.update(format_version=3)))
    assert "format marker" in load_error(variant("other.pt", lambda p: p.update(format="someone-else")))

    def bad_shape(p: dict) -> None:
        name = sorted(p["weights"])[0]
        w = p["weights"][name]
        p["weights"][name] = torch.zeros(*(s + 1 for s in w.shape))

    assert "shape" in load_error(variant("shape.pt", bad_shape))

    def missing_weight(p: dict) -> None:
        p["weights"].pop(sorted(p["weights"])[-1])

    load_error(variant("missing.pt", missing_weight))

    def nan_weight(p: dict) -> None:
        name = sorted(p["weights"])[0]
        p["weights"][name] = p["weights"][name].clone().fill_(float("nan"))

    assert "non-finite" in load_error(variant("nan.pt", nan_weight))
    load_error(variant("meta.pt", lambda p: p.update(metadata="{not json")))

    def more_classes(p: dict) -> None:
        meta = json.loads(p["metadata"])
        meta["class_names"] = [*meta["class_names"], "blimp"]
        p["metadata"] = json.dumps(meta)

    load_error(variant("classes.pt", more_classes))
    load_error(variant("std.pt", lambda p: p.update(input_std=-p["input_std"].abs())))
    load_error(variant("vector.pt", lambda p: p.update(input_mean=torch.zeros(2))))


def test_environment_model_path_is_checked_too(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "env.pt"
    bad.write_bytes(b"garbage")
    monkeypatch.setitem(os.environ, "MAVCLASS_MODEL", str(bad))
    with pytest.raises(ModelFileError, match="env.pt"):
        Classifier.load(threads=1)


@pytest.mark.parametrize("content", [b"hello\n", pickle.dumps({"weights": [1, 2]}), bytes(range(256)) * 8])
def test_a_file_that_is_no_model_says_so_without_torch_warnings(tmp_path: Path, content: bytes) -> None:
    # issue 22 item 10: not "holds pickled objects other than tensors", nor torch's pickle warning
    path = tmp_path / "notes.pt"
    path.write_bytes(content)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        text = load_error(path)
    assert "not a mavclass model file" in text and "pickled objects" not in text, text


def test_a_torch_pickle_of_a_class_is_refused_as_not_a_model_without_warnings(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save(Exploit(tmp_path / "pwned"), path)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        text = load_error(path)
    assert "not a mavclass model file" in text and not (tmp_path / "pwned").exists()
