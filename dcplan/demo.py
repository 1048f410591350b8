"""The main job, end to end: label, train (or reuse), plan with the learned checker, verify, replay.

``dcplan demo`` on the shipped ``demo`` scene: label uniform samples with ground truth, train
DeepCollide (or reuse the cached model for that scene fingerprint), measure accuracy on a held-out
set, answer a random hard query (start and goal free under ground truth, straight line colliding)
with certified planning (the persistent learned roadmap, ``dcplan.planning.certify``; its memory
is kept in the cache for later demos of the same scene and model), re-check the path with an
independent ground-truth pass, and write the path (JSON) and an HTML replay.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .cache import TEST_SEED_OFFSET, cache_dir, cached_model, cached_uniform, model_path
from .files import atomic_write_text
from .groundtruth import GroundTruth
from .metrics import confusion, inference_timings
from .scene import Scene

#: Training samples and held-out samples of the demo (and of ``--checker deepcollide|fastron``).
DEMO_TRAIN = 20_000
DEMO_TEST = 2_000


#: What the demo writes in its output folder: the path (the primary result), then the replay page.
OUTPUT_FILES = ("path.json", "replay.html")


#: Learned checkers the demo and ``dcplan plan --checker NAME`` train (or reuse) by name: the
#: named DeepCollide settings (:data:`dcplan.models.deepcollide.NAMED_SETTINGS`; kept in step by a
#: test, so that this module does not import torch) and Fastron FK.
DEFAULT_CHECKERS = ("deepcollide", "deepcollide-fast", "deepcollide-plus", "deepcollide-fast-plus", "fastron")


def default_spec(name: str) -> tuple[str, dict[str, Any]]:
    """(model kind, settings) of a name in :data:`DEFAULT_CHECKERS`: the paper's DeepCollide, a
    named DeepCollide setting (fast, plus) or Fastron FK."""
    if name in DEFAULT_CHECKERS:
        from .models import named_model

        return named_model(name)
    raise ValueError(f"checker: expected one of {', '.join(DEFAULT_CHECKERS)}, got {name!r}")


def default_train_size(name: str) -> int:
    """Uniform training samples the demo and ``dcplan plan --checker NAME`` use for ``name``:
    :data:`DEMO_TRAIN`, or the size a named setting is meant for when it is meant for more than the
    paper's 30,000 (deepcollide-plus, deepcollide-fast-plus)."""
    kind, _ = default_spec(name)  # a known name
    if kind != "deepcollide":
        return DEMO_TRAIN
    from .models.deepcollide import NAMED_SETTINGS

    size = NAMED_SETTINGS[name][1]
    return size if size > NAMED_SETTINGS["deepcollide"][1] else DEMO_TRAIN


def default_model_path(scene: Scene, name: str, n: int | None = None, seed: int = 0) -> Path:
    """Where the cached model of :func:`default_model` lives."""
    kind, settings = default_spec(name)
    return model_path(scene, kind, default_train_size(name) if n is None else n, seed, settings)


def default_model(scene: Scene, name: str, n: int | None = None, seed: int = 0,
                  progress: bool = False) -> tuple[Any, bool]:
    """The cached model named ``name`` (see :data:`DEFAULT_CHECKERS`) of ``scene`` fitted on ``n``
    uniform samples (default :func:`default_train_size`): (model, trained now)."""
    kind, settings = default_spec(name)
    return cached_model(scene, kind, default_train_size(name) if n is None else n, seed, settings, progress=progress)


@dataclass
class DemoResult:
    summary: dict[str, Any]
    path_file: Path
    html_file: Path | None


