"""Exploration reuse study: are the states planners explore better training data than uniform ones?

At an equal budget of ground-truth labels, DeepCollide (recommended setting L=12, beta=1, sigma=1)
is trained on
  (a) uniform samples only;
  (b) states harvested from ground-truth RRTConnect planning on the *train* problems (half the
      budget at most) topped up with uniform samples;
  (c) harvested states alone (up to the whole budget);
and compared on (1) accuracy on a uniform test set, (2) accuracy on the states planners actually
query on the *test* problems (harvested from ground-truth planning on them, labelled by ground
truth), and (3) planning success on the test problems (RRTConnect with the model as checker:
found and ground-truth valid without repair, and after repair).

    python benchmarks/exploration_reuse.py [--scenes paper/pareto-0,paper/pareto-1,paper/pareto-2]
        [--budget 30000] [--test-size 5000] [--time 10] [--quick] [--out results/exploration_reuse]

``--quick`` is a smoke run (a minute at most; what CI runs): one scene, tiny budgets, 2 problems
per set and a small model (``QUICK``, ``QUICK_MODEL``); its numbers say little.

Writes ``result.json`` and ``result.md`` (one table, per scene and mean) to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from dcplan.cache import TEST_SEED_OFFSET, cached_uniform
from dcplan.dataset import Dataset, concatenate
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.metrics import confusion
from dcplan.models import train_model
from dcplan.planbench import CheckerEntry, run_plan_benchmark
from dcplan.planning import harvested_dataset, plan, set_ompl_log_level
from dcplan.problems import load_problems
from dcplan.scene import load_scene

PROBLEMS = Path(__file__).resolve().parent / "problems"
#: ``--quick``: the smoke run's sizes, and its model (instead of the recommended setting).
QUICK = {"scenes": "paper/pareto-0", "budget": 800, "test_size": 300, "time": 2.0, "problems": 2}
QUICK_MODEL = {"L": 4, "width": 32, "epochs": 8, "patience": 0, "threads": 1}


def harvest_planning(scene, problems, gt: GroundTruth, limit: int, time_limit: float, seed: int) -> Dataset:
    """Distinct states ground-truth RRTConnect checked on ``problems`` (runs with new seeds until ``limit``)."""
    parts: list[Dataset] = []
    total, rnd = 0, 0
    while total < limit and rnd < 20:
        for k in range(len(problems)):
            r = plan(scene, gt, problems.starts[k], problems.goals[k], time=time_limit, seed=seed + 1000 * rnd + k,
                     record=True, stop_on_first=True)
            ds, _ = harvested_dataset(scene, r.recorder, exact=True)
            parts.append(ds)
            total += len(ds)
            if total >= limit:
                break
        rnd += 1
    out = concatenate(parts)
    _, first = np.unique(out.q, axis=0, return_index=True)
    out = out.subset(np.sort(first))
    return out.subset(slice(0, limit))


def accuracy(model, ds: Dataset) -> dict[str, float]:
    c = confusion(model.collides(ds.q), ds.collides)
    return {"accuracy": c.accuracy, "tpr": c.tpr, "tnr": c.tnr}


def _first(problems, k: int | None):
    """The first ``k`` problems of a set (all when ``k`` is None)."""
    import dataclasses

    if k is None:
        return problems
    return dataclasses.replace(problems, starts=problems.starts[:k], goals=problems.goals[:k],
                               gt_plan_seconds=tuple(problems.gt_plan_seconds[:k]))


def study_scene(name: str, budget: int, test_size: int, time_limit: float, seed: int,
                model_settings: dict | None = None, n_problems: int | None = None) -> dict:
    scene = load_scene(name)
    stem = name.split("/")[-1]
    train_p = _first(load_problems(PROBLEMS / f"{stem}-train.json", scene), n_problems)
    test_p = _first(load_problems(PROBLEMS / f"{stem}-test.json", scene), n_problems)
    gt = GroundTruth(scene)
    t0 = time.perf_counter()
    harvest = harvest_planning(scene, train_p, gt, budget, time_limit, seed)
    query = harvest_planning(scene, test_p, gt, test_size, time_limit, seed + 7)
    uniform = cached_uniform(scene, budget, seed)
    uniform_test = cached_uniform(scene, test_size, seed + TEST_SEED_OFFSET)
    half = min(len(harvest), budget // 2)
    sets = {
        "a_uniform": uniform,
        "b_harvest_plus_uniform": concatenate([harvest.subset(slice(0, half)), uniform.subset(slice(0, budget - half))]),
        "c_harvest_only": harvest,
    }
    prep_s = time.perf_counter() - t0
    result = {"scene": name, "budget": budget, "harvested_available": len(harvest), "harvest_in_b": half,
              "query_states": len(query), "query_occupancy": query.occupancy, "harvest_occupancy": harvest.occupancy,
              "uniform_occupancy": uniform.occupancy, "prep_s": prep_s, "arms": {}}
    entries = []
    for key, ds in sets.items():
        t1 = time.perf_counter()
        model = train_model("deepcollide", scene, ds, {**(model_settings or {}), "seed": seed})
        row = {"train_size": len(ds), "train_s": time.perf_counter() - t1,
               "uniform_test": accuracy(model, uniform_test), "query_states": accuracy(model, query)}
        result["arms"][key] = row
        entries.append(CheckerEntry(key, model))
    rows = run_plan_benchmark(scene, test_p, entries, ["RRTConnect"], runs=1, time=time_limit, progress=False, seed=seed)
    for key in sets:
        rs = [r for r in rows if r["checker"] == key]
        result["arms"][key]["planning"] = {
            "problems": len(rs),
            "found": float(np.mean([r["found"] for r in rs])),
            "success_no_repair": float(np.mean([r["gt_valid"] for r in rs])),
            "success_after_repair": float(np.mean([r["success"] for r in rs])),
            "median_total_s": float(np.median([r["total_s"] for r in rs])),
        }
    gt.close()
    return result


def table(results: list[dict]) -> str:
    lines = ["| scene | training set | n | harvested | uniform-test acc % | query-state acc % | query TPR % | "
             "plan found % | GT-valid % (no repair) | success % (repair) | median total s |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = list(results[0]["arms"])
    for r in results + ([_mean(results)] if len(results) > 1 else []):
        for k in keys:
            a = r["arms"][k]
            n_h = {"a_uniform": 0, "b_harvest_plus_uniform": r["harvest_in_b"], "c_harvest_only": a["train_size"]}[k]
            p = a["planning"]
            lines.append(
                f"| {r['scene']} | {k} | {a['train_size']} | {n_h} | {100 * a['uniform_test']['accuracy']:.1f} "
                f"| {100 * a['query_states']['accuracy']:.1f} | {100 * a['query_states']['tpr']:.1f} | {100 * p['found']:.0f} "
                f"| {100 * p['success_no_repair']:.0f} | {100 * p['success_after_repair']:.0f} | {p['median_total_s']:.2f} |")
    return "\n".join(lines)


def _mean(results: list[dict]) -> dict:
    out = {"scene": "mean", "harvest_in_b": int(np.mean([r["harvest_in_b"] for r in results])), "arms": {}}
    for k in results[0]["arms"]:
        arms = [r["arms"][k] for r in results]
        out["arms"][k] = {
            "train_size": int(np.mean([a["train_size"] for a in arms])),
            "uniform_test": {m: float(np.mean([a["uniform_test"][m] for a in arms])) for m in ("accuracy", "tpr", "tnr")},
            "query_states": {m: float(np.mean([a["query_states"][m] for a in arms])) for m in ("accuracy", "tpr", "tnr")},
            "planning": {m: float(np.mean([a["planning"][m] for a in arms])) for m in
                         ("found", "success_no_repair", "success_after_repair", "median_total_s")},
        }
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="paper/pareto-0,paper/pareto-1,paper/pareto-2", help="comma-separated scenes")
    ap.add_argument("--budget", type=int, default=30000, help="ground-truth labels per training set")
    ap.add_argument("--test-size", type=int, default=5000, help="uniform test samples and query states per scene")
    ap.add_argument("--time", type=float, default=10.0, help="planning time limit per run, seconds")
    ap.add_argument("--seed", type=int, default=0, help="seed of data, training and planning")
    ap.add_argument("--problems", type=int, default=None, help="use the first K train and test problems (default all)")
    ap.add_argument("--quick", action="store_true", help=f"a smoke run: {QUICK}, a small model {QUICK_MODEL}")
    ap.add_argument("--out", type=Path, default=Path("results/exploration_reuse"), help="output folder")
    args = ap.parse_args(argv)
    settings: dict = {}
    if args.quick:
        vars(args).update(QUICK)
        settings = dict(QUICK_MODEL)
    set_ompl_log_level("error")
    started = time.perf_counter()
    results = []
    for name in [s.strip() for s in args.scenes.split(",") if s.strip()]:
        print(f"{name}: harvesting, training 3 models, planning on the test problems ...", flush=True)
        results.append(study_scene(name, args.budget, args.test_size, args.time, args.seed, settings, args.problems))
        print(table(results[-1:]), flush=True)
    wall = time.perf_counter() - started
    model = f"DeepCollide {settings} (--quick: a smoke run, tiny sizes)" if args.quick else "DeepCollide L=12, beta=1, sigma=1"
    text = "\n".join([
        "# Exploration reuse: uniform vs harvested training data at an equal ground-truth budget",
        "",
        f"Budget {args.budget} labels per training set; {model}; test: {args.test_size} uniform "
        f"samples and up to {args.test_size} states that ground-truth RRTConnect queried on the test problems; planning: "
        f"RRTConnect, {args.time} s limit, test problems of benchmarks/problems/. (b) holds at most half the budget in "
        f"harvested states; {'the first %d' % args.problems if args.problems else 'all'} problems of each set. "
        f"Machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cores; the benchmark took {wall:.0f} s.",
        "",
        table(results),
        "",
    ])
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "result.json", json.dumps({"results": results, "settings": {
        **{k: getattr(args, k) for k in ("scenes", "budget", "test_size", "time", "seed", "problems", "quick")},
        "model": settings or "recommended"}, "wall_s": wall}, indent=1))
    atomic_write_text(args.out / "result.md", text)
    print(text)
    return {"results": results}


if __name__ == "__main__":
    main()
