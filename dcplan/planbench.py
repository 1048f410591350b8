"""The planning benchmark: every checker x preset x problem x run, verified against ground truth.

For each run it records whether the planner found an exact path, whether that path is collision-
free under dense ground-truth verification, whether repair made it so, the planning / verification
/ repair seconds (with repair on, a run whose planner found nothing, or whose checker called the
start or goal in collision, falls back to repairing the straight line start -> goal: planning it
with ground truth; its success then counts as "after repair"), the path length, the checker's state and motion counts and the ground-truth
checks spent. Outputs, in the folder given:

- ``runs.csv``: one row per run; ``paths.jsonl``: the final path of every run with its verdict;
- ``ompl/<checker>.log``: an OMPL benchmark log per checker, planners named ``checker/preset``,
  which OMPL's ``ompl_benchmark_statistics`` turns into the SQLite database Planner Arena reads;
- ``summary.md`` / ``summary.json``: success rate, median times, invalid-path rate per checker and
  preset; ``success.png`` / ``times.png``: success bars and total-time box plots.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
import socket
import time as _time
from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CollidingEndpointError, PlanningError
from .files import atomic_write_text
from .groundtruth import GroundTruth
from .planning.space import check_seconds, path_length
from .problems import ProblemSet
from .scene import Scene

FIELDS = [
    "checker", "strategy", "preset", "problem", "run", "seed", "threshold", "status", "found", "gt_valid",
    "repaired", "success", "source", "plan_s", "verify_s", "repair_s", "total_s", "gt_s", "length_rad",
    "states", "motions", "motion_states", "gt_checks_verify", "gt_checks_repair", "gt_checks_plan",
    "gt_checks_loop", "gt_checks_fallback", "rounds", "waypoints", "max_false_free", "trust_endpoints_rad",
    "trusted_states",
]
STATUSES = ["exact solution", "approximate solution", "timeout", "start or goal invalid", "crash"]


@dataclass
class CheckerEntry:
    """A checker under test: ``name`` for reports, the object, and (learned) its threshold."""

    name: str
    checker: Any
    threshold: float | None = None
    strategy: str | None = None  # a certify strategy (dcplan.planning.certify), or plan + verify + repair
    trust_endpoints: float | None = None  # radians: states this near a problem's start or goal taken as free
    max_false_free: float | None = None  # the EPS the threshold came from (calibration), for reports
    recheck: float | None = None  # re-check found paths with the model at resolution / recheck, replan if they fail

    def activate(self) -> None:
        if self.threshold is not None:
            self.checker.threshold = self.threshold


def _check_request(runs: int, time: float, repair_time: float, repair: bool) -> None:
    """PlanningError unless the benchmark's numbers are sane: checked before any run, so a bad
    ``time`` stops the benchmark instead of filling every row with the same failure."""
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise PlanningError(f"runs: expected an integer >= 1, got {runs!r}")
    check_seconds(time, "time")
    if repair:
        check_seconds(repair_time, "repair_time")


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def run_plan_benchmark(
    scene: Scene,
    problems: ProblemSet,
    checkers: list[CheckerEntry],
    presets: list[str],
    runs: int = 1,
    time: float = 10.0,
    out_dir: str | Path | None = None,
    seed: int = 0,
    repair: bool = True,
    repair_time: float = 5.0,
    verify_factor: float | None = None,
    progress: bool = True,
    persistent: bool = False,
    verify: str = "discrete",
) -> list[dict[str, Any]]:
    """Run the benchmark and (with ``out_dir``) write every output; return the run rows.

    ``verify``: how ground truth checks each plain run's path, ``discrete`` (every state at the
    verification resolution) or ``exact`` (:mod:`dcplan.planning.exact`); repair targets that verdict.

    Entries with a ``strategy`` run certified queries (:class:`~dcplan.planning.certify.Certifier`);
    with ``persistent`` a roadmap strategy keeps its memory across the problems (in order),
    otherwise every run starts from an empty roadmap (single-query numbers).
    """
    from .planning import DEFAULT_VERIFY_FACTOR, JointSpace, load_preset, plan, set_ompl_log_level, verify_and_repair

    _check_request(runs, time, repair_time, repair)
    from functools import partial

    from .planning.verify import check_method

    checked = partial(verify_and_repair, method=check_method(verify, "verify"))
    set_ompl_log_level("error")
    factor = DEFAULT_VERIFY_FACTOR if verify_factor is None else verify_factor
    preset_objs = [load_preset(p) for p in presets]
    gt = GroundTruth(scene)
    rows: list[dict[str, Any]] = []
    paths: list[dict[str, Any]] = []
    total = len(checkers) * len(preset_objs) * len(problems) * runs
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", desc=f"bench {scene.name}")
    t_start = _time.perf_counter()
    started = datetime.now(timezone.utc)
    for entry in checkers:
        entry.activate()
        exact_checker = entry.checker is gt or isinstance(entry.checker, GroundTruth)
        for preset in preset_objs:
            resolution = JointSpace(scene, preset.segment_fraction).resolution * factor
            certifier = None
            for k in range(len(problems)):
                for run in range(runs):
                    run_seed = seed + 1000 * k + run
                    if entry.strategy is not None:
                        if certifier is None or not persistent:
                            certifier = _certifier(scene, entry, gt, preset, factor, run_seed, verify)
                        row = _certified_run(certifier, entry, preset, problems.starts[k], problems.goals[k],
                                             time, run_seed)
                    else:
                        row = _one_run(scene, entry, exact_checker, preset, problems.starts[k], problems.goals[k],
                                       time, run_seed, gt, resolution, repair, repair_time, plan, checked)
                    row.update(problem=k, run=run)
                    paths.append({"checker": entry.name, "preset": preset.name, "problem": k, "run": run,
                                  "verified": bool(row["success"]), "resolution_rad": resolution,
                                  "verify": verify,
                                  "waypoints": row.pop("_final")})
                    rows.append(row)
                    if bar:
                        bar.update(1)
                        done = [r for r in rows if r["checker"] == entry.name]
                        bar.set_postfix_str(f"{entry.name}/{preset.name} success {100 * np.mean([r['success'] for r in done]):.0f}%")
    if bar:
        bar.close()
    elapsed = _time.perf_counter() - t_start
    gt.close()
    if out_dir is not None:
        write_outputs(Path(out_dir), scene, problems, checkers, preset_objs, rows, paths, runs, time, seed, elapsed, started,
                      persistent)
    return rows


def _empty_row(entry: CheckerEntry, preset: Any, seed: int) -> dict[str, Any]:
    return {
        "checker": entry.name, "strategy": entry.strategy or "", "preset": preset.name, "seed": seed,
        "threshold": "" if entry.threshold is None else entry.threshold,
        "found": False, "gt_valid": False, "repaired": False, "success": False, "source": "",
        "plan_s": 0.0, "verify_s": 0.0, "repair_s": 0.0, "gt_s": 0.0, "length_rad": math.nan,
        "states": 0, "motions": 0, "motion_states": 0,
        "gt_checks_verify": 0, "gt_checks_repair": 0, "gt_checks_plan": 0, "gt_checks_loop": 0,
        "gt_checks_fallback": 0, "rounds": 0, "waypoints": 0, "_final": [],
        "max_false_free": "" if entry.max_false_free is None else entry.max_false_free,
        "trust_endpoints_rad": "" if entry.trust_endpoints is None else entry.trust_endpoints, "trusted_states": 0,
    }


def _certifier(scene: Scene, entry: CheckerEntry, gt: GroundTruth, preset: Any, factor: float, seed: int,
               verify: str = "discrete") -> Any:
    from .planning.certify import Certifier

    model = None if isinstance(entry.checker, GroundTruth) else entry.checker
    return Certifier(scene, gt, model, strategy=entry.strategy or "", preset=preset, verify_factor=factor, seed=seed,
                     verify=verify)


def _certified_run(certifier: Any, entry: CheckerEntry, preset: Any, start: Any, goal: Any, time: float,
                   seed: int) -> dict[str, Any]:
    """One certified query as a benchmark row (the columns of :data:`FIELDS`)."""
    row = _empty_row(entry, preset, seed)
    try:
        r = certifier.query(start, goal, time=time, seed=seed)
    except CollidingEndpointError:  # ground truth calls the start or goal colliding: a bad problem file
        row["status"] = "start or goal invalid"
        return row
    g = r.ground_truth_checks
    ps = r.phase_seconds
    row.update(
        status="exact solution" if r.found else "timeout", found=r.found,
        gt_valid=r.found and not g.get("repair", 0) and r.source != "ground-truth fallback",
        success=r.found, source=r.source, repaired=bool(g.get("repair", 0)) and r.found,
        plan_s=ps.get("planning", 0.0) + ps.get("loop", 0.0) + ps.get("fallback", 0.0),
        verify_s=ps.get("verification", 0.0), repair_s=ps.get("repair", 0.0), gt_s=r.ground_truth_seconds,
        gt_checks_plan=g.get("planning", 0), gt_checks_verify=g.get("verification", 0),
        gt_checks_repair=g.get("repair", 0), gt_checks_loop=g.get("loop", 0), gt_checks_fallback=g.get("fallback", 0),
        rounds=r.rounds,
    )
    if r.found:
        row["length_rad"] = r.length
        row["waypoints"] = len(r.waypoints)
        row["_final"] = r.waypoints.tolist()
    row["total_s"] = r.seconds
    return row


def _one_run(scene, entry, exact_checker, preset, start, goal, time, seed, gt, resolution, do_repair, repair_time,
             plan, verify_and_repair) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    row = _empty_row(entry, preset, seed)
    counter = entry.checker if exact_checker else gt  # ground-truth checks spent while planning
    gt_before = counter.n_checked
    gt_seconds = counter.seconds
    w = None
    checker = entry.checker
    if entry.trust_endpoints is not None and not exact_checker:
        from .planning.endpoints import TrustedEndpoints

        checker = TrustedEndpoints(checker, [start, goal], entry.trust_endpoints)
    try:
        t0 = _time.perf_counter()
        if entry.recheck is not None and not exact_checker:
            from .planning.recheck import plan_rechecked

            r = plan_rechecked(scene, checker, start, goal, factor=entry.recheck, preset=preset, time=time, seed=seed,
                               stop_on_first=True)
        else:
            r = plan(scene, checker, start, goal, preset=preset, time=time, seed=seed, stop_on_first=True)
        row["plan_s"] = _time.perf_counter() - t0
        counts = r.counts.as_dict()
        row.update(states=counts["states"], motions=counts["motions"], motion_states=counts["motion_states"])
        row["status"] = "exact solution" if r.exact else ("approximate solution" if r.found else "timeout")
        if r.exact:
            row["found"] = True
            w = r.waypoints
    except CollidingEndpointError:  # the checker calls the start or the goal (free under ground truth) in collision
        row["plan_s"] = _time.perf_counter() - t0
        row["status"] = "start or goal invalid"
    row["trusted_states"] = int(getattr(checker, "trusted", 0))
    if exact_checker:
        row["gt_checks_plan"] = counter.n_checked - gt_before
    if w is None and do_repair:
        # Fallback: repair the straight line start -> goal, i.e. plan it with ground truth.
        w = np.array([start, goal])
    if w is not None:
        chk = verify_and_repair(scene, w, gt, resolution, do_repair, repair_time, seed)
        v = chk.verification
        row.update(verify_s=v.seconds, gt_checks_verify=v.states_checked, success=chk.valid)
        row["gt_valid"] = bool(row["found"] and v.valid)
        if chk.repair is not None:
            row.update(repair_s=chk.repair.seconds, gt_checks_repair=chk.repair.ground_truth_checks,
                       repaired=chk.repair.valid)
        if chk.valid or row["found"]:
            w = chk.waypoints
            row["length_rad"] = path_length(w)
            row["waypoints"] = len(w)
            row["_final"] = np.asarray(w).tolist()
    row["total_s"] = row["plan_s"] + row["verify_s"] + row["repair_s"]
    row["gt_s"] = counter.seconds - gt_seconds
    return row


# --------------------------------------------------------------------------- outputs


def ratio_cost(a_r: float, n_r: float, a_g: float, n_g: float, ratio: float) -> float:
    """The cost c (s) of one ground-truth check above which a_r + c n_r <= ratio (a_g + c n_g).

    a_*: seconds per query outside ground truth; n_*: ground-truth checks per query (r: the
    learned strategy, g: ground-truth planning). 0 when already so at c = 0; inf when never.
    ``ratio`` 1 gives the break-even cost.
    """
    lead = ratio * n_g - n_r
    gap = a_r - ratio * a_g
    if gap <= 0:
        return 0.0 if lead >= 0 else math.inf
    return gap / lead if lead > 0 else math.inf


def gt_checks_total(row: dict[str, Any]) -> int:
    """Every ground-truth check a run spent (planning, loop, verification, repair, fallback)."""
    return int(sum(row.get(k, 0) or 0 for k in ("gt_checks_plan", "gt_checks_loop", "gt_checks_verify",
                                                  "gt_checks_repair", "gt_checks_fallback")))


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (checker, preset): run count, rates and medians."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["checker"], r["preset"])].append(r)
    out = []
    for (checker, preset), rs in groups.items():
        found = [r for r in rs if r["found"]]
        out.append({
            "checker": checker,
            "preset": preset,
            "threshold": rs[0]["threshold"],
            "runs": len(rs),
            "found_rate": float(np.mean([r["found"] for r in rs])),
            "endpoint_refusal_rate": float(np.mean([r["status"] == "start or goal invalid" for r in rs])),
            "invalid_path_rate": float(np.mean([not r["gt_valid"] for r in found])) if found else math.nan,
            "success_rate": float(np.mean([r["success"] for r in rs])),
            "success_rate_no_repair": float(np.mean([r["gt_valid"] for r in rs])),
            "median_plan_s": _median([r["plan_s"] for r in rs]),
            "median_verify_s": _median([r["verify_s"] for r in found]),
            "median_repair_s": _median([r["repair_s"] for r in found if r["repair_s"] > 0]),
            "median_total_s": _median([r["total_s"] for r in rs]),
            "median_gt_checks": _median([gt_checks_total(r) for r in rs]),
            "median_gt_s": _median([r["gt_s"] for r in rs]),
            "learned_share": float(np.mean([r["source"] == "learned" for r in rs if r["success"]]))
            if any(r["success"] for r in rs) and rs[0]["strategy"] else math.nan,
            "median_length_rad": _median([r["length_rad"] for r in found]),
        })
    return out


def ompl_log(scene: Scene, checker: str, rows: list[dict[str, Any]], presets: list[Any],
             time_limit: float, seed: int, elapsed: float, started: datetime) -> str:
    """An OMPL benchmark log (the format ``ompl_benchmark_statistics`` parses) for one checker."""
    import ompl

    props = [("time", "REAL", "plan_s"), ("solved", "BOOLEAN", "found"), ("status", "ENUM", "status"),
             ("ground truth valid", "BOOLEAN", "gt_valid"), ("success after repair", "BOOLEAN", "success"),
             ("verification time", "REAL", "verify_s"), ("repair time", "REAL", "repair_s"),
             ("total time", "REAL", "total_s"), ("solution length", "REAL", "length_rad"),
             ("valid state checks", "INTEGER", "states"), ("motion checks", "INTEGER", "motions"),
             ("ground truth checks", "INTEGER", "gt_checks_total"), ("problem", "INTEGER", "problem")]
    buf = io.StringIO()
    w = buf.write
    w(f"OMPL version {getattr(ompl, '__version__', '2.0')}\n")
    w(f"Experiment {scene.name.replace('/', '_').replace(' ', '_')}_{checker}\n")
    w("0 experiment properties\n")
    w(f"Running on {socket.gethostname()}\n")
    w(f"Starting at {started.strftime('%Y-%m-%d %H:%M:%S')}\n")
    w(f"<<<|\ndcplan planning benchmark: scene {scene.name} (fingerprint {scene.fingerprint}), checker {checker}\n|>>>\n")
    w(f"<<<|\n{platform.platform()} {platform.processor()}\n|>>>\n")
    w(f"{seed} is the random seed\n")
    w(f"{time_limit} seconds per run\n")
    w("0 MB per run\n")
    n_runs = max((len([r for r in rows if r["preset"] == p.name]) for p in presets), default=0)
    w(f"{n_runs} runs per planner\n")
    w(f"{elapsed:.3f} seconds spent to collect the data\n")
    w("1 enum type\n")
    w("status|" + "|".join(STATUSES) + "\n")
    w(f"{len(presets)} planners\n")
    for p in presets:
        rs = [r for r in rows if r["preset"] == p.name]
        w(f"{checker}/{p.name}\n")
        settings = [f"type = geometric::{p.planner}", f"longest_valid_segment_fraction = {p.segment_fraction}"]
        settings += [f"{k} = {v}" for k, v in sorted(p.parameters.items())]
        w(f"{len(settings)} common properties\n")
        for s in settings:
            w(s.replace("\n", " ") + "\n")
        w(f"{len(props)} properties for each run\n")
        for name, typ, _ in props:
            w(f"{name} {typ}\n")
        w(f"{len(rs)} runs\n")
        for r in rs:
            vals = []
            for _, typ, key in props:
                if key == "gt_checks_total":
                    v: Any = gt_checks_total(r)
                elif key == "status":
                    v = STATUSES.index(r["status"])
                else:
                    v = r[key]
                if typ == "BOOLEAN":
                    v = int(bool(v))
                elif isinstance(v, float) and not math.isfinite(v):
                    v = "nan"
                vals.append(str(v))
            w("; ".join(vals) + "; \n")
        w(".\n")
    return buf.getvalue()


def _plots(out: Path, summary: list[dict[str, Any]], rows: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    checkers = list(dict.fromkeys(s["checker"] for s in summary))
    presets = list(dict.fromkeys(s["preset"] for s in summary))
    fig, ax = plt.subplots(figsize=(max(5, 1.6 * len(presets) * max(1, len(checkers)) / 2), 3.8))
    width = 0.8 / max(1, len(checkers))
    for i, c in enumerate(checkers):
        vals = [next((100 * s["success_rate"] for s in summary if s["checker"] == c and s["preset"] == p), 0) for p in presets]
        raw = [next((100 * s["success_rate_no_repair"] for s in summary if s["checker"] == c and s["preset"] == p), 0) for p in presets]
        xs = np.arange(len(presets)) + i * width
        ax.bar(xs, vals, width, label=f"{c} (after repair)")
        ax.bar(xs, raw, width * 0.4, color="k", alpha=0.35)
    ax.set_xticks(np.arange(len(presets)) + width * (len(checkers) - 1) / 2, presets)
    ax.set_ylabel("success rate (%)  [dark: GT-valid without repair]")
    ax.set_ylim(0, 105)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "success.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(checkers) * len(presets)), 3.8))
    data, labels = [], []
    for c in checkers:
        for p in presets:
            data.append([r["total_s"] for r in rows if r["checker"] == c and r["preset"] == p] or [math.nan])
            labels.append(f"{c}\n{p}")
    ax.boxplot(data)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("plan + verify + repair (s)")
    fig.tight_layout()
    fig.savefig(out / "times.png", dpi=110)
    plt.close(fig)


#: What :func:`write_outputs` writes in its folder (besides ``ompl/<checker>.log``), primary first.
OUTPUT_FILES = ("runs.csv", "paths.jsonl", "summary.json", "summary.md", "success.png", "times.png")


def write_outputs(out: Path, scene: Scene, problems: ProblemSet, checkers: list[CheckerEntry], presets: list[Any],
                  rows: list[dict[str, Any]], paths: list[dict[str, Any]], runs: int, time_limit: float, seed: int,
                  elapsed: float, started: datetime, persistent: bool = False) -> None:
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore")
    wr.writeheader()
    wr.writerows(rows)
    atomic_write_text(out / "runs.csv", buf.getvalue())
    atomic_write_text(out / "paths.jsonl", "".join(json.dumps(p) + "\n" for p in paths))
    for entry in checkers:
        rs = [r for r in rows if r["checker"] == entry.name]
        atomic_write_text(out / "ompl" / f"{entry.name.replace('/', '_')}.log",
                          ompl_log(scene, entry.name, rs, presets, time_limit, seed, elapsed, started))
    summary = summarize(rows)
    meta = {"scene": scene.name, "fingerprint": scene.fingerprint, "problems": len(problems), "runs": runs,
            "time_limit_s": time_limit, "seed": seed, "presets": [p.name for p in presets],
            "checkers": [e.name for e in checkers], "machine": f"{platform.machine()}, {platform.processor()}",
            "elapsed_s": elapsed}
    atomic_write_text(out / "summary.json", json.dumps({"meta": meta, "summary": summary}, indent=1))
    lines = [
        f"# Planning benchmark on {scene.name}",
        "",
        f"{len(problems)} problems x {runs} run(s), time limit {time_limit} s per plan (stop at the first exact "
        f"solution), presets {', '.join(p.name for p in presets)}; every found path verified densely with ground "
        f"truth and, where invalid, repaired; a run that found nothing (or whose checker called the start or goal in "
        f"collision) falls back to repairing the straight line, i.e. planning it with ground truth. Wall time "
        f"{elapsed:.0f} s. Times are medians over all runs (plan + verify + repair, fallback included); the "
        "invalid-path rate is over found paths, before repair. Checkers named `name+STRATEGY` ran certified queries "
        "(dcplan.planning.certify; 'plan s' then includes the roadmap loop and any fallback, 'success' means a path "
        "ground truth accepts at the verification resolution, 'learned %' the share of successes from the learned "
        f"pipeline, not a ground-truth fallback; roadmap memory {'kept across problems' if persistent else 'empty at each run'}).",
        "",
        "| checker | preset | runs | found % | invalid-path % (no repair) | success % no repair | success % after repair/fallback "
        "| learned % | plan s | verify s | repair s | total s | GT checks | GT s | endpoint refused % |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    def f(v: float, pct: bool = False) -> str:
        return "-" if not math.isfinite(v) else (f"{100 * v:.0f}" if pct else f"{v:.3f}")
    for s in summary:
        lines.append(
            f"| {s['checker']} | {s['preset']} | {s['runs']} | {f(s['found_rate'], True)} | {f(s['invalid_path_rate'], True)} "
            f"| {f(s['success_rate_no_repair'], True)} | {f(s['success_rate'], True)} | {f(s['learned_share'], True)} "
            f"| {f(s['median_plan_s'])} | {f(s['median_verify_s'])} | {f(s['median_repair_s'])} | {f(s['median_total_s'])} "
            f"| {s['median_gt_checks']:.0f} | {f(s['median_gt_s'])} | {f(s['endpoint_refusal_rate'], True)} |"
        )
    lines += ["", "![success](success.png)", "", "![times](times.png)", ""]
    atomic_write_text(out / "summary.md", "\n".join(lines))
    _plots(out, summary, rows)
