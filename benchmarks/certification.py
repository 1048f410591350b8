"""Exact path certification against discrete verification, on ground-truth RRTConnect paths.

For each scene, RRTConnect plans with ground truth (PyBullet) on the first ``--problems`` queries of
the shipped test problems (``benchmarks/problems/<scene>-test.json``), at the preset's planning
resolution. Every path found is then checked by:

- ``exact``: :func:`dcplan.planning.exact.certify_path` (clearances + motion bound, conservative
  advancement; verdict certified / colliding / uncertifiable);
- ``discrete 1/4`` and ``discrete 1/16``: :func:`dcplan.planning.verify.verify_path` at 1/4 and 1/16
  of the planning resolution (1/4 is today's default verification);
- the reference, ``discrete 1/64``: an independent check at 1/64 of the planning resolution.

Reported per method: ground-truth states checked and seconds per path (medians; each path's time
is the fastest of ``--repeats`` passes, all methods on the same path timed back to back in one
process, so read the ratios, not the absolute times: the machine is shared), how many paths it
calls valid, and how many of those the 1/64 reference rejects. The cost ratio exact / discrete 1/4
is the median over paths of the per-path ratio. Outputs: ``OUT/certification.json`` and
``OUT/certification.md``.

    python benchmarks/certification.py --out results/certification
    python benchmarks/certification.py --quick --out /tmp/cert   # seconds: 1 scene, 2 problems
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.planning import plan, set_ompl_log_level
from dcplan.planning.exact import DEFAULT_TOLERANCE, certify_path
from dcplan.planning.verify import planning_resolution, verify_path
from dcplan.problems import load_problems
from dcplan.scene import load_scene

PROBLEMS = Path(__file__).resolve().parent / "problems"
SEGMENT_FRACTION = 0.005  # the RRTConnect preset's longest_valid_segment_fraction
METHODS = ("exact", "discrete 1/4", "discrete 1/16")


def _timed(fn: Any, repeats: int) -> tuple[Any, float]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def run_scene(name: str, problems: int, plan_time: float, repeats: int, tolerance: float, seed: int,
              log: Any = print) -> list[dict[str, Any]]:
    """One row per planned path of scene ``name``."""
    scene = load_scene(name)
    short = name.split("/")[-1]
    ps = load_problems(PROBLEMS / f"{short}-test.json", scene)
    res = planning_resolution(scene, SEGMENT_FRACTION)
    gt = GroundTruth(scene)
    certify_path(np.stack([ps.starts[0], ps.goals[0]]), gt)  # warm-up: numba kernels load, world builds
    rows = []
    for i, (start, goal) in enumerate(list(zip(ps.starts, ps.goals))[:problems]):
        t0 = time.perf_counter()
        r = plan(scene, gt, start, goal, time=plan_time, seed=seed + i, segment_fraction=SEGMENT_FRACTION)
        planned = time.perf_counter() - t0
        if not r.exact:
            log(f"  {name} problem {i}: no path in {plan_time:g} s")
            continue
        w = r.waypoints
        row: dict[str, Any] = {"scene": name, "problem": i, "waypoints": len(w), "plan_seconds": planned,
                               "path_length_rad": float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())}
        n0 = gt.n_checked
        cert, sec = _timed(lambda: certify_path(w, gt, tolerance=tolerance), repeats)
        row["exact"] = {"valid": cert.valid, "verdict": cert.verdict, "states": cert.states_checked, "seconds": sec,
                        "min_clearance_m": cert.min_clearance if np.isfinite(cert.min_clearance) else None,
                        "colliding_segments": cert.colliding_segments_,
                        "uncertifiable_segments": cert.uncertifiable_segments}
        for label, factor in (("discrete 1/4", 4), ("discrete 1/16", 16)):
            v, sec = _timed(lambda f=factor: verify_path(w, gt, res / f), repeats)
            row[label] = {"valid": v.valid, "verdict": "valid" if v.valid else "colliding",
                          "states": v.states_checked, "seconds": sec}
        ref = verify_path(w, gt, res / 64)
        row["reference 1/64"] = {"valid": ref.valid, "states": ref.states_checked,
                                 "colliding_segments": ref.colliding_segments}
        row["ground_truth_checks"] = gt.n_checked - n0
        rows.append(row)
        e, d = row["exact"], row["discrete 1/4"]
        log(f"  {name} problem {i}: {len(w)} waypoints; exact {e['verdict']} {e['states']} states {e['seconds']:.3f} s;"
            f" 1/4 {d['valid']} {d['states']} states {d['seconds']:.3f} s; 1/64 {ref.valid}")
    gt.close()
    return rows


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per method: paths called valid, of those rejected at 1/64, median states and seconds."""
    out: dict[str, Any] = {"paths": len(rows), "reference_rejects": sum(not r["reference 1/64"]["valid"] for r in rows)}
    for m in METHODS:
        valid = [r for r in rows if r[m]["valid"]]
        out[m] = {
            "valid": len(valid),
            "valid_but_rejected_at_1_64": sum(not r["reference 1/64"]["valid"] for r in valid),
            "median_states": statistics.median([r[m]["states"] for r in rows]) if rows else None,
            "median_seconds": statistics.median([r[m]["seconds"] for r in rows]) if rows else None,
        }
    verdicts: dict[str, int] = {}
    for r in rows:
        verdicts[r["exact"]["verdict"]] = verdicts.get(r["exact"]["verdict"], 0) + 1
    out["exact"]["verdicts"] = verdicts
    ratios = [r["exact"]["seconds"] / r["discrete 1/4"]["seconds"] for r in rows if r["discrete 1/4"]["seconds"] > 0]
    states = [r["exact"]["states"] / r["discrete 1/4"]["states"] for r in rows]
    out["median_cost_ratio_exact_vs_1_4"] = statistics.median(ratios) if ratios else None
    out["median_states_ratio_exact_vs_1_4"] = statistics.median(states) if states else None
    return out


