"""The safety curve: planning with a learned checker alone, how often is the path truly free?

On each scene's shipped *test* problems (``benchmarks/problems/<scene>-test.json``; the 14-DoF
``paper/dof-2arms-*`` ones were made with ``dcplan problems``), every learned checker plans with
RRTConnect and **no ground truth at plan time** (no repair); each found path is then verified
densely with ground truth (a quarter of the planning resolution). For every model and knob
setting it reports: endpoint refusals (the model calls a given start or goal colliding), found %,
raw ground-truth-valid %, median planning time. Knob settings: the raw decision thresholds
(``--thresholds``) and the calibrated knob (``--eps``: the threshold at which P(collides | says
free) <= EPS on a fresh labelled calibration set, :mod:`dcplan.models.calibration`), optionally
with ``--trust-endpoints``. The calibration itself is checked on a held-out test set (measured
P(collides | says free) at each EPS's threshold, exact labels).

Models per scene (``--models``, cached under .dcplan-cache; each trained on ``--train`` uniform
samples with seed ``--seed``):

- ``paper``: DeepCollide, the paper's recipe (L1 loss; the pre-existing cached file when there);
- ``fast``: DeepCollide fast setting (L 8, width 64), L1 loss;
- ``fast-logistic``: the fast setting with the logistic loss (scores that carry uncertainty);
- ``fast-logistic-cCMcm``: the same trained on labels with a clearance of CM centimetres
  (``dcplan data --clearance``);
- ``fast-plus-logistic`` and ``fast-plus-logistic-cCMcm``: the same with the recommended fast
  setting (``deepcollide-fast-plus``, which has the logistic loss: 300,000 uniform samples whatever
  ``--train`` says, 12 epochs);
- the old knobs, on the same network and data (baselines for the dominance table, compared with
  the calibrated points of ``fast-plus-logistic``): ``fast-plus-l1`` (the recommended fast setting
  with the paper's L1 loss) at the raw thresholds ``--baseline-thresholds`` (default -0.5, 0, 0.5,
  1, the issue's sweep), and ``fast-plus-l1-bB``, the same trained with the paper's bias beta B
  (the collision term's weight) at threshold 0: beta's curve. (With the logistic loss a beta
  only shifts the score, so a logistic model's beta or raw threshold is the calibrated knob's own
  curve sampled elsewhere; the table lists those comparisons too.)
- ``fastron``: Fastron FK, the authors' setting.

Writes to ``--out``: ``runs.csv`` (every run), ``curve.csv`` / ``summary.json`` / ``summary.md``
(the curve table per scene group, the calibration table, the best point per target, the
dominance table: each raw-threshold point, and each baseline point, against the calibrated points
of the same model, for a baseline of ``fast-plus-logistic``, that find at least as often, settings,
elapsed seconds), ``found_valid.png`` (found % against valid %), ``calibration.png``.

    python benchmarks/safety_curve.py [--scenes paper/dof-2arms-0,...] [--models fast-logistic,...]
        [--eps 0.02,0.05,0.1,0.2] [--thresholds 0] [--time 5] [--train 30000] [--runs 1] [--out results/safety_curve]
    python benchmarks/safety_curve.py --quick   # one 14-DoF scene, 2 problems, two tiny models: ~1 minute

Targets (issue 12): 14 DoF raw-valid >= 50 % with found >= 70 %; 21 DoF raw-valid >= 25 % with
found >= 50 %; the calibrated curve at least as good as the raw threshold's at equal found %;
measured P(collides | says free) within 2 points of EPS for EPS in {0.01, 0.02, 0.05, 0.1}.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import math
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dcplan.cache import cache_dir, cached_model, cached_uniform, model_path
from dcplan.dataset import Dataset, sample_uniform
from dcplan.errors import DcplanError
from dcplan.files import atomic_write_text
from dcplan.models import calibrate, load_model, train_model
from dcplan.models.deepcollide import FAST_PLUS_SETTING, PLUS_TRAIN
from dcplan.planbench import FIELDS, CheckerEntry, run_plan_benchmark
from dcplan.planning import load_preset
from dcplan.problems import ProblemSet, load_problems
from dcplan.scene import load_scene

PROBLEMS = Path(__file__).resolve().parent / "problems"
FAST = {"L": 8, "width": 64, "threads": 1}
FASTRON = {"gamma": 10, "beta": 100, "max_support_points": 3000, "max_updates": 5000}
SCENES = "paper/dof-2arms-0,paper/dof-2arms-1,paper/dof-2arms-2,paper/pareto-0,paper/pareto-1,paper/pareto-2"
CAL_SEED_OFFSET, TEST_SEED_OFFSET = 2000, 1000


def _legacy_paper_model(scene: Any, n: int, seed: int) -> Path:
    """Where the cache kept paper-setting DeepCollide models before cache keys held every setting."""
    tag = hashlib.sha256(json.dumps({}, sort_keys=True).encode()).hexdigest()[:8]
    return cache_dir() / "models" / f"{scene.fingerprint}-deepcollide-{tag}-n{n}-s{seed}.safetensors"


def _clearance_model(scene: Any, n: int, seed: int, settings: dict, clearance: float) -> Any:
    """A model trained on ``n`` uniform samples labelled with ``clearance`` metres (both cached)."""
    cm = f"c{round(100 * clearance, 3):g}cm"
    data_path = cache_dir() / "datasets" / f"{scene.fingerprint}-n{n}-s{seed}-{cm}.npz"
    if data_path.exists():
        data = Dataset.load(data_path, scene)
    else:
        data = sample_uniform(scene, n, seed=seed, clearance=clearance, progress=True)
        data.save(data_path)
    path = model_path(scene, "deepcollide", n, seed, settings).with_name(
        model_path(scene, "deepcollide", n, seed, settings).stem + f"-{cm}.safetensors")
    if path.exists():
        return load_model(path, scene)
    model = train_model("deepcollide", scene, data, dict(settings))
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    return model


MODEL_NAMES = ("paper, fast, fast-logistic, fast-logistic-cCMcm, fast-plus-logistic, fast-plus-logistic-cCMcm, "
               "fast-plus-l1, fast-plus-l1-bB, fastron")
BETA_PREFIX = "fast-plus-l1-b"
#: The recommended calibrated model: the baselines' points are compared with its calibrated points.
RECOMMENDED = "fast-plus-logistic"
MAX_RUNS = 1000  # --runs: planner seeds per problem and knob


def _number_of(name: str, prefix: str, suffix: str, what: str, low: float, low_ok: bool) -> float:
    """The number in ``<prefix>NUMBER<suffix>``; DcplanError naming --models when it is not one above ``low``."""
    try:
        v = float(name[len(prefix):len(name) - len(suffix)])
    except ValueError:
        raise DcplanError(f"--models: {name!r}: expected {prefix}{what}{suffix} with {what} a number") from None
    if not (v >= low if low_ok else v > low) or not math.isfinite(v):
        raise DcplanError(f"--models: {name!r}: {what} must be a finite number {'>=' if low_ok else '>'} {low:g}")
    return v


def _beta_of(name: str) -> float:
    """Beta of a ``fast-plus-l1-bB`` model name."""
    return _number_of(name, BETA_PREFIX, "", "B", 0, low_ok=False)


def is_baseline(name: str) -> bool:
    """An old knob's model (``fast-plus-l1``, ``fast-plus-l1-bB``): raw thresholds only, no calibrated points."""
    return name == "fast-plus-l1" or name.startswith(BETA_PREFIX)


