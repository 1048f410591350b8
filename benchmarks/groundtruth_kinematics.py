"""Benchmark: ground truth (one process, pool) and forward kinematics (batched numpy, PyBullet loop).

Measures, on one scene (default ``paper/pareto-0``), microseconds per configuration for:
- ground truth in one process (``GroundTruth.check``, contact-point query, paper pair rules);
- ground truth on a warm process pool (``LabelPool.label``, K = all cores by default), and on a
  cold one (``label(..., workers=K)``, which includes starting the K processes);
- our batched FK features (Kinematics.features, from the URDF: compiled for the iiwa) at batch 4096;
- FK by looping PyBullet (resetJointState + getLinkStates with computeForwardKinematics),
and the ratios between them. Each timing is the median of ``--repeats`` runs. Writes JSON and a
Markdown table to ``--out`` (default ``results/groundtruth_kinematics``) and prints the table.

Targets: batched FK >= 50x faster than the PyBullet loop; pool within 1.3x of
(single-process time / cores).

    python benchmarks/groundtruth_kinematics.py [--scene paper/pareto-0] [--n-gt 4000]
        [--workers K] [--batch 4096] [--repeats 5] [--quick] [--out results/groundtruth_kinematics]

``--quick`` is a smoke run (seconds; what CI runs): the demo scene, tiny sizes (``QUICK``); its
ratios say little, the full run measures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pybullet as p

from dcplan.dataset import uniform_samples
from dcplan.files import atomic_write_text
from dcplan.groundtruth import GroundTruth, LabelPool, default_workers, label
from dcplan.kinematics import Kinematics
from dcplan.scene import load_scene
from dcplan.world import World


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def pybullet_fk_loop(world: World, q: np.ndarray) -> np.ndarray:
    out = np.empty((len(q), len(world.arms) * world.n_links * 3))
    links = list(range(world.n_links))
    for n, row in enumerate(q):
        world.set_configuration(row)
        feats = []
        for body in world.arms:
            for st in p.getLinkStates(body, links, computeForwardKinematics=True, physicsClientId=world.client):
                feats.extend(st[0])
        out[n] = feats
    return out


#: ``--quick``: the settings of the smoke run.
QUICK = {"scene": "demo", "n_gt": 200, "n_loop": 100, "batch": 512, "workers": 2, "repeats": 1}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper/pareto-0", help="scene name or file")
    ap.add_argument("--n-gt", type=int, default=4000, help="configurations per ground-truth timing")
    ap.add_argument("--n-loop", type=int, default=1000, help="configurations for the PyBullet FK loop")
    ap.add_argument("--batch", type=int, default=4096, help="batch size of our batched FK")
    ap.add_argument("--workers", type=int, default=None, help="pool processes (default: all cores)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per timing; the median is reported")
    ap.add_argument("--quick", action="store_true", help=f"a smoke run in seconds: {QUICK}")
    ap.add_argument("--out", type=Path, default=Path("results/groundtruth_kinematics"), help="output folder")
    args = ap.parse_args(argv)
    if args.quick:
        vars(args).update(QUICK)
    started = time.perf_counter()

    scene = load_scene(args.scene)
    workers = args.workers or default_workers()
    q_gt = uniform_samples(scene, args.n_gt, 0)
    q_fk = uniform_samples(scene, args.batch, 1)

    gt = GroundTruth(scene)
    gt.check(q_gt[:50])  # build the world outside the timing
    t_single = median_time(lambda: gt.check(q_gt), args.repeats) / args.n_gt
    t_cold = median_time(lambda: label(scene, q_gt, workers=workers), args.repeats) / args.n_gt
    with LabelPool(scene, workers) as pool:
        pool.label(q_gt[: workers * 64], chunk=64)  # let every worker build its world
        t_pool = median_time(lambda: pool.label(q_gt), args.repeats) / args.n_gt

    kin = Kinematics(scene)
    kin.features(q_fk)
    t_fk = median_time(lambda: kin.features(q_fk), max(args.repeats, 7)) / args.batch
    world = World.build(scene)
    t_loop = median_time(lambda: pybullet_fk_loop(world, q_fk[: args.n_loop]), args.repeats) / args.n_loop
    err = float(np.abs(pybullet_fk_loop(world, q_fk[:200]) - kin.features(q_fk[:200])).max())
    world.close()
    gt.close()

    us = 1e6
    result = {
        "scene": scene.name,
        "dof": scene.dof,
        "obstacles": len(scene.obstacles),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "settings": {"n_gt": args.n_gt, "workers": workers, "fk_batch": args.batch, "n_loop": args.n_loop,
                     "repeats": args.repeats, "statistic": "median", "quick": args.quick},
        "groundtruth_single_us": t_single * us,
        "groundtruth_pool_us": t_pool * us,
        "groundtruth_pool_cold_us": t_cold * us,
        "pool_vs_ideal": t_pool / (t_single / workers),
        "fk_batched_us": t_fk * us,
        "fk_pybullet_loop_us": t_loop * us,
        "fk_speedup": t_loop / t_fk,
        "fk_max_error_m": err,
        "targets": {"fk_speedup_min": 50.0, "pool_vs_ideal_max": 1.3},
    }
    result["targets_met"] = {
        "fk_speedup": result["fk_speedup"] >= 50.0,
        "pool_vs_ideal": result["pool_vs_ideal"] <= 1.3,
    }
    result["wall_s"] = time.perf_counter() - started
    table = "\n".join([
        f"# Ground truth and FK on {scene.name} ({scene.dof} DoF, {len(scene.obstacles)} obstacles)",
        "",
        f"Machine: {result['machine']}. Medians of {args.repeats} runs"
        f"{' (--quick: a smoke run, tiny sizes)' if args.quick else ''}; the benchmark took {result['wall_s']:.1f} s.",
        "",
        "| what | us / configuration | settings |",
        "|---|---:|---|",
        f"| ground truth, one process | {t_single * us:.1f} | {args.n_gt} configs, contact query |",
        f"| ground truth, pool (warm) | {t_pool * us:.1f} | {workers} workers, pool already started |",
        f"| ground truth, pool (cold) | {t_cold * us:.1f} | {workers} workers, incl. pool start-up |",
        f"| FK batched (Kinematics.features, URDF) | {t_fk * us:.2f} | batch {args.batch}, features (N, {kin.n_features}) |",
        f"| FK looping PyBullet | {t_loop * us:.1f} | {args.n_loop} configs, resetJointState + getLinkStates |",
        "",
        f"- FK speedup (loop / batched): **{result['fk_speedup']:.0f}x** (target >= 50x); max |error| {err:.1e} m",
        f"- warm pool / (single / {workers} workers): **{result['pool_vs_ideal']:.2f}** (target <= 1.3); "
        f"cold: {t_cold / (t_single / workers):.2f}",
        f"- ground truth single / pool: {t_single / t_pool:.2f}x",
    ])
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "result.json", json.dumps(result, indent=2))
    atomic_write_text(args.out / "result.md", table + "\n")
    print(table)
    print(f"\nwrote {args.out}/result.json and result.md")
    return result


if __name__ == "__main__":
    main()
