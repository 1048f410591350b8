"""Planner success against ground truth with learned checkers, and the safety knob.

On each scene (default ``paper/pareto-0..2``) with its shipped *test* problems
(``benchmarks/problems/<scene>-test.json``): ground truth, DeepCollide (recommended setting) and
Fastron FK (authors' setting), each trained on ``--train`` uniform samples (cached), plan with each
preset; every found path is verified densely with ground truth and repaired when invalid
(``dcplan.planbench``). Then the safety knob: DeepCollide with each decision threshold in
``--thresholds`` plans with RRTConnect without repair, giving the ground-truth-invalid path rate
against the found rate. Writes per-scene benchmark folders (runs.csv, OMPL logs, plots) and a
combined ``summary.md`` / ``summary.json`` to ``--out``.

    python benchmarks/planning_success.py [--scenes paper/pareto-0,paper/pareto-1,paper/pareto-2]
        [--presets RRTConnect,RRT,PRM] [--runs 1] [--time 10] [--train 30000]
        [--thresholds -0.5,0,0.5,1] [--quick] [--out results/planning_success]
    python benchmarks/planning_success.py --certify groundtruth,roadmap [--model deepcollide-fast-plus] [--runs 3]

``--quick`` is a smoke run (a minute at most; what CI runs): one 2-arm scene, 2 problems, RRTConnect,
tiny models (``QUICK``, ``QUICK_MODELS``); its numbers say little. Settings differ from
``checker_cost.py`` on purpose and are printed: Fastron FK here is the authors' example (beta 100),
there beta 1.

Targets: DeepCollide with repair succeeds at least as often as ground-truth planning, with a
median total time (plan + verify + repair) at most 1/3 of ground truth's, in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
from collections import defaultdict
from pathlib import Path

import numpy as np

from dcplan.cache import cached_model
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.models.deepcollide import NAMED_SETTINGS
from dcplan.planbench import CheckerEntry, run_plan_benchmark
from dcplan.problems import load_problems
from dcplan.scene import load_scene

PROBLEMS = Path(__file__).resolve().parent / "problems"
MAX_TRAIN = 10_000_000  # --train: uniform samples labelled per model, at most
FASTRON = {"gamma": 10, "beta": 100, "max_support_points": 3000, "max_updates": 5000}
#: ``--quick``: the smoke run's sizes, and its models (DeepCollide, Fastron FK) instead of the above.
QUICK = {"scenes": "paper/dof-2arms-0", "presets": "RRTConnect", "time": 2.0, "train": 1500, "thresholds": "0,1",
         "problems": 2}
QUICK_MODELS = ({"L": 4, "width": 32, "epochs": 8, "patience": 0, "threads": 1},
                {"gamma": 10, "beta": 100, "max_support_points": 500, "max_updates": 1000})


def _load(scene, name: str, k: int | None):
    """The scene's shipped test problems, the first ``k`` of them (all when ``k`` is None)."""
    import dataclasses

    ps = load_problems(PROBLEMS / f"{name.split('/')[-1]}-test.json", scene)
    if k is None:
        return ps
    return dataclasses.replace(ps, starts=ps.starts[:k], goals=ps.goals[:k], gt_plan_seconds=tuple(ps.gt_plan_seconds[:k]))