def markdown(meta: dict[str, Any], summary: dict[str, Any], per_scene: dict[str, dict[str, Any]]) -> str:
    lines = [
        "# Exact certification vs discrete verification",
        "",
        f"Ground-truth RRTConnect paths on {', '.join(meta['scenes'])} (the first {meta['problems']} test problems "
        f"of each, at most; {summary['paths']} paths found), "
        f"{meta['plan_time']:g} s per plan; exact tolerance {meta['tolerance_m']:g} m; each time the fastest of "
        f"{meta['repeats']} passes; load average {tuple(round(x, 1) for x in meta['load_average_end'])} on "
        f"{meta['cpu_count']} cores; {meta['seconds']:.0f} s in all. Command: `{meta['command']}`.",
        "",
        "| scene | method | paths valid | valid but rejected at 1/64 | median states | median seconds |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for scene, s in [*per_scene.items(), ("all", summary)]:
        for m in METHODS:
            x = s[m]
            sec = "-" if x["median_seconds"] is None else f"{x['median_seconds']:.4f}"
            lines.append(f"| {scene} | {m} | {x['valid']}/{s['paths']} | {x['valid_but_rejected_at_1_64']} | "
                         f"{x['median_states']} | {sec} |")
    ratio = summary["median_cost_ratio_exact_vs_1_4"]
    sratio = summary["median_states_ratio_exact_vs_1_4"]
    lines += [
        "",
        f"Exact verdicts: {summary['exact']['verdicts']}. Paths the 1/64 reference rejects: "
        f"{summary['reference_rejects']}/{summary['paths']}.",
        f"Median per-path cost ratio exact / discrete 1/4: seconds "
        f"{'-' if ratio is None else f'{ratio:.2f}'}x, states {'-' if sratio is None else f'{sratio:.2f}'}x "
        "(target: seconds <= 2x).",
    ]
    for scene, x in per_scene.items():
        r, sr = x["median_cost_ratio_exact_vs_1_4"], x["median_states_ratio_exact_vs_1_4"]
        if r is not None:
            lines.append(f"- {scene}: seconds {r:.2f}x, states {sr:.2f}x")
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="paper/pareto-0,paper/dof-2arms-0",
                    help="comma-separated scenes with shipped test problems (default paper/pareto-0,paper/dof-2arms-0)")
    ap.add_argument("--problems", type=int, default=20, help="test problems per scene (default 20)")
    ap.add_argument("--time", type=float, default=10.0, help="RRTConnect time limit per problem, s (default 10)")
    ap.add_argument("--repeats", type=int, default=3, help="timing passes per method and path; fastest kept (default 3)")
    ap.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE, help="exact grazing tolerance, m")
    ap.add_argument("--seed", type=int, default=0, help="planner seed of the first problem (default 0)")
    ap.add_argument("--quick", action="store_true", help="seconds: paper/dof-2arms-0, 2 problems, 1 pass")
    ap.add_argument("--out", type=Path, default=Path("results/certification"), help="output folder")
    args = ap.parse_args(argv)
    if args.quick:
        args.scenes, args.problems, args.repeats, args.time = "paper/dof-2arms-0", 2, 1, 5.0
    set_ompl_log_level("error")
    t0 = time.perf_counter()
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    rows: list[dict[str, Any]] = []
    per_scene = {}
    for name in scenes:
        print(f"{name}: planning {args.problems} problems with ground truth, then checking each path", flush=True)
        scene_rows = run_scene(name, args.problems, args.time, args.repeats, args.tolerance, args.seed)
        per_scene[name] = summarize(scene_rows)
        rows += scene_rows
    summary = summarize(rows)
    meta = {
        "scenes": scenes, "problems": args.problems, "plan_time": args.time, "repeats": args.repeats,
        "tolerance_m": args.tolerance, "seed": args.seed, "quick": args.quick,
        "segment_fraction": SEGMENT_FRACTION, "seconds": time.perf_counter() - t0,
        "load_average_end": os.getloadavg(), "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0], "platform": platform.platform(),
        "command": "python benchmarks/certification.py " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    result = {"meta": meta, "summary": summary, "per_scene": per_scene, "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "certification.json", json.dumps(result, indent=1) + "\n")
    md = markdown(meta, summary, per_scene)
    atomic_write_text(args.out / "certification.md", md)
    print(md)
    return result


if __name__ == "__main__":
    main()
