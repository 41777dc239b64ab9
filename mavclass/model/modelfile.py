"""The model file: weights, normalisation and settings in one safely loadable file.

Layout: ``torch.save`` of a plain dict holding only tensors and one JSON
string, so ``torch.load(weights_only=True)`` can read it without running any
code. Keys:

- ``format``: the string ``"mavclass-pirnn"``; ``format_version``: int;
- ``metadata``: JSON text (class names, feature set, network config, window
  settings, gamma, training record, confidence calibration);
- ``weights``: the network's state dict; ``input_mean``/``input_std``/
  ``target_mean``/``target_std``/``target_weights``: float32 vectors.

Files are written atomically (:mod:`mavclass.outputs.atomic`: temporary file, then ``os.replace``).
"""

from __future__ import annotations

import json
import os
import pickle
import re
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import torch

from mavclass.model.features import get_feature_set
from mavclass.model.network import PIRNN
from mavclass.outputs.atomic import atomic_write
from mavclass.verdicts.calibration import Calibration

FORMAT = "mavclass-pirnn"
FORMAT_VERSION = 1
READABLE_VERSIONS = (1,)  # 2 marked files with residual centring, an experiment no longer carried


class ModelFileError(ValueError):
    """A model file that is missing, damaged, or does not match what it claims."""

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = str(path)
        super().__init__(f"model file {self.path}: {problem}")


NORMALISERS = ("standard",)  # robust-asinh was tried, not shipped (docs/experiments.md)


@dataclass
class Normaliser:
    """Per-feature standardisation (v - mean) / std fitted on the training split."""

    input_mean: torch.Tensor
    input_std: torch.Tensor
    target_mean: torch.Tensor
    target_std: torch.Tensor
    kind: str = "standard"

    def inputs(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.input_mean) / self.input_std

    def targets(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.target_mean) / self.target_std


@dataclass
class ModelBundle:
    """Everything a classifier needs: the network and the settings it was trained with."""

    network: PIRNN
    normaliser: Normaliser
    target_weights: torch.Tensor  # (12,) weight of each target in the losses (0 drops it)
    class_names: list[str]
    feature_key: str
    window_seconds: float
    rate: float
    gamma: float = 10.0
    max_points: int = 64  # samples per window used to classify (evenly spaced); 0 = all
    ambiguity_margin: float = 0.0  # relative loss gap under which an informative window is ambiguous
    smoothing_seconds: float = 0.0  # centred moving average applied to every window before the features
    min_loss_gap: float = 0.0  # absolute gap of the two best losses under which an informative window is ambiguous
    training: dict = field(default_factory=dict)  # recipe, seed, data, time, metrics
    calibration: Calibration = field(default_factory=Calibration)  # fitted on held-out flights (calibration.py)

    def metadata(self) -> dict:
        return {
            "class_names": list(self.class_names),
            "feature_key": self.feature_key,
            "network": self.network.config(),
            "window_seconds": float(self.window_seconds),
            "rate": float(self.rate),
            "gamma": float(self.gamma),
            "max_points": int(self.max_points),
            "ambiguity_margin": float(self.ambiguity_margin),
            "smoothing_seconds": float(self.smoothing_seconds),
            "min_loss_gap": float(self.min_loss_gap),
            "normaliser": self.normaliser.kind,
            "training": self.training,
            "calibration": self.calibration.to_dict(),
        }


