"""PIRNN model for inference: invariant features, network, model file and the classifier.

Importing this package is cheap; the heavy parts import torch when used.
"""

from __future__ import annotations

__all__ = ["Classifier", "Classification", "ModelFileError", "AMBIGUOUS"]


def __getattr__(name: str):
    if name in ("Classifier", "Classification", "AMBIGUOUS"):
        from mavclass.model import classifier

        return getattr(classifier, name)
    if name == "ModelFileError":
        from mavclass.model.modelfile import ModelFileError

        return ModelFileError
    raise AttributeError(name)
