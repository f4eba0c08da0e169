"""The trainable models by name: each module under train/models/ (or train/baselines/) exports a ModelSpec.

Modules are imported only when their model is asked for.
"""

from __future__ import annotations

import importlib

from train.errors import TrainError
from train.models.spec import ModelSpec, Policy

_REGISTRY = {
    "qdm": "train.models.qdm_spec:SPEC",
    "lstm": "train.models.lstm_spec:SPEC",
    "promp": "train.baselines.promp:SPEC",
    "ssarnn": "train.models.ssarnn_spec:SPEC",
}
MODELS: tuple[str, ...] = tuple(_REGISTRY)


def model_spec(name: str) -> ModelSpec:
    """The ModelSpec of `name`; an unknown name is a TrainError that lists the models."""
    target = _REGISTRY.get(name)
    if target is None:
        raise TrainError(f"unknown model {name!r}; models: {', '.join(MODELS)}")
    module, attribute = target.split(":")
    return getattr(importlib.import_module(module), attribute)


__all__ = ["MODELS", "ModelSpec", "Policy", "model_spec"]
