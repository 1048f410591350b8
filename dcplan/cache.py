"""The on-disk cache for labelled datasets (and trained models), keyed by scene fingerprint.

Location: ``$DCPLAN_CACHE`` if set, else ``.dcplan-cache/`` in the working directory (git-ignored).
Entries are written atomically, so a cache file is either complete or absent.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from .dataset import Dataset, sample_uniform
from .scene import Scene

#: Held-out test sets are drawn with the training seed plus this offset (demo, sweeps, benchmarks).
TEST_SEED_OFFSET = 1000


def cache_dir() -> Path:
    """The cache folder (created on demand by writers)."""
    return Path(os.environ.get("DCPLAN_CACHE", ".dcplan-cache"))


def dataset_path(scene: Scene, n: int, seed: int) -> Path:
    """Cache file of ``n`` uniform labelled samples of ``scene`` drawn with ``seed``."""
    return cache_dir() / "datasets" / f"{scene.fingerprint}-n{n}-s{seed}.npz"


def cached_uniform(scene: Scene, n: int, seed: int, workers: int | None = None, progress: bool = False) -> Dataset:
    """``n`` uniform labelled samples of ``scene`` with ``seed``: from the cache, else labelled and cached."""
    path = dataset_path(scene, n, seed)
    if path.exists():
        return Dataset.load(path, scene)
    ds = sample_uniform(scene, n, seed=seed, workers=workers, progress=progress)
    ds.save(path)
    return ds


def model_key(scene: Scene, kind: str, n: int, seed: int, settings: dict | None = None) -> dict[str, Any]:
    """What decides a cached model: the kind's code version and file format, every hyperparameter
    as resolved (the given ``settings`` over the current defaults) and the training data's identity
    (``cached_uniform(scene, n, seed)``). A changed default or training code gives another key."""
    from .models.base import VERSION, make_hyperparameters, model_class

    cls = model_class(kind)
    hp = make_hyperparameters(cls.Hyperparameters, dict(settings or {}), kind)
    return {
        "kind": kind,
        "code_version": cls.code_version,
        "format_version": VERSION,
        "hyperparameters": dataclasses.asdict(hp),
        "data": {"fingerprint": scene.fingerprint, "source": "uniform", "n": n, "seed": seed},
    }


def model_path(scene: Scene, kind: str, n: int, seed: int, settings: dict | None = None) -> Path:
    """Cache file of a ``kind`` model with ``settings`` fitted on ``cached_uniform(scene, n, seed)``,
    named by a digest of :func:`model_key`."""
    key = model_key(scene, kind, n, seed, settings)
    tag = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return cache_dir() / "models" / f"{scene.fingerprint}-{kind}-{tag}-n{n}-s{seed}.safetensors"


def cached_model(
    scene: Scene,
    kind: str,
    n: int,
    seed: int = 0,
    settings: dict | None = None,
    workers: int | None = None,
    progress: bool = False,
):  # -> CollisionModel (import kept lazy: torch loads only when a model is needed)
    """A ``kind`` model fitted on ``n`` cached uniform samples: loaded if cached, else trained and cached.

    Returns ``(model, trained)`` where ``trained`` says whether it was fitted just now; the model's
    ``provenance_`` says the same and the file (see :func:`provenance`). A model trained here records
    its :func:`model_key` in its header (``training.cache_key``).
    """
    from .models import load_model, train_model

    path = model_path(scene, kind, n, seed, settings)
    if path.exists():
        model = load_model(path, scene)
        model.provenance_ = {"trained_now": False, "path": str(path)}
        return model, False
    data = cached_uniform(scene, n, seed, workers=workers, progress=progress)
    model = train_model(kind, scene, data, dict(settings or {}), progress=progress)
    model.training_summary_["cache_key"] = model_key(scene, kind, n, seed, settings)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    model.provenance_ = {"trained_now": True, "path": str(path)}
    return model, True


def provenance(model: Any) -> str:
    """One line for a benchmark's log: whether ``model`` was trained now or loaded, and from where."""
    p = getattr(model, "provenance_", None)
    if not p:
        return "trained now (not cached)"
    return f"{'trained now, cached at' if p['trained_now'] else 'loaded from'} {p['path']}"