def base_model(name: str) -> str:
    """The model whose calibrated points a point of ``name`` is compared with (a baseline's: :data:`RECOMMENDED`)."""
    return RECOMMENDED if is_baseline(name) else name


def _clearance_of(name: str, prefix: str) -> float:
    """Metres of a ``<prefix>CMcm`` model name; DcplanError naming --models when CM is not a number."""
    return _number_of(name, prefix, "cm", "CM", 0, low_ok=True) / 100


def check_model_names(text: str) -> list[str]:
    """The ``--models`` names of ``text`` (comma-separated); DcplanError naming --models for an unknown
    name or a clearance that is not a non-negative number (checked before any work)."""
    names = [m for m in text.split(",") if m]
    if not names:
        raise DcplanError(f"--models: expected one or more of {MODEL_NAMES}")
    for name in names:
        if name in ("paper", "fast", "fast-logistic", "fast-plus-logistic", "fast-plus-l1", "fastron"):
            continue
        if name.startswith(BETA_PREFIX):
            _beta_of(name)
            continue
        prefix = next((p for p in ("fast-plus-logistic-c", "fast-logistic-c") if name.startswith(p)), None)
        if prefix is None or not name.endswith("cm"):
            raise DcplanError(f"--models: unknown model {name!r}; expected one of {MODEL_NAMES}")
        _clearance_of(name, prefix)
    return names


