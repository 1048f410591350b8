"""Sweep specs (YAML): scenes, training sizes, model grids, test size, repeats, per-profile overrides.

A spec file::

    name: dof
    description: DeepCollide vs Fastron FK at 7..42 DoF
    axis: dof                       # report x-axis: dof | obstacles | train_size | pareto
    test_size: 5000                 # uniform test samples per scene
    data_seed: 0                    # training data seed; the test set uses data_seed + 1000
    repeats: 1                      # training seeds per setting (0, 1, ...)
    threads: 1                      # torch threads per task (fixed, so results do not depend on the executor)
    workers: 2                      # tasks at once on the local executor (default: all cores / threads)
    models:                         # kind -> {hyperparameter: [values]}; the grid is their product
      deepcollide: {L: [12], beta: [1], sigma: [1]}
      fastron:                      # or {grid: {...}, train_sizes: [...]} to limit a model's sizes
        grid: {gamma: [10], beta: [100]}
        train_sizes: [1000, 10000]
    scenes: ["paper/dof-*arms-*"]   # shipped scene names or glob patterns over them
    train_sizes: [30000]
    profiles:                       # each profile overrides any top-level key above
      quick: {scenes: ["paper/dof-*arms-0"], train_sizes: [10000], test_size: 2000}
      full: {}
"""

from __future__ import annotations

import fnmatch
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import DcplanError
from ..readers import FileFormatError, load_yaml
from ..scene import list_scenes, load_scene, load_shipped_scene

AXES = ("dof", "obstacles", "train_size", "pareto")
KEYS = {"scenes", "train_sizes", "test_size", "data_seed", "repeats", "threads", "workers", "models"}
TOP = KEYS | {"name", "description", "axis", "profiles"}
#: Model kinds, and the named DeepCollide settings (a grid's values override the named ones).
KINDS = ("deepcollide", "deepcollide-fast", "deepcollide-plus", "deepcollide-fast-plus", "fastron")
#: Bounds checked before anything is allocated or trained, far above the shipped specs (at most
#: 2,916 tasks, 3 values per hyperparameter, 1e5 training and 5,000 test samples, 1 repeat) and
#: low enough that a typo (``repeats: 1e9``, a 1e7-point grid) is one error line, not a sweep
#: that allocates its task list or test sets without end.
MAX_TASKS = 100_000
MAX_VALUES = 1_000  # values of one hyperparameter in a grid
MAX_SAMPLES = 10**7  # train_sizes, test_size
MAX_REPEATS = 1_000
MAX_THREADS = 1_024  # threads per task, and workers (tasks at once)
MAX_SEED = 2**32 - 1 - 1000  # the test set uses data_seed + 1000


class SpecError(DcplanError, ValueError):
    """A sweep spec is invalid; the message names the file and the field."""


@dataclass(frozen=True)
class Task:
    """One unit of work: train ``model`` with ``setting`` on ``train_size`` samples of ``scene``."""

    scene: str
    train_size: int
    test_size: int
    data_seed: int
    model: str
    setting: tuple[tuple[str, Any], ...]
    seed: int
    threads: int

    @property
    def id(self) -> str:
        """A stable id (16 hex digits) of everything that decides the task's result."""
        blob = json.dumps(
            [self.scene, self.train_size, self.test_size, self.data_seed, self.model, list(self.setting), self.seed, self.threads],
            sort_keys=True,
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def describe(self) -> str:
        s = ",".join(f"{k}={v}" for k, v in self.setting)
        return f"{self.scene} n={self.train_size} {self.model}[{s}] seed={self.seed}"


@dataclass(frozen=True)
class SweepSpec:
    """A validated spec with one profile applied."""

    name: str
    description: str
    axis: str
    profile: str
    scenes: tuple[str, ...]
    train_sizes: tuple[int, ...]
    test_size: int
    data_seed: int
    repeats: int
    threads: int
    workers: int | None
    models: dict[str, dict[str, list[Any]]] = field(hash=False)
    source: str = "<dict>"
    model_sizes: dict[str, tuple[int, ...]] = field(default_factory=dict, hash=False)

    def tasks(self) -> list[Task]:
        """Every task, in a deterministic order (scene, size, model, setting, repeat)."""
        out = []
        for scene in self.scenes:
            for n in self.train_sizes:
                for kind, grid in self.models.items():
                    if kind in self.model_sizes and n not in self.model_sizes[kind]:
                        continue
                    names = sorted(grid)
                    for values in itertools.product(*(grid[k] for k in names)):
                        for seed in range(self.repeats):
                            out.append(Task(scene, n, self.test_size, self.data_seed, kind, tuple(zip(names, values)), seed, self.threads))
        return out

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "description": self.description, "axis": self.axis, "profile": self.profile,
            "scenes": list(self.scenes), "train_sizes": list(self.train_sizes), "test_size": self.test_size,
            "data_seed": self.data_seed, "repeats": self.repeats, "threads": self.threads,
            "workers": self.workers, "models": self.models, "source": self.source,
            "model_sizes": {k: list(v) for k, v in self.model_sizes.items()},
        }