def run_demo(
    scene: Scene,
    kind: str = "deepcollide",
    out: str | Path = "results/demo",
    n_train: int | None = None,
    n_test: int = DEMO_TEST,
    seed: int = 0,
    time_limit: float = 5.0,
    html: bool = True,
    log: Any = print,
) -> DemoResult:
    """Run the main job on ``scene``; write ``out/path.json`` and ``out/replay.html``."""
    from .planning import random_query, set_ompl_log_level, verify_path
    from .planning.certify import DEFAULT_STRATEGY, Certifier, path_json

    set_ompl_log_level("error")
    out = Path(out)
    n_train = default_train_size(kind) if n_train is None else n_train
    t0 = time.perf_counter()
    log(f"[1/5] {n_train} uniform training samples of {scene.name} ({scene.dof} DoF), labelled by ground truth ...")
    train = cached_uniform(scene, n_train, seed, progress=True)
    test = cached_uniform(scene, n_test, seed + TEST_SEED_OFFSET, progress=True)
    t_data = time.perf_counter() - t0
    log(f"      occupancy {100 * train.occupancy:.1f} % in collision ({t_data:.1f} s)")
    where = default_model_path(scene, kind, n_train, seed)
    log(f"[2/5] {kind}: {'reusing the cached model' if where.exists() else 'training'} ({where}) ...")
    t1 = time.perf_counter()
    model, trained = default_model(scene, kind, n_train, seed, progress=True)
    t_train = time.perf_counter() - t1
    # one-time work of the first small batch (kernel compilation on a fresh checkout, DeepCollide's
    # first-layer table), timed apart so that neither the timings nor the planning time below include it
    t_setup = time.perf_counter()
    model.score_one(test.q[0])
    model.score(test.q[:2])
    t_setup = time.perf_counter() - t_setup
    c = confusion(model.collides(test.q), test.collides)
    timing = inference_timings(model, test.q, repeats=3)
    log(f"      held-out accuracy {100 * c.accuracy:.1f} % (TPR {100 * c.tpr:.1f} %, TNR {100 * c.tnr:.1f} %) on {len(test)} "
        f"samples; {timing['per_config_us']:.1f} us/config batched incl. FK; {'trained' if trained else 'loaded'} in {t_train:.1f} s")
    log(f"      one-time set-up of the small-batch checker (kernel compilation, table build): {t_setup:.2f} s")

    gt = GroundTruth(scene)
    rng = np.random.default_rng(seed)
    log("[3/5] a hard query: start and goal free under ground truth, straight line colliding ...")
    start, goal = random_query(scene, rng, gt)
    memory_file = cache_dir() / "memory" / f"{scene.fingerprint}-{kind}-{model.identity()}.safetensors"
    cert = Certifier(scene, gt, model, strategy=DEFAULT_STRATEGY, seed=seed, verify="exact")  # whole path, not only states
    memory = cert.load_memory(memory_file) if memory_file.exists() else None
    log(f"[4/5] certified planning ({DEFAULT_STRATEGY}: lazy roadmap with {kind} as the prior, ground truth checks "
        f"only the candidate edges the model calls free; memory {memory_file}"
        f"{f' with {memory.n_edges} edges from {memory.queries} earlier queries' if memory else ', new'}) ...")
    result = cert.query(start, goal, time=time_limit, seed=seed)
    g = result.ground_truth_checks
    log(f"      {'certified' if result.found else 'NOT certified'} in {result.seconds:.3f} s ({result.source}): "
        f"{len(result.waypoints)} waypoints, length {result.length:.2f} rad; {result.total_ground_truth_checks} "
        f"ground-truth checks ({', '.join(f'{k} {v}' for k, v in g.items() if v)})")
    verified = False
    exact_verdict = None
    if result.found:
        v = verify_path(result.waypoints, gt, result.resolution)
        log(f"[5/5] independent ground-truth re-check at {v.resolution:.4f} rad ({v.states_checked} checks, "
            f"{v.seconds:.2f} s): {'collision-free' if v.valid else 'IN COLLISION'}")
        from .planning.exact import certify_path

        ex = certify_path(result.waypoints, gt)
        exact_verdict = ex.verdict
        verified = v.valid and ex.verdict == "certified"
        log(f"      independent exact certification between the states too ({ex.states_checked} checks, {ex.seconds:.2f} s): "
            f"{ex.verdict}" + (f", closest {ex.min_clearance * 1000:.1f} mm" if ex.valid else ""))
    out.mkdir(parents=True, exist_ok=True)
    path_file = out / OUTPUT_FILES[0]
    data = path_json(scene, result, kind, "RRTConnect", seed, time_limit, start, goal)
    atomic_write_text(path_file, json.dumps(data, indent=1) + "\n")  # the primary result first
    html_file = None
    if html and result.found:
        from .viz import write_html

        html_file = out / OUTPUT_FILES[1]
        write_html(scene, result.waypoints, html_file)
    cert.save_memory(memory_file)
    summary = {
        "scene": scene.name, "fingerprint": scene.fingerprint, "checker": kind, "train_samples": n_train,
        "occupancy": train.occupancy, "accuracy": c.accuracy, "tpr": c.tpr, "tnr": c.tnr,
        "per_config_us": timing["per_config_us"], "model_trained_now": trained, "data_s": t_data, "train_s": t_train,
        "found": result.found, "setup_s": t_setup, "planning_s": result.seconds, "verified": verified,
        "exact_verdict": exact_verdict,
        "source": result.source, "test_occupancy": test.occupancy,
        "ground_truth_checks": result.total_ground_truth_checks,
        "waypoints": len(result.waypoints), "total_s": time.perf_counter() - t0,
    }
    gt.close()
    return DemoResult(summary, path_file, html_file)
