"""What a collision check costs inside OMPL, per checker, and what it buys RRTConnect.

Measured in one run on one scene (default ``paper/pareto-0``, 3 arms, 21 DoF):

1. **single state**: microseconds per ``si.isValid(state)`` called through OMPL (Python ->
   SpaceInformation -> our StateValidityChecker -> checker), for ground truth (PyBullet) and the
   learned checkers (their lean one-state path, FK included);
2. **motion**: microseconds per interpolated state of ``si.checkMotion(s1, s2)`` through the
   batched motion validator, on random edges as long as RRTConnect's default range
   (0.2 x max extent, so ~40 states per edge at the presets' resolution); beside it the model's own
   batched cost per state on the same edge batches (``check(Q)`` called directly) and on batches of
   5,000 (the learned-checker benchmark's setting), and the validator's overhead over each;
   ground truth walks each edge in OMPL's bisection order and stops at the first collision;
3. **RRTConnect**: median solve time over ``--pairs`` start/goal pairs that are free under ground
   truth (and every checker) with a colliding straight line, per checker, with the ratio to ground
   truth. Two figures, side by side: **planning only** (solve() time; a learned checker's raw path
   is mostly invalid under ground truth, so this ratio is not a speed-up of getting a usable path)
   and **certified** (solve() + ground-truth verification at a quarter of the planning resolution +
   repair of the colliding stretches with ground truth, ``dcplan.planning.verify_and_repair``, the
   same for every checker, ground truth's own paths included; a query counts at the time limit when
   no certified path comes out);
4. **accuracy** of each learned checker on 5,000 uniform test samples.

Learned models come from ``--deepcollide/--fast-deepcollide/--fastron FILE`` or are trained on
``--train`` uniform samples and cached in ``$DCPLAN_CACHE/models`` (default ``.dcplan-cache``).
Inference runs on ``--threads`` torch threads (default 1: OMPL is single-threaded). Results go to
``OUT/checker_cost.json`` and ``OUT/checker_cost.md``. Timings are wall clock on a shared machine:
read them with the load average printed beside them.

    python benchmarks/checker_cost.py [--quick] -o results/checker_cost

``--quick`` is a smoke run (a minute at most; what CI runs): the demo scene, tiny sizes and small
models (``QUICK``, ``QUICK_MODELS``), one pass per measurement; its numbers say little. Settings
differ from ``planning_success.py`` on purpose and are printed: Fastron FK here has beta 1, there
beta 100 (the authors' example).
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

from dcplan.cache import TEST_SEED_OFFSET
from dcplan.dataset import sample_uniform
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth
from dcplan.metrics import confusion
from dcplan.models.deepcollide import FAST_SETTING
from dcplan.planning import DEFAULT_VERIFY_FACTOR, JointSpace, install, plan, random_query, verify_and_repair, verify_path
from dcplan.planning.checkers import DOUBLING, LEADING_SINGLES
from dcplan.scene import Scene, load_scene

#: Each cost measurement is repeated; the fastest pass is reported (as timeit does): on a shared
#: machine the slower passes measure the other processes.
REPEATS = 5

#: Staged motion checks measured beside the one-call check (the same answers): the edge's end
#: state first, then the rest; batches of 1, 2, 4, ... states; and 8 single states, then the rest
#: (the default of dcplan.planning.install). Invalid edges mostly stop early.
STAGED: tuple[tuple[int, ...] | str, ...] = ((1,), DOUBLING, LEADING_SINGLES)

PAPER = {"L": 12, "sigma": 1.0, "beta": 1.0, "width": 256}
FAST = {"sigma": 1.0, "beta": 1.0, **FAST_SETTING}  # L 8 / W 64: 83.6 % on pareto-0 (L 12 / W 64: 82.9 %)
#: Fastron FK: the authors' gamma and support budget; beta 1 (their example's beta 100 calls most of
#: a 70 %-occupied scene a collision, which leaves few start/goal pairs free under it).
FASTRON = {"gamma": 10.0, "beta": 1.0, "max_support_points": 3000, "max_updates": 5000}
#: ``--quick``: the smoke run's sizes and its models (paper, fast, Fastron FK) instead of the above.
QUICK = {"scene": "demo", "pairs": 2, "time": 3.0, "edges": 20, "states": 200, "train": 1500}
QUICK_MODELS = ({"L": 4, "width": 32, "epochs": 6, "patience": 0}, {"L": 4, "width": 16, "epochs": 6, "patience": 0},
                {"gamma": 10.0, "beta": 1.0, "max_support_points": 300, "max_updates": 600})


def model_for(kind: str, settings: dict[str, Any], scene: Scene, path: str | None, n_train: int,
              seed: int, log: Any) -> Any:
    """A trained model: loaded from ``path``, else from the cache (trained and cached on a miss)."""
    from dcplan.cache import cached_model, model_path
    from dcplan.models import load_model

    if path:
        return load_model(path, scene)
    where = model_path(scene, kind, n_train, seed, settings)
    if not where.exists():
        log(f"  training {kind} {settings} on {n_train} uniform samples ...")
    t0 = time.perf_counter()
    model, trained = cached_model(scene, kind, n_train, seed, settings)
    log(f"  {kind} {settings}: {'trained in %.1f s' % (time.perf_counter() - t0) if trained else 'cached'} ({where})")
    return model


def single_state_us(scene: Scene, checker: Any, n: int, seed: int) -> float:
    """Microseconds per si.isValid(state) through OMPL, over ``n`` distinct uniform states.

    Distinct states, as a planner's samples are: a checker with tables (the tabulated
    DeepCollide) pays its cache misses here, as it does in a planner.
    """
    js = JointSpace(scene)
    install(js, checker)
    q = np.random.default_rng(seed).uniform(scene.lower, scene.upper, (n, scene.dof))
    states = [js.state(row) for row in q]
    for s in states[:10]:  # warm up
        js.si.isValid(s)
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for s in states:
            js.si.isValid(s)
        best = min(best, (time.perf_counter() - t0) / len(states) * 1e6)
    return best


def random_edges(scene: Scene, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` edges from uniform states, 0.2 x max extent long (RRTConnect's default range), clipped."""
    js = JointSpace(scene)
    length = 0.2 * js.space.getMaximumExtent()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.uniform(scene.lower, scene.upper)
        d = rng.normal(size=scene.dof)
        b = np.clip(a + d / np.linalg.norm(d) * length, scene.lower, scene.upper)
        out.append((a, b))
    return out