def _fail(source: str, fld: str, msg: str) -> SpecError:
    return SpecError(f"{source}: {fld}: {msg}")


def _int(source: str, fld: str, v: Any, minimum: int, maximum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or int(v) != v \
            or not minimum <= v <= maximum:
        raise _fail(source, fld, f"expected an integer in [{minimum}, {maximum:,}], got {v!r}")
    return int(v)


def _scenes(source: str, patterns: Any) -> tuple[str, ...]:
    if not isinstance(patterns, list) or not patterns:
        raise _fail(source, "scenes", f"expected a non-empty list of scene names or patterns, got {patterns!r}")
    known = list_scenes()
    out: list[str] = []
    for i, pat in enumerate(patterns):
        if not isinstance(pat, str):
            raise _fail(source, f"scenes[{i}]", f"expected a string, got {pat!r}")
        hits = fnmatch.filter(known, pat) if any(c in pat for c in "*?[") else [pat]
        if not hits:
            raise _fail(source, f"scenes[{i}]", f"pattern {pat!r} matches no shipped scene")
        for name in hits:
            load_shipped_scene(name, source, f"scenes[{i}]")  # SceneError: not a shipped name, or a bad file
            if name not in out:
                out.append(name)
    return tuple(sorted(out, key=_natural))


def _natural(name: str) -> list[Any]:
    import re

    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


def _models(source: str, models: Any) -> tuple[dict[str, dict[str, list[Any]]], dict[str, tuple[int, ...]]]:
    """Model grids, and the training sizes a model is limited to (``{grid: ..., train_sizes: ...}``)."""
    if not isinstance(models, dict) or not models:
        raise _fail(source, "models", f"expected a mapping of model kind to grid, got {models!r}")
    out, sizes = {}, {}
    for kind, grid in models.items():
        if kind not in KINDS:
            raise _fail(source, f"models.{kind}", f"unknown model kind; expected one of {list(KINDS)}")
        grid = grid or {}
        if isinstance(grid, dict) and "grid" in grid:
            extra = set(grid) - {"grid", "train_sizes"}
            if extra:
                raise _fail(source, f"models.{kind}.{sorted(extra)[0]}", "unknown key; expected grid or train_sizes")
            if "train_sizes" in grid:
                ts = grid["train_sizes"]
                if not isinstance(ts, list) or not ts:
                    raise _fail(source, f"models.{kind}.train_sizes", f"expected a non-empty list of integers, got {ts!r}")
                if len(ts) > MAX_VALUES:
                    raise _fail(source, f"models.{kind}.train_sizes", f"expected at most {MAX_VALUES} sizes, got {len(ts)}")
                sizes[kind] = tuple(_int(source, f"models.{kind}.train_sizes[{i}]", v, 10, MAX_SAMPLES)
                                    for i, v in enumerate(ts))
            grid = grid["grid"] or {}
        if not isinstance(grid, dict):
            raise _fail(source, f"models.{kind}", f"expected a mapping of hyperparameter to list of values, got {grid!r}")
        g = {}
        for k, vals in grid.items():
            vals = vals if isinstance(vals, list) else [vals]
            if not vals or len(vals) > MAX_VALUES:
                raise _fail(source, f"models.{kind}.{k}", f"expected 1 to {MAX_VALUES} values, got {len(vals)}")
            g[str(k)] = vals
        _check_hyperparameters(source, kind, g)
        out[kind] = g
    return out, sizes


def _check_hyperparameters(source: str, kind: str, grid: dict[str, list[Any]]) -> None:
    """Build one model per grid corner so unknown names and bad values fail before any work."""
    from ..models import make_model, named_model

    scene = load_scene("demo")
    for k, vals in grid.items():
        for v in vals:
            try:
                base, named = named_model(kind)
                make_model(base, scene, **{**named, k: v})
            except DcplanError as exc:
                raise _fail(source, f"models.{kind}.{k}", str(exc)) from None


def spec_from_dict(data: Any, profile: str = "quick", source: str = "<dict>") -> SweepSpec:
    """Validate a parsed spec and apply ``profile``; raise SpecError naming the field."""
    if not isinstance(data, dict):
        raise _fail(source, "<top>", f"expected a mapping, got {type(data).__name__}")
    for k in data:
        if k not in TOP:
            raise _fail(source, str(k), f"unknown key; expected one of {sorted(TOP)}")
    profiles = data.get("profiles", {}) or {}
    if not isinstance(profiles, dict):
        raise _fail(source, "profiles", "expected a mapping of profile name to overrides")
    merged = {k: v for k, v in data.items() if k in KEYS}
    if profiles:
        if profile not in profiles:
            raise _fail(source, "profiles", f"no profile {profile!r}; the file has {sorted(profiles)}")
        over = profiles[profile] or {}
        if not isinstance(over, dict):
            raise _fail(source, f"profiles.{profile}", "expected a mapping of overrides")
        for k in over:
            if k not in KEYS:
                raise _fail(source, f"profiles.{profile}.{k}", f"unknown key; expected one of {sorted(KEYS)}")
        merged.update(over)
    for k in ("scenes", "train_sizes", "models"):
        if k not in merged:
            raise _fail(source, k, "missing required key")
    axis = data.get("axis", "pareto")
    if axis not in AXES:
        raise _fail(source, "axis", f"expected one of {list(AXES)}, got {axis!r}")
    sizes = merged["train_sizes"]
    if not isinstance(sizes, list) or not sizes:
        raise _fail(source, "train_sizes", f"expected a non-empty list of integers, got {sizes!r}")
    if len(sizes) > MAX_VALUES:
        raise _fail(source, "train_sizes", f"expected at most {MAX_VALUES} sizes, got {len(sizes)}")
    workers = merged.get("workers")
    models, model_sizes = _models(source, merged["models"])
    spec = SweepSpec(
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        axis=axis,
        profile=profile,
        scenes=_scenes(source, merged["scenes"]),
        train_sizes=tuple(_int(source, f"train_sizes[{i}]", v, 10, MAX_SAMPLES) for i, v in enumerate(sizes)),
        test_size=_int(source, "test_size", merged.get("test_size", 5000), 10, MAX_SAMPLES),
        data_seed=_int(source, "data_seed", merged.get("data_seed", 0), 0, MAX_SEED),
        repeats=_int(source, "repeats", merged.get("repeats", 1), 1, MAX_REPEATS),
        threads=_int(source, "threads", merged.get("threads", 1), 1, MAX_THREADS),
        workers=None if workers is None else _int(source, "workers", workers, 1, MAX_THREADS),
        models=models,
        source=source,
        model_sizes=model_sizes,
    )
    n = count_tasks(spec)
    if n > MAX_TASKS:
        raise _fail(source, "models", f"the spec makes {n:,} tasks (scenes x train_sizes x grid x repeats); "
                                      f"expected at most {MAX_TASKS:,}")
    if n == 0:  # every model limited to train sizes the spec does not have
        raise _fail(source, "models", f"the spec makes no task: no model's train_sizes meet train_sizes {list(spec.train_sizes)}")
    return spec


def count_tasks(spec: SweepSpec) -> int:
    """``len(spec.tasks())``, computed without building the tasks."""
    total = 0
    for kind, grid in spec.models.items():
        sizes = [n for n in spec.train_sizes if kind not in spec.model_sizes or n in spec.model_sizes[kind]]
        total += len(sizes) * math.prod(len(v) for v in grid.values())
    return total * len(spec.scenes) * spec.repeats


def load_spec(path: str | Path, profile: str = "quick") -> SweepSpec:
    """Read and validate a sweep spec file with ``profile`` applied."""
    p = Path(path)
    if not p.exists():
        raise SpecError(f"{p}: no such sweep spec file")
    try:
        data = load_yaml(p, "YAML sweep spec")
    except FileFormatError as exc:
        raise SpecError(f"{p}: {exc.detail}") from None
    except OSError as exc:
        raise SpecError(f"{p}: cannot read sweep spec file ({exc.strerror})") from None
    return spec_from_dict(data, profile, str(p))
