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

__all__ = [
    "MODEL_KINDS",
    "CollisionModel",
    "DeepCollide",
    "FastronFK",
    "load_model",
    "make_model",
    "model_class",
    "read_header",
    "train_model",
]


def __getattr__(name: str) -> object:
    # DeepCollide imports torch; load it (and Fastron) only when asked for.
    if name == "DeepCollide":
        from .deepcollide import DeepCollide

        return DeepCollide
    if name == "FastronFK":
        from .fastron import FastronFK

        return FastronFK
    raise AttributeError(f"module 'dcplan.models' has no attribute {name!r}")
