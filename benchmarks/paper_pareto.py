"""DeepCollide (the paper's recipe, the recommended and the fast settings) and Fastron FK on the
paper's pareto scenes (facts sections 1, 5, 6).

For each scene (default ``paper/pareto-0..2``), every setting is trained on uniform samples
labelled by ground truth (data seed 0; ``--n-train`` = 30,000 for the paper's recipe, the size a
named setting is meant for in proportion otherwise: 300,000 for deepcollide-plus and -fast-plus) and tested on 5,000 uniform samples (seed 1000). Datasets and models come from
the cache (:mod:`dcplan.cache`; a model is trained and cached on a miss): each row says whether its
model was trained now or loaded, and from which file. Rows: the paper's recipe (``deepcollide``)
with ``--seeds`` training seeds (default 3) per scene, ``deepcollide-plus`` (the recommended
setting), ``deepcollide-fast`` (30,000 samples), ``deepcollide-fast-plus`` and Fastron FK (the authors' setting: gamma 10, beta 100, 3,000
support points, 5,000 updates), with one seed each. Per row: accuracy, TPR, TNR, labelling seconds
(measured when the data are labelled now, else estimated from a fresh 20,000-sample labelling
rate, RATE_SAMPLES), training seconds (recorded in the model file when it was trained), batched microseconds per
configuration on the test set (incl. FK and without), and microseconds per single state checked
through OMPL (``si.isValid``, FK included). Inference runs on ``--infer-threads`` torch threads.

Writes to ``--output`` (default ``results/paper_pareto``): ``rows.csv`` and ``rows.json`` (one row
per setting x scene x seed), ``summary.md`` (means +- std over scenes and seeds, the paper's
figures beside them, the machine, the settings, how long it took) and ``summary.json``, and
``pareto.png`` (error vs inference time, the paper's Figure 4a).

    python benchmarks/paper_pareto.py                 # 3 scenes: recipe x 3 seeds, plus, fast, Fastron
    python benchmarks/paper_pareto.py --quick         # about a minute: demo scene, tiny sizes
    python benchmarks/paper_pareto.py --grid          # the paper's full grids (hours on 2 cores)
    python benchmarks/paper_pareto.py --scenes paper/pareto-1 --dc-set width=128
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcplan.cache import TEST_SEED_OFFSET, cached_model, cached_uniform, dataset_path, provenance
from dcplan.dataset import sample_uniform
from dcplan.files import atomic_write_text
from dcplan.metrics import confusion, inference_timings
from dcplan.models import named_model
from dcplan.models.deepcollide import NAMED_SETTINGS
from dcplan.scene import Scene, load_scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checker_cost import single_state_us  # noqa: E402  (the OMPL single-state timing, one place)

#: The paper's figures for DeepCollide at L=12, beta=1, sigma=1 (mean over the 3 scenes).
PAPER_DC = {"accuracy": 88.0, "tpr": 90.1, "tnr": 82.5, "per_config_us_no_fk": 81.0, "train_s": 18.8}
PAPER_DC_STD = {"accuracy": 1.3, "tpr": 2.0, "tnr": 8.1}
PAPER_DC_NOTE = "inference on a Xeon Gold 5115 CPU, FK excluded; training on an RTX 2080 Ti GPU"
DC_RECOMMENDED = {"L": 12, "beta": 1.0, "sigma": 1.0}
FASTRON_RECOMMENDED = {"gamma": 10.0, "beta": 100.0, "max_support_points": 3000, "max_updates": 5000}
#: Targets of issue 13 (percent, microseconds), checked in summary.md.
TARGETS = {"deepcollide": {"accuracy": 87.5}, "deepcollide-plus": {"accuracy": 91.0, "tpr": 93.0, "budget_s": 300.0,
                                                                    "per_config_us": 15.0},
           "deepcollide-fast-plus": {"accuracy": 88.0, "ompl_single_us": 10.0}}
#: Fresh samples labelled to estimate a cached dataset's labelling time (large enough that the
#: labelling pool's start-up does not dominate).
RATE_SAMPLES = 20_000
#: --quick: sizes and settings small enough for about a minute on 2 cores.
QUICK = {"scenes": ["demo"], "n_train": 1500, "n_test": 400, "seeds": [0, 1],
         "dc": {"epochs": 3, "width": 16}, "fastron": {"max_updates": 200, "max_support_points": 300}}


@dataclass
class Setting:
    name: str  # "deepcollide", a named DeepCollide setting, or "fastron"
    kind: str
    settings: dict[str, Any]
    n_train: int
    seeds: list[int]
    label: str = ""

    def __post_init__(self) -> None:
        if not self.label:
            short = {"max_support_points": "S", "max_updates": "I"}
            given = " ".join(f"{short.get(k, k)}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}"
                             for k, v in self.settings.items())
            self.label = f"{self.name} {given}".strip()


@dataclass
class Row:
    name: str
    model: str
    setting: str
    scene: str
    seed: int
    n_train: int
    n_test: int
    accuracy: float
    tpr: float
    tnr: float
    label_s: float
    label_measured: bool
    train_s: float
    per_config_us: float
    per_config_us_no_fk: float
    fk_us: float
    ompl_single_us: float
    trained_now: bool
    model_file: str
    extra: dict[str, Any] = field(default_factory=dict)


def parse_sets(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        k, sep, v = item.partition("=")
        if not sep:
            raise SystemExit(f"paper_pareto: --dc-set/--fastron-set: expected KEY=VALUE, got {item!r}")
        out[k.strip()] = v.strip()
    return out


def settings_list(args: argparse.Namespace, dc_extra: dict[str, Any], fastron_extra: dict[str, Any]) -> list[Setting]:
    """The rows to run: the paper's recipe (or grid), the named DeepCollide settings, Fastron FK."""
    out: list[Setting] = []
    names = args.models
    if "deepcollide" in names:
        if args.grid:
            for L, beta, sigma in itertools.product((4, 8, 12), (1.0, 2.0, 5.0), (0.5, 1.0, 2.0)):
                out.append(Setting("deepcollide", "deepcollide", {"L": L, "beta": beta, "sigma": sigma, **dc_extra},
                                   args.n_train, args.seeds[:1]))
        else:
            extra = " ".join(f"{k}={v}" for k, v in dc_extra.items())
            out.append(Setting("deepcollide", "deepcollide", dict(dc_extra), args.n_train, list(args.seeds),
                               label=f"deepcollide (paper recipe with {extra})" if extra else "deepcollide (paper recipe)"))
    for name in names:
        if name.startswith("deepcollide-"):
            kind, named = named_model(name)
            # the size the setting is meant for, in proportion to --n-train (the paper's 30,000)
            n = NAMED_SETTINGS[name][1] * args.n_train // NAMED_SETTINGS["deepcollide"][1]
            label = f"{name} " + " ".join(f"{k}={v}" for k, v in {**named, **dc_extra}.items())
            out.append(Setting(name, kind, {**named, **dc_extra}, n, args.seeds[:1], label=label.strip()))
    if "fastron" in names:
        if args.grid:
            for S, I, g, b in itertools.product((3000, 10000, 30000), (5000, 30000), (1.0, 5.0, 10.0), (1.0, 500.0, 1000.0)):
                out.append(Setting("fastron", "fastron", {"gamma": g, "beta": b, "max_support_points": S, "max_updates": I,
                                                          **fastron_extra}, args.n_train, args.seeds[:1]))
        else:
            out.append(Setting("fastron", "fastron", {**FASTRON_RECOMMENDED, **fastron_extra}, args.n_train,
                               args.seeds[:1], label="fastron (authors' setting)"))
    return out