def motion_us(scene: Scene, checker: Any, edges: list[tuple[np.ndarray, np.ndarray]],
              stages: tuple[int, ...] = ()) -> dict[str, float]:
    """Microseconds per interpolated state through the batched validator, and the direct cost."""
    js = JointSpace(scene)
    inst = install(js, checker, stages=stages)
    pairs = [(js.state(a), js.state(b)) for a, b in edges]
    for s1, s2 in pairs[:3]:
        js.si.checkMotion(s1, s2)
    elapsed = float("inf")
    for _ in range(REPEATS):
        inst.counts.motion_states = 0
        t0 = time.perf_counter()
        for s1, s2 in pairs:
            js.si.checkMotion(s1, s2)
        elapsed = min(elapsed, time.perf_counter() - t0)
    states = inst.counts.motion_states
    out = {"us_per_state": elapsed / states * 1e6, "states_per_edge": states / len(pairs),
           "edges": len(pairs), "us_per_motion": elapsed / len(pairs) * 1e6,
           "invalid_fraction": inst.counts.invalid_motions / inst.counts.motions}
    if not inst.motion.sequential and not stages:
        batches = [inst.motion.edge_states(s1, s2) for s1, s2 in pairs]
        checker.check(batches[0])
        direct = big_s = float("inf")
        big = np.resize(np.concatenate(batches), (5000, scene.dof))
        checker.check(big)
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            for q in batches:
                checker.check(q)
            direct = min(direct, time.perf_counter() - t0)
            t0 = time.perf_counter()
            checker.check(big)
            big_s = min(big_s, time.perf_counter() - t0)
        n = sum(len(q) for q in batches)
        out["direct_same_batches_us_per_state"] = direct / n * 1e6
        out["direct_batch5000_us_per_state"] = big_s / 5000 * 1e6
        out["overhead_vs_same_batches"] = out["us_per_state"] / out["direct_same_batches_us_per_state"] - 1
        out["overhead_vs_batch5000"] = out["us_per_state"] / out["direct_batch5000_us_per_state"] - 1
    return out


