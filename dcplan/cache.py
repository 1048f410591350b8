"""The on-disk cache for labelled datasets (and trained models), keyed by scene fingerprint.

Location: ``$DCPLAN_CACHE`` if set, else ``.dcplan-cache/`` in the working directory (git-ignored).
Entries are written atomically, so a cache file is either complete or absent.
"""

from __future__ import annotations

import os
from pathlib import Path

from .dataset import Dataset, sample_uniform
from .scene import Scene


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