def save_model(bundle: ModelBundle, path: str | os.PathLike) -> Path:
    """Write ``bundle`` to ``path`` atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = bundle.normaliser
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "metadata": json.dumps(bundle.metadata(), sort_keys=True),
        "weights": {k: v.detach().cpu().float().contiguous() for k, v in bundle.network.state_dict().items()},
        "input_mean": n.input_mean.float(),
        "input_std": n.input_std.float(),
        "target_mean": n.target_mean.float(),
        "target_std": n.target_std.float(),
        "target_weights": bundle.target_weights.float(),
    }
    with atomic_write(path, "wb") as fh:
        torch.save(payload, fh)
    return path


def _vector(payload: dict, key: str, length: int, path: Path) -> torch.Tensor:
    value = payload.get(key)
    if not isinstance(value, torch.Tensor) or value.shape != (length,):
        got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
        raise ModelFileError(path, f"{key} should be a vector of {length}, got {got}")
    if not torch.isfinite(value).all():
        raise ModelFileError(path, f"{key} holds non-finite values")
    return value.float()


def load_model(path: str | os.PathLike) -> ModelBundle:
    """Read a model file safely (no code runs); any problem raises :class:`ModelFileError`."""
    path = Path(path)
    if not path.is_file():
        raise ModelFileError(path, "no such file")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive; anything else is not a model
        raise ModelFileError(path, "not a mavclass model file (a model file is the zip archive that "
                                   "mavclass train / calibrate write; nothing from it was run)")
    try:
        with warnings.catch_warnings():  # torch's notes on pickle protocols mean nothing to a user
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise ModelFileError(path, "not a mavclass model file, refused: it holds pickled objects other than "
                                   "tensors and plain data (nothing from it was run)") from None
    except Exception as exc:  # torch raises many kinds for damaged files
        first = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip().splitlines()
        detail = first[0][:160] if first else ""
        raise ModelFileError(path, f"not a mavclass model file, or a damaged one ({type(exc).__name__}: "
                                   f"{detail})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ModelFileError(path, "not a mavclass model file (format marker missing)")
    version = payload.get("format_version")
    if version not in READABLE_VERSIONS:
        raise ModelFileError(path, f"format version {version!r}, this mavclass reads {', '.join(map(str, READABLE_VERSIONS))}")
    try:
        meta = json.loads(payload["metadata"])
        class_names = [str(c) for c in meta["class_names"]]
        fs = get_feature_set(meta["feature_key"])
        cfg = dict(meta["network"])
        network = PIRNN(**cfg)
    except Exception as exc:
        raise ModelFileError(path, f"bad metadata ({type(exc).__name__}: {exc})") from None
    if cfg["n_inputs"] != fs.n_inputs or cfg["n_outputs"] != fs.n_targets or cfg["n_classes"] != len(class_names):
        raise ModelFileError(path, f"network {cfg} does not match feature set {fs.key} and {len(class_names)} classes")
    weights = payload.get("weights")
    if not isinstance(weights, dict):
        raise ModelFileError(path, "weights missing")
    expected = network.state_dict()
    if set(weights) != set(expected):
        raise ModelFileError(path, f"weights hold {sorted(weights)}, expected {sorted(expected)}")
    for name, tensor in weights.items():
        if not isinstance(tensor, torch.Tensor) or tensor.shape != expected[name].shape:
            raise ModelFileError(path, f"weight {name} has shape {getattr(tensor, 'shape', None)}, expected {tuple(expected[name].shape)}")
        if not torch.isfinite(tensor).all():
            raise ModelFileError(path, f"weight {name} holds non-finite values")
    network.load_state_dict({k: v.float() for k, v in weights.items()})
    network.eval()
    normaliser = Normaliser(
        _vector(payload, "input_mean", fs.n_inputs, path),
        _vector(payload, "input_std", fs.n_inputs, path),
        _vector(payload, "target_mean", fs.n_targets, path),
        _vector(payload, "target_std", fs.n_targets, path),
        str(meta.get("normaliser", "standard")),
    )
    if normaliser.kind not in NORMALISERS:
        raise ModelFileError(path, f"unknown normaliser {normaliser.kind!r}")
    if (normaliser.input_std <= 0).any() or (normaliser.target_std <= 0).any():
        raise ModelFileError(path, "normalisation has non-positive standard deviations")
    weights_t = _vector(payload, "target_weights", fs.n_targets, path)
    centring = str(meta.get("centring", "none"))
    if centring != "none":
        raise ModelFileError(path, f"residual centring {centring!r} is an experiment this mavclass no longer carries")
    try:
        return ModelBundle(
            network=network,
            normaliser=normaliser,
            target_weights=weights_t,
            class_names=class_names,
            feature_key=fs.key,
            window_seconds=float(meta["window_seconds"]),
            rate=float(meta["rate"]),
            gamma=float(meta.get("gamma", 10.0)),
            max_points=int(meta.get("max_points", 0)),
            ambiguity_margin=float(meta.get("ambiguity_margin", 0.0)),
            smoothing_seconds=float(meta.get("smoothing_seconds", 0.0)),
            min_loss_gap=float(meta.get("min_loss_gap", 0.0)),
            training=dict(meta.get("training", {})),
            calibration=Calibration.from_dict(meta.get("calibration")),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ModelFileError(path, f"bad settings ({type(exc).__name__}: {exc})") from None