def labelled(scene: Scene, n: int, seed: int, workers: int | None, rates: dict[str, float]) -> tuple[Any, float, bool]:
    """(uniform dataset from the cache, labelling seconds, measured now?). A cached dataset's
    labelling time is estimated from a fresh labelling rate of this scene (RATE_SAMPLES, once;
    the pool's start-up, about a second, is paid once per labelling, as in the estimate)."""
    if dataset_path(scene, n, seed).exists():
        if scene.name not in rates:
            t0 = time.perf_counter()
            sample_uniform(scene, RATE_SAMPLES, seed=999_999, workers=workers)
            rates[scene.name] = RATE_SAMPLES / (time.perf_counter() - t0)
        return cached_uniform(scene, n, seed), n / rates[scene.name], False
    print(f"  labelling {n} uniform samples of {scene.name} (seed {seed}) ...", flush=True)
    t0 = time.perf_counter()
    ds = cached_uniform(scene, n, seed, workers=workers, progress=True)
    seconds = time.perf_counter() - t0
    rates[scene.name] = n / seconds
    return ds, seconds, True


def machine() -> dict[str, Any]:
    import torch

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    return {
        "cpu": cpu,
        "cores": cores,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "load_average_at_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan"),
    }


def run_one(setting: Setting, scene: Scene, seed: int, test: Any, args: argparse.Namespace,
            rates: dict[str, float]) -> Row:
    import torch

    train, label_s, measured = labelled(scene, setting.n_train, 0, args.workers, rates)
    settings = {**setting.settings, "seed": seed}
    if setting.kind == "deepcollide":
        settings.setdefault("threads", args.train_threads)
    model, trained = cached_model(scene, setting.kind, setting.n_train, 0, settings, workers=args.workers,
                                  progress=args.progress)
    print(f"  {setting.label} seed {seed}: {provenance(model)}", flush=True)
    s = model.training_summary_
    c = confusion(model.collides(test.q), test.collides)
    if setting.kind == "deepcollide":
        model.hp.threads = args.infer_threads  # inference threads only (training is done)
    before = torch.get_num_threads()
    torch.set_num_threads(args.infer_threads)
    try:
        t = inference_timings(model, test.q)
        ompl = single_state_us(scene, model, args.single_states, seed)
    finally:
        torch.set_num_threads(before)
    if setting.kind == "deepcollide":
        extra = {"best_epoch": s.get("best_epoch"), "epochs_run": s.get("epochs_run"),
                 "train_threads": s.get("threads")}
    else:
        extra = {"n_support": s.get("n_support"), "iterations": s.get("iterations")}
    return Row(setting.name, setting.kind, setting.label, scene.name, seed, setting.n_train, len(test), c.accuracy,
               c.tpr, c.tnr, label_s, measured, float(s.get("train_seconds", float("nan"))), t["per_config_us"],
               t["per_config_us_no_fk"], t["fk_us"], ompl, trained, model.provenance_["path"], extra)