def get_model(name: str, scene: Any, n: int, seed: int, quick: bool) -> Any:
    """The model ``name`` (see the module docstring) for ``scene``, cached."""
    small = {"epochs": 5} if quick else {}
    if name.startswith("fast-plus-logistic"):
        settings = {**FAST_PLUS_SETTING, "loss": "logistic", **small}  # the logistic loss is fast-plus's own
        n = n if quick else PLUS_TRAIN
        if name == "fast-plus-logistic":
            return cached_model(scene, "deepcollide", n, seed, settings)[0]
        if name.startswith("fast-plus-logistic-c") and name.endswith("cm"):
            return _clearance_model(scene, n, seed, settings, _clearance_of(name, "fast-plus-logistic-c"))
    if is_baseline(name):  # the paper's L1 loss
        settings = {**FAST_PLUS_SETTING, "loss": "l1", **small,
                    **({} if name == "fast-plus-l1" else {"beta": _beta_of(name)})}
        return cached_model(scene, "deepcollide", n if quick else PLUS_TRAIN, seed, settings)[0]
    if name == "paper":
        legacy = _legacy_paper_model(scene, n, seed)
        return load_model(legacy, scene) if legacy.exists() else cached_model(scene, "deepcollide", n, seed, small)[0]
    if name == "fast":
        return cached_model(scene, "deepcollide", n, seed, {**FAST, **small})[0]
    if name == "fast-logistic":
        return cached_model(scene, "deepcollide", n, seed, {**FAST, "loss": "logistic", **small})[0]
    if name.startswith("fast-logistic-c") and name.endswith("cm"):
        return _clearance_model(scene, n, seed, {**FAST, "loss": "logistic", **small},
                                _clearance_of(name, "fast-logistic-c"))
    if name == "fastron":
        settings = {"gamma": 10, "beta": 100, "max_support_points": 300, "max_updates": 600} if quick else FASTRON
        return cached_model(scene, "fastron", n, seed, settings)[0]
    raise DcplanError(f"--models: unknown model {name!r}; expected one of {MODEL_NAMES}")


def calibration_rows(model_name: str, scene: Any, model: Any, test: Dataset, eps_list: list[float]) -> list[dict]:
    """Measured P(collides | says free) on ``test`` (exact labels) at each EPS's threshold."""
    s = model.score(test.q)
    rows = []
    for eps in eps_list:
        row: dict[str, Any] = {"scene": scene.name, "model": model_name, "eps": eps}
        try:
            t = model.threshold_for(eps)
        except DcplanError:
            row.update(threshold=math.nan, measured=math.nan, says_free=0, reachable=False)
        else:
            free = s <= t
            row.update(threshold=t, says_free=int(free.sum()), reachable=True,
                       measured=float(test.exact[free].mean()) if free.any() else math.nan)
        rows.append(row)
    return rows


def _group(scene: str) -> str:
    return "14 DoF (dof-2arms)" if "dof-2arms" in scene else ("21 DoF (pareto)" if "pareto" in scene else scene)


def curve(rows: list[dict]) -> list[dict]:
    """Per (scene group, checker entry): refused %, found %, valid %, median plan s over every run."""
    out = []
    keys = list(dict.fromkeys((_group(r["scene"]), r["model"], r["knob"]) for r in rows))
    for g, m, k in keys:
        rs = [r for r in rows if (_group(r["scene"]), r["model"], r["knob"]) == (g, m, k)]
        out.append({
            "group": g, "model": m, "knob": k, "runs": len(rs),
            "refused_pct": 100 * float(np.mean([r["status"] == "start or goal invalid" for r in rs])),
            "found_pct": 100 * float(np.mean([bool(r["found"]) for r in rs])),
            "valid_pct": 100 * float(np.mean([bool(r["gt_valid"]) for r in rs])),
            "median_plan_s": float(np.median([r["plan_s"] for r in rs])),
            "thresholds": sorted({round(float(r["threshold"]), 4) for r in rs if r["threshold"] != ""}),
        })
    return out