def _agg(rows: list[dict]) -> dict:
    found = [r for r in rows if r["found"]]
    return {
        "runs": len(rows),
        "found_rate": float(np.mean([r["found"] for r in rows])),
        "invalid_path_rate": float(np.mean([not r["gt_valid"] for r in found])) if found else math.nan,
        "success_no_repair": float(np.mean([r["gt_valid"] for r in rows])),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "median_total_s": float(np.median([r["total_s"] for r in rows])),
        "median_plan_s": float(np.median([r["plan_s"] for r in rows])),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="paper/pareto-0,paper/pareto-1,paper/pareto-2")
    ap.add_argument("--presets", default="RRTConnect,RRT,PRM")
    ap.add_argument("--runs", type=int, default=1, help="runs per problem")
    ap.add_argument("--time", type=float, default=10.0, help="planning time limit per run, seconds")
    ap.add_argument("--train", type=int, default=None,
                    help="uniform training samples per model (default 30000; with --model its setting's size)")
    ap.add_argument("--model", default="deepcollide", choices=sorted(NAMED_SETTINGS),
                    help="with --certify: the learned prior's DeepCollide setting (default the paper's)")
    ap.add_argument("--thresholds", default="-0.5,0,0.5,1", help="DeepCollide thresholds for the safety knob")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--certify", default=None, metavar="S,S,...",
                    help="instead: certified single queries with these strategies (e.g. groundtruth,roadmap,repair,"
                         "lazyprm; dcplan.planning.certify), each from an empty memory, with break-even costs")
    ap.add_argument("--problems", type=int, default=None, help="use the first K test problems (default all)")
    ap.add_argument("--quick", action="store_true", help=f"a smoke run: {QUICK}, small models {QUICK_MODELS}")
    ap.add_argument("--out", type=Path, default=Path("results/planning_success"))
    args = ap.parse_args(argv)
    named, named_train = NAMED_SETTINGS[args.model]
    if args.model != "deepcollide" and not args.certify:
        ap.error("--model applies to --certify runs (the plain runs compare the paper setting and Fastron FK)")
    args.train = named_train if args.train is None else args.train
    if not 1 <= args.train <= MAX_TRAIN:
        ap.error(f"--train: expected a whole number in [1, {MAX_TRAIN}], got {args.train}")
    args.models = (dict(named), FASTRON)
    if args.quick:
        vars(args).update(QUICK)
        args.models = QUICK_MODELS
    import time as _time

    args.started = _time.perf_counter()
    if args.certify:
        return certified(args)
    presets = [p for p in args.presets.split(",") if p]
    thresholds = [float(t) for t in args.thresholds.split(",") if t]
    all_rows, knob_rows = [], []
    for name in [s for s in args.scenes.split(",") if s]:
        scene = load_scene(name)
        problems = _load(scene, name, args.problems)
        print(f"{name}: models (cached under .dcplan-cache/models) ...", flush=True)
        dc, _ = cached_model(scene, "deepcollide", args.train, args.seed, args.models[0], progress=True)
        fk, _ = cached_model(scene, "fastron", args.train, args.seed, args.models[1], progress=True)
        entries = [CheckerEntry("groundtruth", GroundTruth(scene)), CheckerEntry("deepcollide", dc),
                   CheckerEntry("fastron", fk)]
        out = args.out / name.replace("/", "_")
        rows = run_plan_benchmark(scene, problems, entries, presets, runs=args.runs, time=args.time,
                                  out_dir=out, seed=args.seed)
        for r in rows:
            r["scene"] = name
        all_rows += rows
        knob = [CheckerEntry(f"deepcollide@{t:g}", dc, t) for t in thresholds]
        krows = run_plan_benchmark(scene, problems, knob, ["RRTConnect"], runs=args.runs, time=args.time,
                                   out_dir=out / "safety_knob", seed=args.seed, repair=False)
        dc.threshold = 0.0
        for r in krows:
            r["scene"] = name
        knob_rows += krows

    groups = defaultdict(list)
    for r in all_rows:
        groups[(r["checker"], r["preset"])].append(r)
    summary = {f"{c}/{p}": _agg(rs) for (c, p), rs in groups.items()}
    kg = defaultdict(list)
    for r in knob_rows:
        kg[r["checker"]].append(r)
    knob = {c: _agg(rs) for c, rs in kg.items()}
    lines = [
        "# Planning with learned checkers vs ground truth",
        "",
        f"Scenes {args.scenes}; {args.problems or 10} test problems each (benchmarks/problems/*-test.json), {args.runs} run(s) per problem, "
        f"{args.time} s limit, stop at the first exact solution, then simplification; every found path verified "
        f"densely with ground truth (1/4 of the planning resolution) and repaired when invalid; a run that found "
        f"nothing, or whose checker called the start or goal in collision, falls back to planning the straight line "
        f"with ground truth (counted in its time and in 'after repair/fallback'). Models: DeepCollide "
        f"{args.models[0] or 'L=12, beta=1, sigma=1'} and Fastron FK {args.models[1]} (beta 100, the authors' example; "
        f"checker_cost.py uses beta 1), trained on {args.train} uniform samples"
        f"{' (--quick: a smoke run, tiny sizes)' if args.quick else ''}. "
        f"Machine: {platform.machine()} {platform.processor()}, {os.cpu_count()} cores. Medians over all runs of all "
        f"scenes. The benchmark took {_time.perf_counter() - args.started:.0f} s.",
        "",
        "| checker / preset | runs | found % | invalid-path % (no repair) | success % no repair | success % after repair/fallback "
        "| median plan s | median total s | total vs GT (same preset) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for key, s in summary.items():
        gt = summary.get(f"groundtruth/{key.split('/')[1]}")
        ratio = s["median_total_s"] / gt["median_total_s"] if gt and gt["median_total_s"] > 0 else math.nan
        lines.append(f"| {key} | {s['runs']} | {100 * s['found_rate']:.0f} | {100 * s['invalid_path_rate']:.0f} "
                     f"| {100 * s['success_no_repair']:.0f} | {100 * s['success_rate']:.0f} | {s['median_plan_s']:.3f} "
                     f"| {s['median_total_s']:.3f} | {ratio:.2f}x |")
    lines += ["", "## Safety knob (DeepCollide threshold, RRTConnect, no repair)", "",
              "| threshold | runs | found % | GT-invalid path % (of found) | GT-valid % (of all runs) | median plan s |",
              "|---|---:|---:|---:|---:|---:|"]
    for c, s in knob.items():
        lines.append(f"| {c.split('@')[1]} | {s['runs']} | {100 * s['found_rate']:.0f} | {100 * s['invalid_path_rate']:.0f} "
                     f"| {100 * s['success_no_repair']:.0f} | {s['median_plan_s']:.3f} |")
    targets = []
    for p in presets:
        g, d = summary.get(f"groundtruth/{p}"), summary.get(f"deepcollide/{p}")
        if g and d:
            targets.append(f"- {p}: DeepCollide success with repair {100 * d['success_rate']:.0f} % vs ground truth "
                           f"{100 * g['success_rate']:.0f} % ({'met' if d['success_rate'] >= g['success_rate'] else 'NOT met'}); "
                           f"median total {d['median_total_s']:.3f} s vs {g['median_total_s']:.3f} s = "
                           f"{d['median_total_s'] / g['median_total_s']:.2f}x (target <= 0.33: "
                           f"{'met' if d['median_total_s'] <= g['median_total_s'] / 3 else 'NOT met'})")
    lines += ["", "## Targets", "", *targets, ""]
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "summary.md", text)
    atomic_write_text(args.out / "summary.json", json.dumps({"summary": summary, "safety_knob": knob, "settings": {
        "scenes": args.scenes, "presets": presets, "time": args.time, "train": args.train, "problems": args.problems,
        "quick": args.quick, "models": {"deepcollide": args.models[0] or "paper", "fastron": args.models[1]}},
        "wall_s": _time.perf_counter() - args.started}, indent=1))
    print(text)
    return {"summary": summary, "safety_knob": knob}