KEYS = ["name", "model", "setting", "scene", "seed", "n_train", "n_test", "accuracy", "tpr", "tnr", "label_s",
        "label_measured", "train_s", "per_config_us", "per_config_us_no_fk", "fk_us", "ompl_single_us", "trained_now",
        "model_file", "extra"]


def write_rows(rows: list[Row], out: Path) -> None:
    import io

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(KEYS)
    for r in rows:
        w.writerow([json.dumps(r.extra) if k == "extra" else getattr(r, k) for k in KEYS])
    atomic_write_text(out / "rows.csv", buf.getvalue())
    atomic_write_text(out / "rows.json", json.dumps([{k: getattr(r, k) for k in KEYS} for r in rows], indent=1) + "\n")


STATS = ("accuracy", "tpr", "tnr", "label_s", "train_s", "per_config_us", "per_config_us_no_fk", "ompl_single_us")


def aggregate(rows: list[Row]) -> list[dict[str, Any]]:
    """Mean and std over scenes and seeds per setting, in first-seen order."""
    groups: dict[str, list[Row]] = {}
    for r in rows:
        groups.setdefault(r.setting, []).append(r)
    out = []
    for label, rs in groups.items():
        agg: dict[str, Any] = {"setting": label, "name": rs[0].name, "model": rs[0].model, "runs": len(rs),
                               "scenes": len({r.scene for r in rs}), "seeds": sorted({r.seed for r in rs}),
                               "n_train": rs[0].n_train, "trained_now": sum(r.trained_now for r in rs)}
        for k in STATS:
            v = np.array([getattr(r, k) for r in rs], dtype=float)
            agg[k], agg[k + "_std"] = float(v.mean()), float(v.std())
        agg["budget_s"] = agg["label_s"] + agg["train_s"]  # labelling + training per scene
        out.append(agg)
    return out


def verdicts(aggs: list[dict[str, Any]]) -> list[str]:
    """One line per target of issue 13 that these rows can check: value, target, met or missed by how much,
    named by the row's setting label (which says when ``--dc-set`` changed the paper's recipe)."""
    lines = []
    for a in aggs:
        for key, goal in TARGETS.get(a["name"], {}).items():
            v = a[key] * (100 if key in ("accuracy", "tpr") else 1)
            upper = key in ("budget_s", "per_config_us", "ompl_single_us")
            ok = v <= goal if upper else v >= goal
            unit = " %" if key in ("accuracy", "tpr") else (" s" if key == "budget_s" else " us")
            miss = "" if ok else f" (missed by {abs(v - goal):.2f}{unit})"
            lines.append(f"- {a['setting']}: {key} {v:.2f}{unit} {'<=' if upper else '>='} {goal:g}{unit}: "
                         f"{'met' if ok else 'NOT met'}{miss}")
    return lines


