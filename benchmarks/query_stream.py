"""A stream of certified queries per scene: one persistent learned roadmap vs ground-truth planning.

For each scene, ``--queries`` start/goal pairs are answered in order (``--stream solvable``, the
default: the pairs shipped in ``benchmarks/problems/<scene>-stream.json``, made with ``dcplan
problems -k 50 --seed 300 --time 20``: free endpoints, colliding straight line, each solved by
ground-truth RRTConnect within 20 s; ``--stream random``: fresh pairs drawn with ``--seed``, of
which some have no solution: on pareto-2 half of them, which then cost every method its whole
budget) by three certified strategies
(``dcplan.planning.certify``), each returning only paths ground truth accepts at a quarter of the
planning resolution:

- ``groundtruth``: RRTConnect with ground truth per query, then verification and repair;
- ``roadmap``: one persistent lazy roadmap with the learned prior (DeepCollide, paper setting,
  ``--train`` uniform samples) for the whole stream;
- ``lazyprm``: the same persistent roadmap without the prior (every unchecked edge presumed
  free), the baseline that isolates the prior's contribution.

Labelling and training the model are paid once per scene and reported beside the stream, not in
its total; building and growing the roadmap are in the total. Every returned path is re-checked by
an independent ground-truth object at the verification resolution (and, for information, at half
of it). Writes ``summary.md``, ``summary.json``, ``queries.csv`` and ``stream.png`` to ``--out``.

    python benchmarks/query_stream.py [--scenes paper/pareto-0,paper/pareto-1,paper/pareto-2]
        [--queries 50] [--time 10] [--lazyprm-time 5] [--model deepcollide] [--train N]
        [--stream solvable|random] [--seed 0] [--quick]
        [--out results/query_stream]

Targets (issue 11): total certified time of the roadmap over the stream <= 1/3 of ground truth's;
ground-truth checks per query over the last 10 queries <= 1/5 of ground truth's; the learned prior
spends <= 1/2 the ground-truth edge checks of the prior-free roadmap.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from dcplan.cache import cached_model
from dcplan.models.deepcollide import NAMED_SETTINGS
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.planbench import ratio_cost
from dcplan.planning import random_query, set_ompl_log_level, verify_path
from dcplan.planning.certify import Certifier
from dcplan.problems import load_problems
from dcplan.scene import load_scene

PROBLEMS = Path(__file__).resolve().parent / "problems"

METHODS = ("groundtruth", "roadmap", "lazyprm")
STREAMS = {
    "solvable": "the shipped stream benchmarks/problems/<scene>-stream.json: free endpoints, colliding straight "
                "line, every pair solved by ground-truth RRTConnect within 20 s when the file was made",
    "random": "fresh random pairs: free endpoints, colliding straight line; some have no solution",
}
#: The ablation (``--ablate-corrections``): the learned roadmap with ground truth's corrections
#: (radius 0.25 rad; the default roadmap has none, see ``dcplan.planning.roadmap.HIT_RADIUS``).
CORRECTED = "roadmap-corrected"
QUICK = {"scenes": "demo", "queries": 6, "time": 4.0, "lazyprm_time": 2.0, "train": 4000}
QUICK_MODEL = {"L": 6, "width": 64, "epochs": 15, "patience": 0, "threads": 1}


def run_scene(name: str, args: argparse.Namespace, model_settings: dict) -> tuple[list[dict], dict]:
    scene = load_scene(name)
    gt = GroundTruth(scene)
    t0 = time.perf_counter()
    model, trained = cached_model(scene, "deepcollide", args.train, args.seed, model_settings, progress=False)
    prep = {"model_seconds": time.perf_counter() - t0, "trained_now": trained,
            "train_seconds": model.training_summary_.get("train_seconds"), "train_samples": args.train,
            "settings": model_settings or "paper (defaults)", "model_file": model.provenance_["path"]}
    queries = stream_queries(scene, gt, args)
    fresh = GroundTruth(scene)  # the independent re-check
    rows: list[dict] = []
    for method in methods(args):
        strategy = "roadmap" if method == CORRECTED else method
        options = {"hit_radius": 0.25} if method == CORRECTED else None
        cert = Certifier(scene, gt, model if strategy == "roadmap" else None, strategy=strategy, seed=args.seed,
                         roadmap_options=options)
        limit = args.lazyprm_time if method == "lazyprm" else args.time
        for k, (s, g) in enumerate(queries):
            r = cert.query(s, g, time=limit, seed=args.seed + k)
            recheck = verify_path(r.waypoints, fresh, r.resolution).valid if r.found else None
            half = verify_path(r.waypoints, fresh, r.resolution / 2).valid if r.found else None
            gtc = r.ground_truth_checks
            rows.append({
                "scene": name, "method": method, "query": k, "found": r.found, "source": r.source,
                "seconds": r.seconds, "gt_seconds": r.ground_truth_seconds, "gt_checks": r.total_ground_truth_checks,
                **{f"gt_{p}": gtc.get(p, 0) for p in ("planning", "loop", "verification", "repair", "fallback")},
                "length_rad": r.length if r.found else math.nan, "recheck_valid": recheck,
                "recheck_half_valid": half, "rounds": r.rounds,
                "edges_rejected_by_prior": r.detail.get("roadmap", {}).get("edges_rejected_by_prior", 0),
                "edges_rejected_by_gt": r.detail.get("roadmap", {}).get("edges_rejected_by_ground_truth", 0),
                "edges_certified": r.detail.get("roadmap", {}).get("edges_certified", 0),
                "growths": r.detail.get("roadmap", {}).get("grown", 0),
            })
        if cert.memory is not None:
            prep[f"{method}_memory"] = cert.memory.stats()
        print(f"  {name} {method}: {sum(x['found'] for x in rows if x['method'] == method)}/{len(queries)} certified, "
              f"{sum(x['seconds'] for x in rows if x['method'] == method):.1f} s", flush=True)
    gt.close()
    fresh.close()
    return rows, prep


def stream_file(scene_name: str) -> Path:
    """The shipped stream of a scene: ``benchmarks/problems/<scene>-stream.json``."""
    return PROBLEMS / f"{scene_name.split('/')[-1]}-stream.json"


def stream_queries(scene, gt: GroundTruth, args: argparse.Namespace) -> list:
    """The first ``--queries`` start/goal pairs of the stream (see ``--stream``)."""
    if args.stream == "solvable":
        path = stream_file(scene.name)
        if not path.exists():
            raise SystemExit(f"--stream solvable: {path} does not exist (make it with dcplan problems, "
                             f"or use --stream random)")
        problems = load_problems(path, scene)
        if len(problems) < args.queries:
            raise SystemExit(f"--queries {args.queries}: {path} holds only {len(problems)} pairs")
        return list(zip(problems.starts[: args.queries], problems.goals[: args.queries]))
    rng = np.random.default_rng(args.seed + 11)
    return [random_query(scene, rng, gt) for _ in range(args.queries)]


def methods(args: argparse.Namespace) -> tuple[str, ...]:
    return (*METHODS, CORRECTED) if args.ablate_corrections else METHODS


def aggregate(rows: list[dict]) -> dict:
    out: dict = {}
    solved = {(r["scene"], r["query"]) for r in rows if r["found"]}  # certified by some method
    for m in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == m]
        found = [r for r in rs if r["found"]]
        # the last 10 queries of each scene's stream (every scene's memory is its own)
        last = [r for scene in dict.fromkeys(x["scene"] for x in rs) for r in [x for x in rs if x["scene"] == scene][-10:]]
        judged = sum(r["edges_rejected_by_gt"] + r["edges_certified"] for r in rs)
        out[m] = {
            "queries": len(rs), "certified": len(found),
            "learned_share": float(np.mean([r["source"] == "learned" for r in found])) if found else math.nan,
            "total_seconds": float(sum(r["seconds"] for r in rs)),
            "solvable_queries": sum((r["scene"], r["query"]) in solved for r in rs),
            "solvable_seconds": float(sum(r["seconds"] for r in rs if (r["scene"], r["query"]) in solved)),
            "edges_false_free": (sum(r["edges_rejected_by_gt"] for r in rs) / judged) if judged else math.nan,
            "median_seconds": float(np.median([r["seconds"] for r in rs])),
            "gt_checks_per_query": float(np.mean([r["gt_checks"] for r in rs])),
            "gt_checks_per_query_last10": float(np.mean([r["gt_checks"] for r in last])),
            "gt_loop_checks_per_query": float(np.mean([r["gt_loop"] for r in rs])),
            "gt_seconds": float(sum(r["gt_seconds"] for r in rs)),
            "median_length_rad": float(np.median([r["length_rad"] for r in found])) if found else math.nan,
            "recheck_failures": int(sum(r["recheck_valid"] is False for r in rs)),
            "half_resolution_recheck_failures": int(sum(r["recheck_half_valid"] is False for r in rs)),
        }
    return out


def _plot(path: Path, rows: list[dict], scenes: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(scenes), figsize=(4.2 * len(scenes), 6.4), squeeze=False)
    for j, name in enumerate(scenes):
        for m in dict.fromkeys(r["method"] for r in rows):
            rs = [r for r in rows if r["scene"] == name and r["method"] == m]
            if not rs:
                continue
            axes[0, j].plot(np.cumsum([r["seconds"] for r in rs]), label=m)
            axes[1, j].plot([r["gt_checks"] for r in rs], label=m, marker=".", lw=0.8)
        axes[0, j].set_title(name, fontsize=9)
        axes[0, j].set_ylabel("cumulative certified time (s)")
        axes[1, j].set_ylabel("ground-truth checks per query")
        axes[1, j].set_yscale("log")
        axes[1, j].set_xlabel("query")
        axes[0, j].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="paper/pareto-0,paper/pareto-1,paper/pareto-2")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--time", type=float, default=10.0, help="seconds per certified query (learned share, then fallback)")
    ap.add_argument("--lazyprm-time", type=float, default=5.0, help="seconds per query for the prior-free roadmap")
    ap.add_argument("--train", type=int, default=None, help="uniform training samples of the model "
                    "(default: the setting's, 30000 for the paper's)")
    ap.add_argument("--model", default="deepcollide", choices=sorted(NAMED_SETTINGS),
                    help="the learned prior's DeepCollide setting (default the paper's)")
    ap.add_argument("--stream", choices=tuple(STREAMS), default="solvable",
                    help="; ".join(f"{k}: {v}" for k, v in STREAMS.items()))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ablate-corrections", action="store_true",
                    help=f"also run {CORRECTED}: the learned roadmap with ground truth's corrections")
    ap.add_argument("--quick", action="store_true", help=f"a smoke run: {QUICK}, a small model {QUICK_MODEL}")
    ap.add_argument("--out", type=Path, default=Path("results/query_stream"))
    args = ap.parse_args(argv)
    settings, default_train = NAMED_SETTINGS[args.model]
    settings = dict(settings)
    args.train = default_train if args.train is None else args.train
    if args.quick:
        vars(args).update(QUICK)
        settings = dict(QUICK_MODEL)
        args.stream = "random"  # the demo scene ships no stream
    if args.queries < 1 or args.train < 1 or not args.time > 0 or not args.lazyprm_time > 0:
        ap.error("--queries, --train, --time and --lazyprm-time must be positive")
    set_ompl_log_level("error")
    started = time.perf_counter()
    scenes = [s for s in args.scenes.split(",") if s]
    rows, prep = [], {}
    for name in scenes:
        print(f"{name}: model, then {args.queries} queries x {len(methods(args))} methods", flush=True)
        r, p = run_scene(name, args, settings)
        rows += r
        prep[name] = p
    per_scene = {name: aggregate([r for r in rows if r["scene"] == name]) for name in scenes}
    overall = aggregate(rows)
    elapsed = time.perf_counter() - started
    g, rm, lz = overall["groundtruth"], overall["roadmap"], overall["lazyprm"]
    ratios = {
        "total_time_roadmap_over_gt": rm["total_seconds"] / g["total_seconds"],
        "solvable_time_roadmap_over_gt": rm["solvable_seconds"] / max(g["solvable_seconds"], 1e-9),
        "last10_checks_roadmap_over_gt": rm["gt_checks_per_query_last10"] / g["gt_checks_per_query_last10"],
        "loop_checks_roadmap_over_lazyprm": rm["gt_loop_checks_per_query"] / max(lz["gt_loop_checks_per_query"], 1e-9),
        "checks_roadmap_over_lazyprm": rm["gt_checks_per_query"] / max(lz["gt_checks_per_query"], 1e-9),
    }
    # break-even cost of a ground-truth check: time outside ground truth + c * checks, equal for both
    n_g, n_r = g["gt_checks_per_query"], rm["gt_checks_per_query"]
    a_g = (g["total_seconds"] - g["gt_seconds"]) / g["queries"]
    a_r = (rm["total_seconds"] - rm["gt_seconds"]) / rm["queries"]
    measured_c = g["gt_seconds"] / max(g["gt_checks_per_query"] * g["queries"], 1)
    break_even = ratio_cost(a_r, n_r, a_g, n_g, 1.0)
    third = ratio_cost(a_r, n_r, a_g, n_g, 1 / 3)
    meta = {"scenes": scenes, "queries": args.queries, "time_s": args.time, "lazyprm_time_s": args.lazyprm_time,
            "train": args.train, "seed": args.seed, "quick": args.quick, "stream": args.stream, "model": args.model,
            "methods": list(methods(args)), "model_settings": settings or "paper",
            "machine": f"{platform.machine()} {platform.processor()}, {platform.python_version()}",
            "elapsed_s": elapsed, "measured_gt_us_per_check": 1e6 * measured_c,
            "break_even_gt_us_per_check": 1e6 * break_even if math.isfinite(break_even) else None,
            "third_gt_us_per_check": 1e6 * third if math.isfinite(third) else None}
    result = {"meta": meta, "preparation": prep, "per_scene": per_scene, "overall": overall, "ratios": ratios}
    args.out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(args.out / "queries.csv", buf.getvalue())
    atomic_write_text(args.out / "summary.json", json.dumps(result, indent=1, default=str))
    _plot(args.out / "stream.png", rows, scenes)
    text = _markdown(result)
    atomic_write_text(args.out / "summary.md", text)
    print(text)
    return result


def cell(v: float | None, digits: int = 2) -> str:
    """A table cell: ``v`` with ``digits`` decimals, or "-" when it is None or not finite."""
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def _markdown(res: dict) -> str:
    m = res["meta"]
    f = cell
    lines = [
        "# Certified query stream: persistent learned roadmap vs ground-truth planning", "",
        f"Scenes {', '.join(m['scenes'])}; {m['queries']} queries each ({STREAMS[m['stream']]}), "
        f"answered in order; {m['time_s']} s per query ({m['lazyprm_time_s']} s for lazyprm), half of it for the "
        f"learned pipeline before a ground-truth fallback. Model: {m['model']} {m['model_settings']}, "
        f"{m['train']} uniform samples (cost below, not in the totals). Machine {m['machine']}; "
        f"this run took {m['elapsed_s']:.0f} s. Every path certified at 1/4 of the planning resolution. "
        "*Solvable s*: time over the queries some method certified (a query nobody solves costs every method its "
        "whole budget). *False-free edges*: of the candidate edges ground truth judged in the loop (the prior "
        "called them free; lazyprm presumes every edge free), the share that collide.", "",
        "| scene | method | certified | learned % | total s | solvable s (n) | median s | GT checks / query | last 10 "
        "| GT loop checks / query | false-free edges % | median length rad | re-check fails (1/4, 1/8) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for scene, agg in [*res["per_scene"].items(), ("all", res["overall"])]:
        for meth, a in agg.items():
            lines.append(
                f"| {scene} | {meth} | {a['certified']}/{a['queries']} | {f(100 * a['learned_share'], 0)} "
                f"| {f(a['total_seconds'], 1)} | {f(a['solvable_seconds'], 1)} ({a['solvable_queries']}) "
                f"| {f(a['median_seconds'], 3)} | {a['gt_checks_per_query']:.0f} "
                f"| {a['gt_checks_per_query_last10']:.0f} | {a['gt_loop_checks_per_query']:.0f} "
                f"| {f(100 * a['edges_false_free'], 1)} "
                f"| {f(a['median_length_rad'], 1)} | {a['recheck_failures']}, {a['half_resolution_recheck_failures']} |")
    r = res["ratios"]
    lines += [
        "", "## Targets", "",
        f"- total certified time, roadmap / ground truth: {r['total_time_roadmap_over_gt']:.2f} (target <= 0.33: "
        f"{'met' if r['total_time_roadmap_over_gt'] <= 1 / 3 else 'NOT met'}); over the queries some method "
        f"certified (solvable s): {r['solvable_time_roadmap_over_gt']:.2f}",
        f"- GT checks per query over the last 10, roadmap / ground truth: {r['last10_checks_roadmap_over_gt']:.2f} "
        f"(target <= 0.20: {'met' if r['last10_checks_roadmap_over_gt'] <= 0.2 else 'NOT met'})",
        f"- GT edge checks in the loop, learned prior / prior-free: {r['loop_checks_roadmap_over_lazyprm']:.2f} "
        f"(target <= 0.5: {'met' if r['loop_checks_roadmap_over_lazyprm'] <= 0.5 else 'NOT met'}); all GT checks: "
        f"{r['checks_roadmap_over_lazyprm']:.2f}",
        f"- measured ground-truth cost {f(m['measured_gt_us_per_check'], 0)} us per check; break-even cost above which "
        f"the roadmap beats ground-truth planning per query: {f(m['break_even_gt_us_per_check'], 0)} us; above which "
        f"its total is <= 1/3 of ground truth's: {f(m.get('third_gt_us_per_check'), 0)} us (ground truth's cost per "
        "check scaled, both sides' time outside ground truth as measured)",
        "", "## Once per scene (not in the totals)", "",
    ]
    for scene, p in res["preparation"].items():
        lines.append(f"- {scene}: model {'trained now' if p['trained_now'] else 'loaded from the cache'} in "
                     f"{p['model_seconds']:.1f} s (training alone {f(p['train_seconds'], 1)} s on {p['train_samples']} "
                     f"samples); roadmap memory at the end: {p.get('roadmap_memory')}")
    lines += ["", "![stream](stream.png)", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
