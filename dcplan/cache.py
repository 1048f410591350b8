"""The on-disk cache for labelled datasets (and trained models), keyed by scene fingerprint.

Location: ``$DCPLAN_CACHE`` if set, else ``.dcplan-cache/`` in the working directory (git-ignored).
Entries are written atomically, so a cache file is either complete or absent.
"""

from __future__ import annotations

import os
from pathlib import Path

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


def model_path(scene: Scene, kind: str, n: int, seed: int, settings: dict | None = None) -> Path:
    """Cache file of a ``kind`` model with ``settings`` fitted on ``cached_uniform(scene, n, seed)``."""
    import hashlib
    import json

    tag = hashlib.sha256(json.dumps(settings or {}, sort_keys=True, default=str).encode()).hexdigest()[:8]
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

    Returns ``(model, trained)`` where ``trained`` says whether it was fitted just now.
    """
    from .models import load_model, train_model

    path = model_path(scene, kind, n, seed, settings)
    if path.exists():
        return load_model(path, scene), False
    data = cached_uniform(scene, n, seed, workers=workers, progress=progress)
    model = train_model(kind, scene, data, dict(settings or {}), progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    return model, True