def break_even_us(rows: list[dict], base: list[dict]) -> float:
    """Ground-truth cost per check (us) above which ``rows`` beat ``base`` in mean total time
    (:func:`dcplan.planbench.ratio_cost` at ratio 1, from the measured means; inf when never)."""
    from dcplan.planbench import gt_checks_total, ratio_cost

    a_x = float(np.mean([r["total_s"] - r["gt_s"] for r in rows]))
    a_g = float(np.mean([r["total_s"] - r["gt_s"] for r in base]))
    n_x = float(np.mean([gt_checks_total(r) for r in rows]))
    n_g = float(np.mean([gt_checks_total(r) for r in base]))
    return 1e6 * ratio_cost(a_x, n_x, a_g, n_g, 1.0)


def certified(args: argparse.Namespace) -> dict:
    """Certified single queries per strategy on each scene's test problems (RRTConnect)."""
    import time as _time

    from dcplan.planbench import gt_checks_total

    t0 = _time.perf_counter()
    strategies = [s for s in args.certify.split(",") if s]
    rows: list[dict] = []
    for name in [s for s in args.scenes.split(",") if s]:
        scene = load_scene(name)
        problems = _load(scene, name, args.problems)
        dc, _ = cached_model(scene, "deepcollide", args.train, args.seed, args.models[0], progress=True)
        gt = GroundTruth(scene)
        entries = [CheckerEntry(f"{'groundtruth' if s in ('groundtruth', 'lazyprm') else 'deepcollide'}+{s}",
                                gt if s in ("groundtruth", "lazyprm") else dc, None, s) for s in strategies]
        rs = run_plan_benchmark(scene, problems, entries, ["RRTConnect"], runs=args.runs, time=args.time,
                                out_dir=args.out / name.replace("/", "_"), seed=args.seed)
        for r in rs:
            r["scene"] = name
        rows += rs
    by = defaultdict(list)
    for r in rows:
        by[r["strategy"]].append(r)
    base = by.get("groundtruth", [])
    summary = {}
    for st, rs in by.items():
        ok = [r for r in rs if r["success"]]
        summary[st] = {
            "runs": len(rs), "success_rate": len(ok) / len(rs),
            "learned_share": float(np.mean([r["source"] == "learned" for r in ok])) if ok else math.nan,
            "median_total_s": float(np.median([r["total_s"] for r in rs])),
            "median_gt_checks": float(np.median([gt_checks_total(r) for r in rs])),
            "median_length_rad": float(np.median([r["length_rad"] for r in ok])) if ok else math.nan,
            "endpoint_refusals": sum(r["status"] == "start or goal invalid" for r in rs),
            "break_even_us": break_even_us(rs, base) if base and st != "groundtruth" else math.nan,
        }
    g = summary.get("groundtruth")
    lines = ["# Certified single queries: strategies vs ground-truth planning", "",
             f"Scenes {args.scenes}, {args.problems or 10} test problems each, {args.runs} run(s), RRTConnect, {args.time} s per query "
             f"(learned strategies: half, then a ground-truth fallback); each query from an empty roadmap. DeepCollide "
             f"{args.model} {args.models[0] or '(paper setting)'} on {args.train} uniform samples. Machine {platform.machine()} {platform.processor()}; "
             f"{_time.perf_counter() - t0:.0f} s.", "",
             "| strategy | runs | success % | learned % | median total s | vs GT | median GT checks | median length rad "
             "| endpoint refusals | break-even GT us/check |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for st, a in summary.items():
        ratio = a["median_total_s"] / g["median_total_s"] if g else math.nan
        lines.append(f"| {st} | {a['runs']} | {100 * a['success_rate']:.0f} | {100 * a['learned_share']:.0f} "
                     f"| {a['median_total_s']:.3f} | {ratio:.2f}x | {a['median_gt_checks']:.0f} | {a['median_length_rad']:.1f} "
                     f"| {a['endpoint_refusals']} | {a['break_even_us']:.0f} |")
    if base:
        c = 1e6 * sum(r["gt_s"] for r in base) / max(1, sum(gt_checks_total(r) for r in base))
        lines += ["", f"Measured ground-truth cost in this run: {c:.0f} us per check (ground-truth strategy)."]
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "certified.md", text)
    atomic_write_text(args.out / "certified.json", json.dumps({"summary": summary, "settings": {
        "scenes": args.scenes, "model": args.model, "model_settings": args.models[0], "train": args.train,
        "runs": args.runs, "time": args.time, "problems": args.problems, "quick": args.quick}}, indent=1))
    print(text)
    return {"summary": summary}


if __name__ == "__main__":
    main()
