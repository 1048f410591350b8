"""Planning problem sets: start/goal pairs that are free, hard (straight line collides), solvable.

A problem file is JSON::

    {"format": "dcplan-problems", "version": 1, "scene": "paper/pareto-0", "fingerprint": "...",
     "seed": 0, "solve_time": 30.0, "resolution_rad": ...,
     "problems": [{"start": [...], "goal": [...], "gt_plan_seconds": 0.4}, ...]}

Every pair is free under ground truth, its straight-line motion collides under ground truth (at
the RRTConnect preset's motion-check resolution), and ground-truth RRTConnect solved it within
``solve_time`` seconds when the set was made.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DcplanError
from .files import atomic_write_text
from .groundtruth import GroundTruth
from .readers import FileFormatError, load_json
from .scene import Scene


class ProblemError(DcplanError, ValueError):
    """A problem file is missing, malformed, or belongs to another scene."""


@dataclass
class ProblemSet:
    """Start/goal pairs for one scene: ``starts`` and ``goals`` are (K, dof) radians."""

    scene: str
    fingerprint: str
    starts: NDArray[np.float64]
    goals: NDArray[np.float64]
    seed: int = -1
    solve_time: float = float("nan")
    resolution: float = float("nan")
    gt_plan_seconds: tuple[float, ...] = ()

    def __len__(self) -> int:
        return len(self.starts)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": "dcplan-problems",
            "version": 1,
            "scene": self.scene,
            "fingerprint": self.fingerprint,
            "seed": self.seed,
            "solve_time": self.solve_time,
            "resolution_rad": self.resolution,
            "problems": [
                {"start": s.tolist(), "goal": g.tolist(), "gt_plan_seconds": t}
                for s, g, t in zip(self.starts, self.goals, self.gt_plan_seconds or [float("nan")] * len(self))
            ],
        }

    def save(self, path: str | Path) -> None:
        """Write the set as JSON, atomically."""
        atomic_write_text(path, json.dumps(self.to_json(), indent=1))


def load_problems(path: str | Path, scene: Scene | None = None) -> ProblemSet:
    """Read a problem file; with ``scene``, check its fingerprint and every pair's length and limits."""
    path = Path(path)
    try:
        data = load_json(path, "JSON problem")
    except FileNotFoundError:
        raise ProblemError(f"{path}: no such problem file") from None
    except OSError as exc:
        raise ProblemError(f"{path}: not a readable JSON problem file ({exc.strerror})") from None
    except FileFormatError as exc:
        raise ProblemError(f"{path}: {exc.detail}") from None
    if not isinstance(data, dict) or data.get("format") != "dcplan-problems":
        raise ProblemError(f"{path}: not a dcplan problem file (expected \"format\": \"dcplan-problems\")")
    items = data.get("problems")
    if not isinstance(items, list) or not items:
        raise ProblemError(f"{path}: problems: expected a non-empty list of {{start, goal}} pairs")
    try:
        starts = np.array([p["start"] for p in items], dtype=np.float64)
        goals = np.array([p["goal"] for p in items], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise ProblemError(f"{path}: problems: every entry needs numeric start and goal lists ({exc})") from None
    seed = data.get("seed", -1)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ProblemError(f"{path}: seed: expected an integer, got {seed!r:.60}")
    ps = ProblemSet(
        str(data.get("scene", "")), str(data.get("fingerprint", "")), starts, goals, seed,
        _number(data, "solve_time", path), _number(data, "resolution_rad", path),
        tuple(_number(p, "gt_plan_seconds", path, f"problems[{i}].") for i, p in enumerate(items)),
    )
    if scene is not None:
        if ps.fingerprint != scene.fingerprint:
            raise ProblemError(
                f"{path}: made for scene fingerprint {ps.fingerprint!r:.40} (scene {ps.scene!r:.80}), not for scene "
                f"{scene.name!r} (fingerprint {scene.fingerprint})"
            )
        scene.validate_configurations(starts, f"{path}: problems[].start")
        scene.validate_configurations(goals, f"{path}: problems[].goal")
    return ps


def _number(data: dict[str, Any], key: str, path: Path, where: str = "") -> float:
    """``data[key]`` as a float (NaN when absent: unknown); ProblemError unless a number."""
    v = data.get(key, float("nan"))
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProblemError(f"{path}: {where}{key}: expected a number, got {v!r:.60}")
    return float(v)


def make_problems(
    scene: Scene,
    k: int,
    seed: int = 0,
    solve_time: float = 30.0,
    ground_truth: GroundTruth | None = None,
    attempts: int | None = None,
    progress: bool = False,
) -> ProblemSet:
    """``k`` start/goal pairs: ground-truth free, straight line colliding, solved by GT RRTConnect.

    Pairs are drawn with ``numpy.random.default_rng(seed)``; a pair that ground-truth RRTConnect
    does not solve within ``solve_time`` seconds is dropped and another is drawn.
    """
    from .planning import JointSpace, plan, random_query, set_ompl_log_level

    if k < 1:
        raise ProblemError(f"k: expected a number of problems >= 1, got {k}")
    set_ompl_log_level("error")
    gt = ground_truth or GroundTruth(scene)
    rng = np.random.default_rng(seed)
    resolution = JointSpace(scene).resolution
    starts, goals, times = [], [], []
    attempts = attempts or 5 * k
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=k, unit="problem", desc=f"problems {scene.name}", leave=False)
    for i in range(attempts):
        if len(starts) == k:
            break
        a, b = random_query(scene, rng, gt, resolution=resolution)
        r = plan(scene, gt, a, b, time=solve_time, seed=seed * 100_003 + i, simplify=False, stop_on_first=True)
        if r.exact:
            starts.append(a)
            goals.append(b)
            times.append(r.planning_seconds)
            if bar:
                bar.update(1)
    if bar:
        bar.close()
    if len(starts) < k:
        raise ProblemError(f"only {len(starts)} of {k} pairs were solvable by ground-truth RRTConnect in {solve_time} s "
                           f"within {attempts} draws; raise --time or lower -k")
    return ProblemSet(scene.name, scene.fingerprint, np.array(starts), np.array(goals), seed, solve_time, resolution, tuple(times))