def complete(points: list[dict]) -> list[dict]:
    """The points that ran on every problem of their group (a knob unreachable on a scene does not
    run there, and a point over easier scenes only is not comparable)."""
    most = max((t["runs"] for t in points), default=0)
    return [t for t in points if t["runs"] == most]


def best_points(table: list[dict]) -> dict[str, dict]:
    """Per group: the best valid % among points meeting the found target, and the best valid % overall
    (over :func:`complete` points)."""
    target = {"14 DoF (dof-2arms)": (50, 70), "21 DoF (pareto)": (25, 50)}
    out = {}
    for g in dict.fromkeys(t["group"] for t in table):
        pts = complete([t for t in table if t["group"] == g])
        valid_t, found_t = target.get(g, (math.nan, 0))
        ok = [t for t in pts if t["found_pct"] >= found_t]
        best = max(ok, key=lambda t: t["valid_pct"]) if ok else None
        top = max(pts, key=lambda t: (t["valid_pct"], t["found_pct"]))
        out[g] = {"target_valid_pct": valid_t, "target_found_pct": found_t,
                  "best_with_found_target": best, "best_valid": top,
                  "met": bool(best and best["valid_pct"] >= valid_t)}
    return out


def dominance(table: list[dict]) -> list[dict]:
    """Per (group, model) and raw-threshold point: does a calibrated point match it?

    For each raw point (``thr ...``: found f, valid v), the calibrated points (``eps ...``) of the
    same group and of the model's :func:`base_model` (itself; :data:`RECOMMENDED` for a baseline) with
    found >= f; the raw point is dominated when one of them has valid >= v.
    Only :func:`complete` points take part.
    ``best_calibrated`` is None when no calibrated point finds as often (the curve does not reach it).
    """
    out = []
    for g, m in dict.fromkeys((t["group"], t["model"]) for t in table):
        pts = complete([t for t in table if t["group"] == g])
        cal = [t for t in pts if t["model"] == base_model(m) and t["knob"].startswith("eps")]
        for r in (t for t in pts if t["model"] == m and t["knob"].startswith("thr")):
            reach = [c for c in cal if c["found_pct"] >= r["found_pct"]]
            best = max(reach, key=lambda c: (c["valid_pct"], c["found_pct"])) if reach else None
            out.append({"group": g, "model": m, "raw": r["knob"], "raw_found_pct": r["found_pct"],
                        "raw_valid_pct": r["valid_pct"], "best_calibrated": best["knob"] if best else None,
                        "calibrated_found_pct": best["found_pct"] if best else math.nan,
                        "calibrated_valid_pct": best["valid_pct"] if best else math.nan,
                        "dominated": bool(best and best["valid_pct"] >= r["valid_pct"])})
    return out


def _plots(out: Path, table: list[dict], cal: list[dict], reliability: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(t["group"] for t in table))
    fig, axes = plt.subplots(1, max(1, len(groups)), figsize=(5.5 * max(1, len(groups)), 4.2), squeeze=False)
    for ax, g in zip(axes[0], groups):
        for m in dict.fromkeys(t["model"] for t in table if t["group"] == g):
            pts = [t for t in table if t["group"] == g and t["model"] == m]
            for kind, marker in (("eps", "o-"), ("thr", "s--")):
                sel = [t for t in pts if t["knob"].startswith(kind)]
                if sel:
                    sel.sort(key=lambda t: t["found_pct"])
                    ax.plot([t["found_pct"] for t in sel], [t["valid_pct"] for t in sel], marker,
                            label=f"{m} ({'calibrated EPS' if kind == 'eps' else 'raw threshold'})")
        ax.set_title(g)
        ax.set_xlabel("found % (no ground truth at plan time)")
        ax.set_ylabel("raw ground-truth-valid %")
        ax.set_xlim(-3, 103)
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "found_valid.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in reliability:
        axes[0].plot(r["fitted"], r["measured"], ".-", label=f"{r['scene'].split('/')[-1]} {r['model']}")
    axes[0].plot([0, 1], [0, 1], "k:", lw=1)
    axes[0].set_xlabel("fitted P(collides) (calibration set)")
    axes[0].set_ylabel("measured P(collides) (test set)")
    axes[0].legend(fontsize=6)
    for key in dict.fromkeys((c["scene"], c["model"]) for c in cal):
        cs = [c for c in cal if (c["scene"], c["model"]) == key and c["reachable"]]
        if cs:
            axes[1].plot([c["eps"] for c in cs], [c["measured"] for c in cs], "o-", label=f"{key[0].split('/')[-1]} {key[1]}")
    axes[1].plot([0, 0.3], [0, 0.3], "k:", lw=1)
    axes[1].set_xlabel("EPS asked")
    axes[1].set_ylabel("measured P(collides | says free), test set")
    axes[1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "calibration.png", dpi=110)
    plt.close(fig)