class NullChecker:
    """Says every state is free, at no cost: what remains is the bridge's own overhead."""

    def check(self, q: np.ndarray) -> np.ndarray:
        return np.zeros(len(q), dtype=bool)

    def collides_one(self, q: np.ndarray) -> bool:
        return False


def bridge_overhead(scene: Scene, edges: list[tuple[np.ndarray, np.ndarray]], seed: int) -> dict[str, float]:
    """Microseconds the bridge itself adds: per isValid, per checkMotion and per interpolated state."""
    null = NullChecker()
    single = single_state_us(scene, null, 2000, seed)
    m = motion_us(scene, null, edges)
    return {"single_state_us": single, "us_per_motion": m["us_per_state"] * m["states_per_edge"],
            "us_per_interpolated_state": m["us_per_state"], "states_per_edge": m["states_per_edge"]}


def accuracy(model: Any, test_q: np.ndarray, test_y: np.ndarray) -> dict[str, float]:
    c = confusion(model.check(test_q), test_y)
    return {"accuracy": c.accuracy, "tpr": c.tpr, "tnr": c.tnr}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper/pareto-0", help="scene (default paper/pareto-0)")
    ap.add_argument("--pairs", type=int, default=20, help="RRTConnect start/goal pairs (default 20)")
    ap.add_argument("--time", type=float, default=30.0, help="RRTConnect time limit per query, s (default 30)")
    ap.add_argument("--edges", type=int, default=200, help="edges for the motion measurement (default 200)")
    ap.add_argument("--states", type=int, default=2000, help="states for the single-state measurement")
    ap.add_argument("--train", type=int, default=30000, help="uniform training samples for models trained here")
    ap.add_argument("--deepcollide", default=None, help="DeepCollide model file (paper setting); else trained")
    ap.add_argument("--fast-deepcollide", default=None, help="DeepCollide model file (fast setting); else trained")
    ap.add_argument("--fastron", default=None, help="Fastron FK model file; else trained")
    ap.add_argument("--no-fastron", action="store_true", help="leave Fastron FK out")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for inference (default 1)")
    ap.add_argument("--seed", type=int, default=0, help="seed of samples, edges and queries")
    ap.add_argument("--quick", action="store_true", help=f"a smoke run: {QUICK}, small models, one pass per timing")
    ap.add_argument("-o", "--output", type=Path, default=Path("results/checker_cost"), help="output folder")
    args = ap.parse_args(argv)
    global REPEATS
    models = (PAPER, FAST, FASTRON)
    if args.quick:
        vars(args).update(QUICK)
        models, REPEATS = QUICK_MODELS, 1
    started = time.perf_counter()

    def log(msg: str) -> None:
        print(msg, flush=True)

    scene = load_scene(args.scene)
    gt = GroundTruth(scene)
    log(f"scene {scene.name} ({scene.dof} DoF), load average {os.getloadavg()}")
    checkers: dict[str, Any] = {"groundtruth": gt}
    log("models:")
    checkers["deepcollide"] = model_for("deepcollide", models[0], scene, args.deepcollide, args.train, args.seed, log)
    checkers["deepcollide-fast"] = model_for("deepcollide", models[1], scene, args.fast_deepcollide, args.train, args.seed, log)
    if not args.no_fastron:
        checkers["fastron"] = model_for("fastron", models[2], scene, args.fastron, args.train, args.seed, log)
    import torch

    torch.set_num_threads(args.threads)
    for c in checkers.values():  # a model's own setting (default: all cores) would override it
        if hasattr(getattr(c, "hp", None), "threads"):
            c.hp.threads = args.threads
    test = sample_uniform(scene, 500 if args.quick else 5000, seed=args.seed + TEST_SEED_OFFSET)
    rows: dict[str, dict[str, Any]] = {}
    for name, c in checkers.items():
        row: dict[str, Any] = {"checker": name}
        if name != "groundtruth":
            row.update(accuracy(c, test.q, test.collides))
            row["settings"] = getattr(c, "hyperparameters", {})
        n = args.states if name != "groundtruth" else min(args.states, 500)
        row["single_state_us"] = single_state_us(scene, c, n, args.seed)
        row["motion"] = motion_us(scene, c, random_edges(scene, args.edges if name != "groundtruth" else min(args.edges, 60), args.seed))
        rows[name] = row
        log(f"  {name}: single {row['single_state_us']:.1f} us, motion {row['motion']['us_per_state']:.2f} us/state, "
            f"{row['motion']['us_per_motion']:.0f} us/motion")
        for stages in STAGED if name != "groundtruth" else ():
            staged = {k: v for k, v in row.items() if k != "motion"}
            label = stages if isinstance(stages, str) else (
                f"{len(stages)} singles" if len(stages) > 1 and set(stages) == {1} else "staged" + str(stages))
            staged["checker"] = f"{name} {label}"
            staged["stages"] = stages
            staged["motion"] = motion_us(scene, c, random_edges(scene, args.edges, args.seed), stages)
            rows[staged["checker"]] = staged
            log(f"  {staged['checker']}: motion {staged['motion']['us_per_state']:.2f} us/state, "
                f"{staged['motion']['us_per_motion']:.0f} us/motion")

    bridge = bridge_overhead(scene, random_edges(scene, args.edges, args.seed), args.seed)
    log(f"  bridge alone (a checker that costs nothing): {bridge['single_state_us']:.2f} us per isValid, "
        f"{bridge['us_per_motion']:.1f} us per checkMotion")
    log(f"RRTConnect on {args.pairs} pairs (limit {args.time} s each):")
    rng = np.random.default_rng(args.seed)
    learned = [c for k, c in checkers.items() if k != "groundtruth"]
    pairs = [random_query(scene, rng, gt, *learned) for _ in range(args.pairs)]
    for name, row in rows.items():
        c = checkers[name.split(" ")[0]]
        stages = row.get("stages", ())
        times, certified_times, solved, valid, certified = [], [], 0, 0, 0
        for i, (a, b) in enumerate(pairs):
            r = plan(scene, c, a, b, time=args.time, seed=args.seed + i, simplify=False, interpolate=False,
                     name=name, stages=stages)
            times.append(r.planning_seconds if r.exact else args.time)
            solved += r.exact
            if r.exact:
                valid += verify_path(r.waypoints, gt, r.resolution).valid
                t0 = time.perf_counter()
                chk = verify_and_repair(scene, r.waypoints, gt, r.resolution * DEFAULT_VERIFY_FACTOR,
                                        time=args.time, seed=args.seed + i)
                certified += chk.valid
                certified_times.append(r.planning_seconds + time.perf_counter() - t0 if chk.valid else args.time)
            else:
                certified_times.append(args.time)
        rows[name]["rrtconnect"] = {
            "median_s": statistics.median(times), "mean_s": statistics.fmean(times), "solved": solved,
            "pairs": len(pairs), "valid_under_ground_truth": valid, "times_s": times,
            "certified_median_s": statistics.median(certified_times), "certified": certified,
            "certified_times_s": certified_times,
        }
        log(f"  {name}: planning only median {statistics.median(times):.3f} s, solved {solved}/{len(pairs)}, "
            f"ground-truth valid {valid}; certified (plan + verify + repair) median "
            f"{statistics.median(certified_times):.3f} s, {certified} certified")
    g = rows["groundtruth"]
    for row in rows.values():
        row["single_state_ratio_to_gt"] = g["single_state_us"] / row["single_state_us"]
        row["motion_ratio_to_gt"] = g["motion"]["us_per_state"] / row["motion"]["us_per_state"]
        row["rrtconnect_speedup_vs_gt"] = g["rrtconnect"]["median_s"] / row["rrtconnect"]["median_s"]  # planning only
        row["certified_speedup_vs_gt"] = g["rrtconnect"]["certified_median_s"] / row["rrtconnect"]["certified_median_s"]

    meta = {
        "scene": scene.name, "fingerprint": scene.fingerprint, "dof": scene.dof, "pairs": args.pairs,
        "time_limit_s": args.time, "edges": args.edges, "train_samples": args.train, "quick": args.quick,
        "models": {"deepcollide": models[0], "deepcollide-fast": models[1], "fastron": models[2]},
        "torch_threads": args.threads, "load_average_end": os.getloadavg(), "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0], "platform": platform.platform(),
        "resolution_rad": JointSpace(scene).resolution, "bridge_overhead": bridge,
        "notes": f"per-state costs: fastest of {REPEATS} passes; single state: si.isValid through OMPL, FK included; motion: si.checkMotion through the "
                 "batched validator per interpolated state (ground truth: bisection order, early exit); "
                 "RRTConnect planning only: solve() time (no simplification), unsolved counted at the limit, "
                 "raw paths (the GT-valid column says how many are valid under ground truth); RRTConnect certified: "
                 "solve() + ground-truth verification at 1/4 of the planning resolution + repair of colliding "
                 "stretches with ground truth, for every checker; no certified path counted at the limit",
    }
    meta["wall_s"] = time.perf_counter() - started
    args.output.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.output / "checker_cost.json", json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    md = markdown(meta, rows)
    atomic_write_text(args.output / "checker_cost.md", md)
    print(md)
    return 0