def markdown(rows: list[Row], aggs: list[dict[str, Any]], info: dict[str, Any], args: argparse.Namespace,
             seconds: float) -> str:
    pct = lambda x: f"{100 * x:.1f}"  # noqa: E731
    lines = [
        "# DeepCollide (paper recipe, recommended, fast) and Fastron FK on the paper's pareto scenes",
        "",
        f"Scenes: {', '.join(args.scenes)}; uniform training samples (data seed 0; DeepCollide: 95 % fit / 5 % "
        f"validation) of the size in the table, {args.n_test} uniform test samples (seed {TEST_SEED_OFFSET}), ground "
        f"truth PyBullet. Paper recipe: training seeds {', '.join(map(str, args.seeds))}; the other rows seed "
        f"{args.seeds[0]}.",
        f"Machine: {info['cpu']}, {info['cores']} cores shared with other work (load average "
        f"{info['load_average_at_start']:.1f} at start: timings are noisy), torch {info['torch']}, numpy "
        f"{info['numpy']}, CPU only, {info['date_utc']} UTC. This run took {seconds:.0f} s.",
        (f"Labelling s: measured when labelled now, else (marked ~) estimated from a fresh {RATE_SAMPLES:,}-sample labelling "
         f"rate on {args.workers or 'all'} workers. Training s: recorded in the model file when it was trained "
         f"(threads in the notes). Inference on {args.infer_threads} torch thread(s): batched = per configuration "
         f"on the whole test batch ({args.n_test}), incl. FK and without; OMPL single = `si.isValid` one state at a "
         f"time through OMPL over {args.single_states} distinct uniform states, FK included."),
        "",
        "## Mean over scenes and seeds (+- std), with the paper's figures",
        "",
        "| setting | train n | runs | acc % | TPR % | TNR % | label s | train s | label+train s | us/cfg incl. FK "
        "| us/cfg no FK | OMPL single us |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for a in aggs:
        def f(k: str, scale: float = 1.0, digits: int = 1, a: dict[str, Any] = a) -> str:
            return f"{scale * a[k]:.{digits}f} +- {scale * a[k + '_std']:.{digits}f}"

        lines.append(f"| {a['setting']} | {a['n_train']} | {a['runs']} | {f('accuracy', 100, 2)} | {f('tpr', 100)} | "
                     f"{f('tnr', 100)} | {a['label_s']:.0f} | {a['train_s']:.0f} | {a['budget_s']:.0f} | "
                     f"{f('per_config_us', digits=2)} | {f('per_config_us_no_fk', digits=2)} | {f('ompl_single_us')} |")
        if a["name"] == "deepcollide" and not args.grid:
            p, sd = PAPER_DC, PAPER_DC_STD
            lines.append(f"| *paper* (L=12 beta=1 sigma=1) | 30000 | 3 scenes | {p['accuracy']} +- {sd['accuracy']} | "
                         f"{p['tpr']} +- {sd['tpr']} | {p['tnr']} +- {sd['tnr']} | - | {p['train_s']} (GPU) | - | - | "
                         f"{p['per_config_us_no_fk']} +- 92 | - |")
    lines += ["", f"Paper figures: {PAPER_DC_NOTE}; Fastron FK is plotted only (Fig. 4), no numbers in the text.", "",
              "## Targets (issue 13)", "", *(verdicts(aggs) or ["- (no row of a targeted setting)"]), "",
              "## Per scene and seed", "",
              "| setting | scene | seed | acc % | TPR % | TNR % | label s | train s | us/cfg incl. FK | OMPL single us "
              "| model | notes |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        note = ", ".join(f"{k}={v}" for k, v in r.extra.items())
        where = f"{'trained now' if r.trained_now else 'loaded'}: `{Path(r.model_file).name}`"
        lines.append(f"| {r.setting} | {r.scene} | {r.seed} | {pct(r.accuracy)} | {pct(r.tpr)} | {pct(r.tnr)} | "
                     f"{'' if r.label_measured else '~'}{r.label_s:.1f} | {r.train_s:.1f} | {r.per_config_us:.2f} | "
                     f"{r.ompl_single_us:.1f} | {where} | {note} |")
    return "\n".join(lines) + "\n"


def plot(aggs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for a in aggs:
        ax.errorbar(a["per_config_us_no_fk"] * 1e-6, 1 - a["accuracy"], xerr=a["per_config_us_no_fk_std"] * 1e-6,
                    yerr=a["accuracy_std"], fmt="x" if a["model"] == "fastron" else "o", label=a["setting"], capsize=2)
    ax.plot([PAPER_DC["per_config_us_no_fk"] * 1e-6], [1 - PAPER_DC["accuracy"] / 100], "*", color="black",
            markersize=12, label="DeepCollide L=12 b=1 s=1 (paper)")
    ax.set_xscale("log")
    ax.set_xlabel("inference time per configuration [s] (batched, FK excluded)")
    ax.set_ylabel("error (1 - accuracy)")
    ax.set_title("Error vs inference time, pareto scenes (mean +- std)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper/pareto-0", "paper/pareto-1", "paper/pareto-2"],
                    help="scene names or files")
    ap.add_argument("--n-train", type=int, default=30000, help="uniform training samples per scene (paper: 30000)")
    ap.add_argument("--n-test", type=int, default=5000, help="uniform test samples per scene")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds of the paper's recipe")
    ap.add_argument("--models", default="deepcollide,deepcollide-plus,deepcollide-fast,deepcollide-fast-plus,fastron",
                    help="comma-separated: deepcollide, " + ", ".join(n for n in NAMED_SETTINGS if n != "deepcollide")
                    + ", fastron")
    ap.add_argument("--grid", action="store_true", help="the paper's full grids (27 DeepCollide, 54 Fastron settings)")
    ap.add_argument("--dc-set", action="append", metavar="KEY=VALUE",
                    help="extra DeepCollide setting for every DeepCollide row (repeatable), e.g. width=128")
    ap.add_argument("--fastron-set", action="append", metavar="KEY=VALUE", help="extra Fastron setting (repeatable)")
    ap.add_argument("--workers", type=int, default=None, help="labelling processes (default: all cores)")
    ap.add_argument("--train-threads", type=int, default=1,
                    help="DeepCollide training threads (default 1: faster than 2 on a busy machine; part of the "
                         "model's settings, so of its cache key)")
    ap.add_argument("--infer-threads", type=int, default=1, help="torch threads for inference timings (default 1)")
    ap.add_argument("--single-states", type=int, default=2000, help="distinct states for the OMPL single-state timing")
    ap.add_argument("--quick", action="store_true", help="about a minute: demo scene, tiny sizes and networks")
    ap.add_argument("-o", "--output", type=Path, default=Path("results/paper_pareto"), help="output folder")
    ap.add_argument("--progress", action="store_true", help="show training progress bars")
    args = ap.parse_args(argv)
    args.models = [m.strip() for m in args.models.split(",") if m.strip()]
    valid = set(NAMED_SETTINGS) | {"fastron"}
    bad = sorted(set(args.models) - valid)
    if bad:
        ap.error(f"--models: unknown {', '.join(bad)}; valid: {', '.join(sorted(valid))}")
    dc_extra: dict[str, Any] = parse_sets(args.dc_set)
    fastron_extra: dict[str, Any] = parse_sets(args.fastron_set)
    if args.quick:
        args.scenes, args.n_train, args.n_test, args.seeds = QUICK["scenes"], QUICK["n_train"], QUICK["n_test"], QUICK["seeds"]
        args.single_states = 300
        dc_extra, fastron_extra = {**QUICK["dc"], **dc_extra}, {**QUICK["fastron"], **fastron_extra}
        os.environ.setdefault("DCPLAN_CACHE", str(args.output / "cache"))  # tiny models stay out of the real cache
    settings = settings_list(args, dc_extra, fastron_extra)
    args.output.mkdir(parents=True, exist_ok=True)
    info = machine()
    print(f"machine: {info}", flush=True)
    t_start = time.perf_counter()
    rows: list[Row] = []
    rates: dict[str, float] = {}
    for name in args.scenes:
        scene = load_scene(name)
        test = cached_uniform(scene, args.n_test, TEST_SEED_OFFSET, workers=args.workers)
        print(f"{scene.name}: test occupancy {100 * test.occupancy:.1f} %", flush=True)
        for s in settings:
            for seed in s.seeds:
                r = run_one(s, scene, seed, test, args, rates)
                rows.append(r)
                print(f"  {r.setting:<40} seed {seed}: acc {100 * r.accuracy:5.2f} %  TPR {100 * r.tpr:5.1f} %  "
                      f"TNR {100 * r.tnr:5.1f} %  label {r.label_s:5.1f} s  train {r.train_s:6.1f} s  "
                      f"{r.per_config_us:6.2f} us/cfg incl. FK  OMPL single {r.ompl_single_us:6.1f} us  {r.extra}",
                      flush=True)
                write_rows(rows, args.output)  # after every row: a long run keeps what it has
    seconds = time.perf_counter() - t_start
    aggs = aggregate(rows)
    md = markdown(rows, aggs, info, args, seconds)
    atomic_write_text(args.output / "summary.md", md)
    atomic_write_text(args.output / "summary.json", json.dumps(
        {"machine": info, "seconds": seconds, "settings": [s.__dict__ for s in settings], "mean": aggs,
         "targets": verdicts(aggs), "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}},
        indent=1) + "\n")
    plot(aggs, args.output / "pareto.png")
    print(md)
    print(f"wrote {args.output}/rows.csv, rows.json, summary.md, summary.json, pareto.png ({seconds:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
