"""Fine-tuning the learned prior on ground truth's verdicts along a certified query stream (issue 11, item 3).

For each scene, the first half of the query stream (``benchmarks/problems/<scene>-stream.json``,
as in ``query_stream.py``) is answered by the certified roadmap with the paper-setting DeepCollide
(``--train`` uniform samples); every state ground truth judged on the way (the learned loop's
candidate edges, growth near the endpoints, ground-truth fallbacks) is recorded with its verdict.
A second model is then trained, with the same settings, on the uniform samples plus up to
``--harvest-cap`` of those recorded states (DAgger-like: the planner's own visits, labelled by
ground truth). The second half of the stream is answered twice from the same roadmap memory (a
copy taken after the first half): once with the original model, once with the fine-tuned one.

Reported per scene: P(collides | the model says free) on the states ground truth judged in the
second half with the *original* model (planner-visited states that neither model was trained on),
for both models; the same on 5,000 uniform test samples, and uniform accuracy; the second half's
certified time, ground-truth checks and learned share with each model; training seconds. Writes
``summary.md`` and ``summary.json`` to ``--out``.

    python benchmarks/stream_finetune.py [--scenes paper/pareto-0] [--queries 50] [--time 10]
        [--train 30000] [--harvest-cap 30000] [--seed 0] [--quick] [--out results/stream_finetune]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from dcplan.cache import TEST_SEED_OFFSET, cached_model, cached_uniform
from dcplan.dataset import concatenate
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.models import train_model
from dcplan.planning import set_ompl_log_level
from dcplan.planning.certify import Certifier
from dcplan.planning.checkers import Recorder, RecordingChecker
from dcplan.planning.harvest import harvested_dataset
from dcplan.scene import load_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from query_stream import STREAMS, cell, stream_queries  # noqa: E402  (one place for the stream's queries and cells)

QUICK = {"scenes": "demo", "queries": 8, "time": 3.0, "train": 3000, "harvest_cap": 3000}
QUICK_MODEL = {"L": 6, "width": 64, "epochs": 15, "patience": 0, "threads": 1}


def false_free(model, q: np.ndarray, collides: np.ndarray) -> dict:
    """P(collides | ``model`` says free) over states ``q`` (n, dof) with ground-truth labels, and counts."""
    says_free = ~np.asarray(model.check(q), dtype=bool) if len(q) else np.zeros(0, bool)
    n_free = int(says_free.sum())
    return {"says_free": n_free, "of": len(q),
            "p_collides_given_free": float(collides[says_free].mean()) if n_free else math.nan}


def run_half(cert: Certifier, queries: list, time_limit: float, seed0: int) -> dict:
    t0 = time.perf_counter()
    rs = [cert.query(s, g, time=time_limit, seed=seed0 + k) for k, (s, g) in enumerate(queries)]
    found = [r for r in rs if r.found]
    rm = [r.detail.get("roadmap", {}) for r in rs]
    bad = sum(d.get("edges_rejected_by_ground_truth", 0) for d in rm)
    judged = bad + sum(d.get("edges_certified", 0) for d in rm)
    return {"queries": len(rs), "certified": len(found), "seconds": time.perf_counter() - t0,
            "edges_false_free": bad / judged if judged else math.nan,
            "gt_checks": int(sum(r.total_ground_truth_checks for r in rs)),
            "learned_share": float(np.mean([r.source == "learned" for r in found])) if found else math.nan}


def run_scene(name: str, args: argparse.Namespace, settings: dict) -> dict:
    scene = load_scene(name)
    gt = GroundTruth(scene)
    rec = RecordingChecker(gt, scene.dof)
    m0, trained0 = cached_model(scene, "deepcollide", args.train, args.seed, settings, progress=False)
    queries = stream_queries(scene, gt, args)
    half = len(queries) // 2
    first, second = queries[:half], queries[half:]

    cert = Certifier(scene, rec, m0, strategy="roadmap", seed=args.seed)
    a = run_half(cert, first, args.time, args.seed)
    visited_a, _ = harvested_dataset(scene, rec.recorder, exact=True, seed=args.seed)
    memory = copy.deepcopy(cert.memory)  # the roadmap after the first half, for both second halves

    rec.recorder = Recorder(scene.dof)
    b0 = run_half(cert, second, args.time, args.seed + half)
    visited_b, _ = harvested_dataset(scene, rec.recorder, exact=True, seed=args.seed)
    qb, cb = visited_b.q, visited_b.collides

    rng = np.random.default_rng(args.seed + 5)
    keep = np.sort(rng.permutation(len(visited_a))[: args.harvest_cap])
    uniform = cached_uniform(scene, args.train, args.seed)
    harvest = visited_a.subset(keep)
    t0 = time.perf_counter()
    m1 = train_model("deepcollide", scene, concatenate([uniform, harvest]), dict(settings), progress=False)
    train_s = time.perf_counter() - t0

    rec.recorder = Recorder(scene.dof)
    b1 = run_half(Certifier(scene, rec, m1, strategy="roadmap", seed=args.seed, memory=memory),
                  second, args.time, args.seed + half)
    test = cached_uniform(scene, 5000, args.seed + TEST_SEED_OFFSET)
    gt.close()
    out = {"scene": name, "queries": len(queries), "model_trained_now": trained0,
           "first_half": a, "recorded_first_half": len(visited_a),
           "recorded_first_half_colliding": visited_a.occupancy,
           "harvest_used": len(keep), "finetune_train_seconds": train_s,
           "second_half_original": b0, "second_half_finetuned": b1,
           "visited_second_half": {"states": len(qb), "colliding": float(cb.mean()) if len(cb) else math.nan,
                                   "original": false_free(m0, qb, cb), "finetuned": false_free(m1, qb, cb)},
           "uniform_test": {"original": {**false_free(m0, test.q, test.collides),
                                         "accuracy": float(np.mean(m0.check(test.q) == test.collides))},
                            "finetuned": {**false_free(m1, test.q, test.collides),
                                          "accuracy": float(np.mean(m1.check(test.q) == test.collides))}}}
    print(f"  {name}: P(collides | says free) on visited states {out['visited_second_half']['original']['p_collides_given_free']:.3f}"
          f" -> {out['visited_second_half']['finetuned']['p_collides_given_free']:.3f}; second half "
          f"{b0['seconds']:.1f} s -> {b1['seconds']:.1f} s", flush=True)
    return out


def _markdown(res: dict) -> str:
    m = res["meta"]
    f = lambda v, d=1: cell(v, d)  # noqa: E731
    lines = [
        "# Fine-tuning the learned prior on ground truth's verdicts along the stream", "",
        f"Scenes {', '.join(m['scenes'])}; {m['queries']} stream queries each ({m['stream']}), {m['time_s']} s per "
        f"query; model DeepCollide {m['model_settings']} on {m['train']} uniform samples; fine-tuned model: the same "
        f"settings trained on those samples plus up to {m['harvest_cap']} states ground truth judged in the first half. "
        f"Machine {m['machine']}; this run took {m['elapsed_s']:.0f} s.", "",
        "*P(free→collides)*: P(collides | the model says free). *Visited*: the distinct states ground truth judged "
        "while the original model answered the second half (neither model trained on them); ground truth stops at "
        "an edge's first colliding state, so these are mostly free. *False-free edges*: of the candidate edges the "
        "prior called free and ground truth judged in the second half, the share that collide.", "",
        "| scene | recorded (1st half) | harvest used | fine-tune s | visited states | P(free→collides) visited, "
        "original → fine-tuned | uniform, original → fine-tuned | uniform accuracy % | 2nd half s | 2nd half GT checks "
        "| false-free edges % | learned % |",
        "|---|---:|---:|---:|---:|---|---|---|---|---|---|---|",
    ]
    for r in res["scenes"]:
        v, u, b0, b1 = r["visited_second_half"], r["uniform_test"], r["second_half_original"], r["second_half_finetuned"]
        lines.append(
            f"| {r['scene']} | {r['recorded_first_half']} | {r['harvest_used']} | {f(r['finetune_train_seconds'], 0)} "
            f"| {v['states']} | {f(v['original']['p_collides_given_free'], 3)} → {f(v['finetuned']['p_collides_given_free'], 3)} "
            f"| {f(u['original']['p_collides_given_free'], 3)} → {f(u['finetuned']['p_collides_given_free'], 3)} "
            f"| {f(100 * u['original']['accuracy'])} → {f(100 * u['finetuned']['accuracy'])} "
            f"| {f(b0['seconds'])} → {f(b1['seconds'])} | {b0['gt_checks']} → {b1['gt_checks']} "
            f"| {f(100 * b0['edges_false_free'])} → {f(100 * b1['edges_false_free'])} "
            f"| {f(100 * b0['learned_share'], 0)} → {f(100 * b1['learned_share'], 0)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="paper/pareto-0")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--time", type=float, default=10.0, help="seconds per certified query")
    ap.add_argument("--train", type=int, default=30000, help="uniform training samples (paper setting)")
    ap.add_argument("--harvest-cap", type=int, default=30000, help="recorded states added to the training data, at most")
    ap.add_argument("--stream", choices=tuple(STREAMS), default="solvable", help="as in query_stream.py")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help=f"a smoke run: {QUICK}, a small model {QUICK_MODEL}")
    ap.add_argument("--out", type=Path, default=Path("results/stream_finetune"))
    args = ap.parse_args(argv)
    settings: dict = {}
    if args.quick:
        vars(args).update(QUICK)
        settings = dict(QUICK_MODEL)
        args.stream = "random"
    if args.queries < 2 or args.train < 1 or not args.time > 0 or args.harvest_cap < 1:
        ap.error("--queries must be >= 2, --train, --time and --harvest-cap positive")
    set_ompl_log_level("error")
    started = time.perf_counter()
    scenes = [s for s in args.scenes.split(",") if s]
    rows = [run_scene(name, args, settings) for name in scenes]
    meta = {"scenes": scenes, "queries": args.queries, "time_s": args.time, "train": args.train,
            "harvest_cap": args.harvest_cap, "stream": args.stream, "seed": args.seed, "quick": args.quick,
            "model_settings": settings or "paper", "elapsed_s": time.perf_counter() - started,
            "machine": f"{platform.machine()} {platform.processor()}, {platform.python_version()}"}
    res = {"meta": meta, "scenes": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "summary.json", json.dumps(res, indent=1, default=str))
    text = _markdown(res)
    atomic_write_text(args.out / "summary.md", text)
    print(text)
    return res


if __name__ == "__main__":
    main()