def markdown(meta: dict[str, Any], rows: dict[str, dict[str, Any]]) -> str:
    lines = [
        f"# Checker cost in OMPL: {meta['scene']} ({meta['dof']} DoF)",
        "",
        (
            f"Motion resolution {meta['resolution_rad']:.4f} rad; torch threads {meta['torch_threads']}; "
            f"load average at the end {tuple(round(x, 1) for x in meta['load_average_end'])} "
            f"on {meta['cpu_count']} cores. Models: {meta['models']} "
            f"(Fastron FK beta 1 here; planning_success.py uses the authors' beta 100)"
            f"{'; --quick: a smoke run, tiny sizes' if meta['quick'] else ''}. The benchmark took {meta['wall_s']:.0f} s."
        ),
        "",
        (
            "| checker | accuracy | TPR | TNR | single state (us, via OMPL) | motion (us / checkMotion) "
            "| motion (us / interpolated state) "
            "| model alone, same batches (us/state) | model alone, batch 5000 (us/state) | validator overhead "
            f"| RRTConnect median, planning only (s, {meta['pairs']} pairs) | solved | GT-valid (raw path) "
            "| speed-up vs GT, planning only | RRTConnect median, certified (s) | certified | speed-up vs GT, certified |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        m = r["motion"]
        acc = (f"{100 * r['accuracy']:.1f} %", f"{100 * r['tpr']:.1f} %", f"{100 * r['tnr']:.1f} %") if "accuracy" in r else ("exact",) * 3
        same = f"{m['direct_same_batches_us_per_state']:.2f}" if "direct_same_batches_us_per_state" in m else "-"
        big = f"{m['direct_batch5000_us_per_state']:.2f}" if "direct_batch5000_us_per_state" in m else "-"
        ov = (f"{100 * m['overhead_vs_same_batches']:+.0f} % (vs 5000: {100 * m['overhead_vs_batch5000']:+.0f} %)"
              if "overhead_vs_same_batches" in m else "-")
        rc = r["rrtconnect"]
        lines.append(
            f"| {name} | {acc[0]} | {acc[1]} | {acc[2]} | {r['single_state_us']:.1f} | {m['us_per_motion']:.0f} "
            f"({100 * m['invalid_fraction']:.0f} % invalid) | {m['us_per_state']:.2f} "
            f"({m['states_per_edge']:.0f} states/edge) | {same} | {big} | {ov} | {rc['median_s']:.3f} | "
            f"{rc['solved']}/{rc['pairs']} | {rc['valid_under_ground_truth']}/{rc['solved']} | "
            f"{r['rrtconnect_speedup_vs_gt']:.1f}x | {rc['certified_median_s']:.3f} | {rc['certified']}/{rc['pairs']} | "
            f"{r['certified_speedup_vs_gt']:.1f}x |"
        )
    b = meta["bridge_overhead"]
    lines += [
        "",
        (
            f"Bridge alone (a checker that answers 'free' at no cost): {b['single_state_us']:.2f} us per "
            f"isValid, {b['us_per_motion']:.1f} us per checkMotion of {b['states_per_edge']:.0f} states "
            f"({b['us_per_interpolated_state']:.2f} us per interpolated state)."
        ),
        "",
        meta["notes"] + ".",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