def _f(v: float) -> str:
    return "-" if not isinstance(v, (int, float)) or not math.isfinite(v) else f"{v:.0f}"


def write_outputs(out: Path, args: argparse.Namespace, rows: list[dict], table: list[dict], cal: list[dict],
                  reliability: list[dict], elapsed: float) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["scene", "model", "knob", *FIELDS], extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(out / "runs.csv", buf.getvalue())
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(table[0]) if table else ["group"])
    w.writeheader()
    w.writerows(table)
    atomic_write_text(out / "curve.csv", buf.getvalue())
    best = best_points(table) if table else {}
    meta = {"scenes": args.scenes, "models": args.models, "eps": args.eps, "thresholds": args.thresholds, "baseline_thresholds": args.baseline_thresholds,
            "trust_endpoints": args.trust_endpoints, "time_s": args.time, "train": args.train, "seed": args.seed,
            "problems_per_scene": args.problems, "runs_per_problem": args.runs, "calibration_samples": args.calibration, "test_samples": args.test,
            "segment_fraction": args.segment_fraction, "recheck": args.recheck, "preset": "RRTConnect", "quick": args.quick,
            "machine": f"{platform.machine()}, {platform.processor()}", "elapsed_s": elapsed}
    dom = dominance(table)
    summary = {"meta": meta, "curve": table, "calibration": cal, "reliability": reliability, "best": best,
               "dominance": dom}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float))
    lines = [
        "# Safety curve: planning with the learned checker alone",
        "",
        f"RRTConnect, {args.time:g} s per run (stop at the first solution), no ground truth at plan time and no "
        f"repair; every found path verified densely with ground truth (a quarter of the planning resolution). "
        f"Test problems: {args.problems or 'all'} per scene of {args.scenes}, {args.runs} run(s) (seeds) per problem. Models trained on {args.train} uniform "
        f"samples (seed {args.seed}); calibrated on {args.calibration} fresh uniform samples (seed +{CAL_SEED_OFFSET}, "
        f"exact labels); calibration checked on {args.test} more (seed +{TEST_SEED_OFFSET}). Knobs: `thr T` = raw "
        f"threshold T, `eps E` = the calibrated threshold for P(collides | says free) <= E"
        f"{'; +trust R: states within R rad of an endpoint taken as free' if args.trust_endpoints else ''}"
        f"{'; +recheck F: found paths re-checked by the model at 1/F of the resolution, replanned if they fail' if args.recheck else ''}"
        f"{f'; segment fraction {args.segment_fraction:g}' if args.segment_fraction else ''}. "
        f"Wall time {elapsed:.0f} s on {meta['machine']}.",
        "",
        "| group | model | knob | runs | endpoint refused % | found % | raw GT-valid % | median plan s | thresholds |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for t in table:
        lines.append(f"| {t['group']} | {t['model']} | {t['knob']} | {t['runs']} | {_f(t['refused_pct'])} "
                     f"| {_f(t['found_pct'])} | {_f(t['valid_pct'])} | {t['median_plan_s']:.2f} "
                     f"| {', '.join(f'{x:.3g}' for x in t['thresholds'])} |")
    lines += ["", "## Best points", ""] if table else ["", "(calibration only: no planning runs)"]
    for g, b in best.items():
        bp, top = b["best_with_found_target"], b["best_valid"]
        lines.append(f"- {g}: target valid >= {b['target_valid_pct']} % with found >= {b['target_found_pct']} %: "
                     + (f"best {bp['model']} {bp['knob']}: found {bp['found_pct']:.0f} %, valid {bp['valid_pct']:.0f} % "
                        if bp else "no point reaches the found target; ")
                     + f"({'met' if b['met'] else 'missed'}); most valid: {top['model']} {top['knob']} "
                     f"(found {top['found_pct']:.0f} %, valid {top['valid_pct']:.0f} %)")
    if dom:
        lines += ["", "## Calibrated knob against the raw threshold (same model and group)", "",
                  "A raw point is dominated when a calibrated point of the same model (for a baseline, "
                  f"fast-plus-l1 and fast-plus-l1-bB: of {RECOMMENDED}) finds at least as often with at least as many "
                  "valid paths.", "",
                  "| group | model | raw knob | found % | valid % | best calibrated at >= that found % | found % "
                  "| valid % | dominated |", "|---|---|---|---:|---:|---|---:|---:|---|"]
        for d in dom:
            lines.append(f"| {d['group']} | {d['model']} | {d['raw']} | {_f(d['raw_found_pct'])} | "
                         f"{_f(d['raw_valid_pct'])} | {d['best_calibrated'] or 'none finds as often'} | "
                         f"{_f(d['calibrated_found_pct'])} | {_f(d['calibrated_valid_pct'])} | "
                         f"{'yes' if d['dominated'] else 'NO'} |")
    lines += ["", "## Calibration on held-out data (exact labels)", "",
              "| scene | model | EPS | threshold | says free | measured P(collides \\| says free) | within 2 points |",
              "|---|---|---:|---:|---:|---:|---|"]
    for c in cal:
        ok = c["reachable"] and abs(c["measured"] - c["eps"]) <= 0.02
        lines.append(f"| {c['scene']} | {c['model']} | {c['eps']:g} | "
                     + (f"{c['threshold']:.3f} | {c['says_free']} | {c['measured']:.3f} | {'yes' if ok else 'NO'} |"
                        if c["reachable"] else "unreachable | - | - | NO |"))
    lines += ["", "![found vs valid](found_valid.png)", "", "![calibration](calibration.png)", ""]
    atomic_write_text(out / "summary.md", "\n".join(lines))
    _plots(out, table, cal, reliability)
    return summary


def _floats(text: str) -> list[float]:
    """Comma-separated finite numbers (argparse type: a NaN or inf threshold or EPS is refused)."""
    try:
        out = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default=SCENES, help="comma-separated scenes with shipped test problems")
    ap.add_argument("--models", default="paper,fast-logistic,fast-logistic-c2cm,fastron",
                    help=f"comma-separated: {MODEL_NAMES}")
    ap.add_argument("--eps", type=_floats, default=[0.02, 0.05, 0.1, 0.2], help="calibrated knob values")
    ap.add_argument("--thresholds", type=_floats, default=[0.0], help="raw thresholds (the old knob)")
    ap.add_argument("--baseline-thresholds", type=_floats, default=[-0.5, 0.0, 0.5, 1.0],
                    help="raw thresholds of the fast-plus-l1 baseline (fast-plus-l1-bB models run threshold 0)")
    ap.add_argument("--trust-endpoints", type=float, default=None, metavar="RAD",
                    help="also run every knob with states within RAD of an endpoint taken as free")
    ap.add_argument("--trust-only", action="store_true", help="with --trust-endpoints: only the trusting runs")
    ap.add_argument("--recheck", type=float, default=None, metavar="FACTOR",
                    help="every knob re-checks found paths with the model at the resolution / FACTOR and replans "
                         "while they fail (dcplan.planning.recheck)")
    ap.add_argument("--segment-fraction", type=float, default=None,
                    help="motion-check resolution (RRTConnect's longest_valid_segment_fraction; default the preset's)")
    ap.add_argument("--time", type=float, default=5.0, help="planning time limit per run, seconds")
    ap.add_argument("--problems", type=int, default=0, help="first K test problems per scene (0: all)")
    ap.add_argument("--runs", type=int, default=1, help="runs (planner seeds) per problem and knob")
    ap.add_argument("--train", type=int, default=30000, help="uniform training samples per model")
    ap.add_argument("--calibration", type=int, default=5000, help="fresh labelled samples to calibrate on")
    ap.add_argument("--test", type=int, default=5000, help="held-out samples to check the calibration on")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--calibration-only", action="store_true", help="only the calibration check (no planning)")
    ap.add_argument("--quick", action="store_true", help="dof-2arms-0, 2 problems, 2000 samples, 1 s: about a minute")
    ap.add_argument("--out", type=Path, default=Path("results/safety_curve"))
    args = ap.parse_args(argv)
    try:
        check_model_names(args.models)
    except DcplanError as exc:
        ap.error(str(exc))
    if not 1 <= args.runs <= MAX_RUNS:
        ap.error(f"--runs: expected a whole number in [1, {MAX_RUNS}], got {args.runs}")
    if args.quick:
        args.scenes, args.models, args.problems = "paper/dof-2arms-0", "fast-logistic,fast-plus-l1-b2", 2
        args.eps, args.thresholds, args.time = [0.2, 0.3], [0.0], 1.0
        args.trust_endpoints, args.recheck = args.trust_endpoints or 0.2, args.recheck or 4.0
        args.train, args.calibration, args.test = 2000, 800, 800
    t0 = time.perf_counter()
    preset = load_preset("RRTConnect")
    if args.segment_fraction:
        preset = replace(preset, name=f"RRTConnect-seg{args.segment_fraction:g}", segment_fraction=args.segment_fraction)
    rows: list[dict] = []
    cal: list[dict] = []
    reliability: list[dict] = []
    for name in [s for s in args.scenes.split(",") if s]:
        scene = load_scene(name)
        ps = load_problems(PROBLEMS / f"{name.split('/')[-1]}-test.json", scene)
        if args.problems:
            ps = ProblemSet(ps.scene, ps.fingerprint, ps.starts[: args.problems], ps.goals[: args.problems], ps.seed)
        cal_set = cached_uniform(scene, args.calibration, args.seed + CAL_SEED_OFFSET)
        test_set = cached_uniform(scene, args.test, args.seed + TEST_SEED_OFFSET)
        for mname in [m for m in args.models.split(",") if m]:
            print(f"{name}: model {mname} ...", flush=True)
            model = get_model(mname, scene, args.train, args.seed, args.quick)
            c = calibrate(model, cal_set, f"{len(cal_set)} fresh uniform samples (seed {args.seed + CAL_SEED_OFFSET})")
            cal += calibration_rows(mname, scene, model, test_set, sorted(set(args.eps) | {0.01, 0.02, 0.05, 0.1}))
            rel = c.curve(10)
            s_test = model.score(test_set.q)
            measured = []
            edges = np.quantile(c.scores, np.linspace(0, 1, 11))
            for lo, hi in zip(edges[:-1], edges[1:]):
                sel = (s_test >= lo) & (s_test <= hi)
                measured.append(float(test_set.exact[sel].mean()) if sel.any() else math.nan)
            reliability.append({"scene": name, "model": mname, "fitted": rel["fitted"], "measured": measured})
            if args.calibration_only:
                continue
            entries = []
            raw = args.baseline_thresholds if mname == "fast-plus-l1" else [0.0] if is_baseline(mname) else args.thresholds
            for t in raw:
                entries.append(CheckerEntry(f"thr {t:g}", model, t))
            for eps in [] if is_baseline(mname) else args.eps:  # the old knobs run uncalibrated
                try:
                    entries.append(CheckerEntry(f"eps {eps:g}", model, model.threshold_for(eps), max_false_free=eps))
                except DcplanError as exc:
                    print(f"  eps {eps:g}: {exc}", flush=True)
            if args.trust_endpoints:
                trusting = [replace(e, name=f"{e.name} +trust{args.trust_endpoints:g}",
                                    trust_endpoints=args.trust_endpoints) for e in entries]
                entries = trusting if args.trust_only else entries + trusting
            if args.recheck:
                entries = [replace(e, name=f"{e.name} +recheck{args.recheck:g}", recheck=args.recheck) for e in entries]
            got = run_plan_benchmark(scene, ps, entries, [preset], runs=args.runs, time=args.time, seed=args.seed,
                                     repair=False, progress=False)
            for r in got:
                r.update(scene=name, model=mname, knob=r["checker"])
            rows += got
            for t in curve(got):
                print(f"  {t['knob']:>16}: refused {t['refused_pct']:3.0f} %  found {t['found_pct']:3.0f} %  "
                      f"valid {t['valid_pct']:3.0f} %  median plan {t['median_plan_s']:.2f} s", flush=True)
    elapsed = time.perf_counter() - t0
    table = curve(rows)
    summary = write_outputs(args.out, args, rows, table, cal, reliability, elapsed)
    print((args.out / "summary.md").read_text())
    return summary


if __name__ == "__main__":
    main()
