"""Learned collision checkers: the :class:`CollisionModel` contract, DeepCollide and Fastron FK."""

from .base import (
    MODEL_KINDS,
    CollisionModel,
    load_model,
    make_model,
    model_class,
    read_header,
    train_model,
)
from .calibration import Calibration, calibrate, threshold_for

__all__ = [
    "MODEL_KINDS",
    "Calibration",
    "CollisionModel",
    "DeepCollide",
    "FastronFK",
    "calibrate",
    "load_model",
    "make_model",
    "model_class",
    "named_model",
    "read_header",
    "threshold_for",
    "train_model",
]


def named_model(name: str) -> tuple[str, dict]:
    """(kind, settings over the defaults) of a model kind ("deepcollide", "fastron") or a named
    DeepCollide setting (:data:`dcplan.models.deepcollide.NAMED_SETTINGS`: "deepcollide-fast",
    "deepcollide-plus"); ModelError if it is neither."""
    if name.startswith("deepcollide-"):
        from .deepcollide import named_setting

        return "deepcollide", named_setting(name)
    model_class(name)
    return name, {}


def __getattr__(name: str) -> object:
    # DeepCollide imports torch; load it (and Fastron) only when asked for.
    if name == "DeepCollide":
        from .deepcollide import DeepCollide

        return DeepCollide
    if name == "FastronFK":
        from .fastron import FastronFK

        return FastronFK
    raise AttributeError(f"module 'dcplan.models' has no attribute {name!r}")
