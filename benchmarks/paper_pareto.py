"""DeepCollide vs Fastron FK on the paper's pareto scenes (facts sections 1, 5, 6).

For each scene (default ``paper/pareto-0..2``): 30,000 uniform training samples and 5,000
uniform test samples (labelled by ground truth, cached under ``--cache``), then every model
setting is trained and measured: accuracy, TPR, TNR, training seconds, per-configuration
inference microseconds on the whole test batch with and without FK, and single-configuration
latency (``score_one``, FK included). Defaults: DeepCollide at the paper's recommended setting
(L=12, beta=1, sigma=1, width 256) and Fastron FK at the authors' example setting (gamma 10,
beta 100, 3000 support points, 5000 updates). ``--grid`` runs the paper's grids (27 DeepCollide
settings, 54 Fastron settings).

Writes to ``--output`` (default ``results/paper_pareto``): ``rows.csv`` (one row per model
setting x scene), ``summary.md`` (means over scenes with the paper's figures beside ours, the
settings and the machine) and ``pareto.png`` (error vs inference time, the paper's Figure 4a).

    python benchmarks/paper_pareto.py                 # recommended settings, 3 scenes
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

from dcplan.dataset import Dataset, sample_uniform
from dcplan.errors import DatasetError
from dcplan.metrics import confusion, inference_timings
from dcplan.models import train_model
from dcplan.scene import Scene, load_scene

#: The paper's figures for DeepCollide at L=12, beta=1, sigma=1 (mean over the 3 scenes).
PAPER_DC = {"accuracy": 88.0, "tpr": 90.1, "tnr": 82.5, "per_config_us_no_fk": 81.0, "train_s": 18.8}
PAPER_DC_NOTE = "inference on a Xeon Gold 5115 CPU, FK excluded; training on an RTX 2080 Ti GPU"
DC_RECOMMENDED = {"L": 12, "beta": 1.0, "sigma": 1.0}
FASTRON_RECOMMENDED = {"gamma": 10.0, "beta": 100.0, "max_support_points": 3000, "max_updates": 5000}


@dataclass
class Setting:
    kind: str
    settings: dict[str, Any]
    label: str = ""
    recommended: bool = False

    def __post_init__(self) -> None:
        if not self.label:
            short = {"max_support_points": "S", "max_updates": "I"}
            self.label = self.kind + " " + " ".join(f"{short.get(k, k)}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}"
                                                    for k, v in self.settings.items())


@dataclass
class Row:
    model: str
    setting: str
    recommended: bool
    scene: str
    n_train: int
    n_test: int
    accuracy: float
    tpr: float
    tnr: float
    train_s: float
    per_config_us: float
    per_config_us_no_fk: float
    fk_us: float
    single_us: float
    extra: dict[str, Any] = field(default_factory=dict)


def parse_sets(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        k, sep, v = item.partition("=")
        if not sep:
            raise SystemExit(f"paper_pareto: expected KEY=VALUE, got {item!r}")
        out[k.strip()] = v.strip()
    return out


def settings_list(grid: bool, models: list[str], dc_extra: dict[str, str], fastron_extra: dict[str, str]) -> list[Setting]:
    out: list[Setting] = []
    if "deepcollide" in models:
        if grid:
            for L, beta, sigma in itertools.product((4, 8, 12), (1.0, 2.0, 5.0), (0.5, 1.0, 2.0)):
                s = {"L": L, "beta": beta, "sigma": sigma}
                out.append(Setting("deepcollide", {**s, **dc_extra}, recommended=(s == DC_RECOMMENDED)))
        else:
            out.append(Setting("deepcollide", {**DC_RECOMMENDED, **dc_extra}, recommended=True))
    if "fastron" in models:
        if grid:
            for S, I, g, b in itertools.product((3000, 10000, 30000), (5000, 30000), (1.0, 5.0, 10.0), (1.0, 500.0, 1000.0)):
                s = {"gamma": g, "beta": b, "max_support_points": S, "max_updates": I}
                out.append(Setting("fastron", {**s, **fastron_extra}))
            out.append(Setting("fastron", {**FASTRON_RECOMMENDED, **fastron_extra}, recommended=True))
        else:
            out.append(Setting("fastron", {**FASTRON_RECOMMENDED, **fastron_extra}, recommended=True))
    return out


def cached_dataset(scene: Scene, n: int, seed: int, cache: Path, workers: int | None) -> Dataset:
    """Uniform labelled samples of ``scene``, from ``cache`` when present (fingerprint-checked)."""
    path = cache / f"{Path(scene.name).name}-uniform-{n}-seed{seed}.npz"
    if path.exists():
        try:
            ds = Dataset.load(path, scene)
            if len(ds) == n:
                return ds
        except DatasetError:
            pass
    print(f"  labelling {n} uniform samples of {scene.name} (seed {seed}) -> {path}", flush=True)
    ds = sample_uniform(scene, n, seed=seed, workers=workers, progress=True)
    ds.save(path)
    return ds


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
        "torch_threads": torch.get_num_threads(),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "load_average_at_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan"),
    }


def run_one(setting: Setting, scene: Scene, train: Dataset, test: Dataset, seed: int, progress: bool,
            save_dir: Path | None = None) -> Row:
    t0 = time.perf_counter()
    settings = {**setting.settings, "seed": seed}
    model = train_model(setting.kind, scene, train, settings, progress=progress)
    train_s = time.perf_counter() - t0
    if save_dir is not None:
        save_dir.mkdir(parents=True, exist_ok=True)
        name = f"{Path(scene.name).name}-{setting.label.replace(' ', '_').replace('=', '')}.safetensors"
        model.save(save_dir / name)
    c = confusion(model.collides(test.q), test.collides)
    t = inference_timings(model, test.q)
    s = model.training_summary_
    if setting.kind == "deepcollide":
        extra = {"best_epoch": s["best_epoch"], "epochs_run": s["epochs_run"],
                 "best_validation_accuracy": s["best_validation_accuracy"]}
    else:
        extra = {"n_support": s["n_support"], "iterations": s["iterations"], "stop_reason": s["stop_reason"]}
    return Row(setting.kind, setting.label, setting.recommended, scene.name, len(train), len(test),
               c.accuracy, c.tpr, c.tnr, train_s, t["per_config_us"], t["per_config_us_no_fk"], t["fk_us"],
               t["single_us"], extra)


def write_csv(rows: list[Row], path: Path) -> None:
    keys = ["model", "setting", "recommended", "scene", "n_train", "n_test", "accuracy", "tpr", "tnr", "train_s",
            "per_config_us", "per_config_us_no_fk", "fk_us", "single_us", "extra"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([json.dumps(r.extra) if k == "extra" else getattr(r, k) for k in keys])


def aggregate(rows: list[Row]) -> list[dict[str, Any]]:
    """Mean and std over scenes per setting, in first-seen order."""
    groups: dict[str, list[Row]] = {}
    for r in rows:
        groups.setdefault(r.setting, []).append(r)
    out = []
    for label, rs in groups.items():
        agg: dict[str, Any] = {"setting": label, "model": rs[0].model, "recommended": rs[0].recommended, "scenes": len(rs)}
        for k in ("accuracy", "tpr", "tnr", "train_s", "per_config_us", "per_config_us_no_fk", "single_us"):
            v = np.array([getattr(r, k) for r in rs], dtype=float)
            agg[k], agg[k + "_std"] = float(v.mean()), float(v.std())
        out.append(agg)
    return out


def markdown(rows: list[Row], aggs: list[dict[str, Any]], info: dict[str, Any], args: argparse.Namespace) -> str:
    pct = lambda x: f"{100 * x:.1f}"
    lines = [
        "# DeepCollide vs Fastron FK on the paper's pareto scenes",
        "",
        f"Scenes: {', '.join(args.scenes)}; {args.n_train} uniform training samples (DeepCollide: 95 % fit / 5 % "
        f"validation), {args.n_test} uniform test samples, ground truth PyBullet. Seed {args.seed}.",
        f"Machine: {info['cpu']}, {info['cores']} cores (shared with other work; load average "
        f"{info['load_average_at_start']:.1f} at start, so timings are noisy), torch {info['torch']} "
        f"({info['torch_threads']} threads), numpy {info['numpy']}, CPU only, {info['date_utc']} UTC.",
        (f"Inference: per configuration on the whole test batch (batch {args.n_test}), incl. FK and "
         "without FK (features precomputed); single = `score_one` one configuration at a time, FK "
         "included. Training seconds include FK of the training set."),
        "",
        "## Per scene",
        "",
        "| model | setting | scene | acc % | TPR % | TNR % | train s | us/cfg incl. FK | us/cfg no FK | single us | notes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        note = ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in r.extra.items())
        lines.append(f"| {r.model} | {r.setting} | {r.scene} | {pct(r.accuracy)} | {pct(r.tpr)} | {pct(r.tnr)} | "
                     f"{r.train_s:.1f} | {r.per_config_us:.2f} | {r.per_config_us_no_fk:.2f} | {r.single_us:.1f} | {note} |")
    lines += [
        "",
        "## Mean over scenes (+- std), with the paper's figures",
        "",
        "| model | setting | acc % | TPR % | TNR % | train s | us/cfg incl. FK | us/cfg no FK | single us |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in aggs:
        def f(k: str, scale: float = 1.0, digits: int = 1, a: dict[str, Any] = a) -> str:
            return f"{scale * a[k]:.{digits}f} +- {scale * a[k + '_std']:.{digits}f}"

        mark = " (recommended)" if a["recommended"] else ""
        lines.append(f"| {a['model']} | {a['setting']}{mark} | {f('accuracy', 100)} | {f('tpr', 100)} | {f('tnr', 100)} | "
                     f"{f('train_s')} | {f('per_config_us', digits=2)} | {f('per_config_us_no_fk', digits=2)} | {f('single_us')} |")
        if a["model"] == "deepcollide" and a["recommended"]:
            p = PAPER_DC
            lines.append(f"| *paper* | deepcollide L=12 beta=1 sigma=1 | {p['accuracy']} +- 1.3 | {p['tpr']} +- 2.0 | "
                         f"{p['tnr']} +- 8.1 | {p['train_s']} +- 0.8 (GPU) | - | {p['per_config_us_no_fk']} +- 92 | - |")
        if a["model"] == "fastron" and a["recommended"]:
            lines.append("| *paper* | fastron FK | plotted only (Fig. 4), no numbers in the text | | | | | | |")
    lines += ["", f"Paper figures: {PAPER_DC_NOTE}.", ""]
    return "\n".join(lines)


def plot(aggs: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    style = {"deepcollide": ("o", "tab:green", "DeepCollide (ours)"), "fastron": ("x", "tab:red", "Fastron FK (ours)")}
    seen = set()
    for a in aggs:
        m, c, lab = style[a["model"]]
        ax.errorbar(a["per_config_us_no_fk"] * 1e-6, 1 - a["accuracy"], xerr=a["per_config_us_no_fk_std"] * 1e-6,
                    yerr=a["accuracy_std"], fmt=m, color=c, label=None if a["model"] in seen else lab, capsize=2)
        seen.add(a["model"])
    ax.plot([PAPER_DC["per_config_us_no_fk"] * 1e-6], [1 - PAPER_DC["accuracy"] / 100], "*", color="black",
            markersize=12, label="DeepCollide L=12 b=1 s=1 (paper)")
    ax.set_xscale("log")
    ax.set_xlabel("inference time per configuration [s] (batched, FK excluded)")
    ax.set_ylabel("error (1 - accuracy)")
    ax.set_title("Error vs inference time, pareto scenes (mean +- std over scenes)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper/pareto-0", "paper/pareto-1", "paper/pareto-2"],
                    help="scene names or files")
    ap.add_argument("--n-train", type=int, default=30000, help="uniform training samples per scene")
    ap.add_argument("--n-test", type=int, default=5000, help="uniform test samples per scene")
    ap.add_argument("--models", default="deepcollide,fastron", help="comma-separated: deepcollide, fastron")
    ap.add_argument("--grid", action="store_true", help="the paper's full grids (27 DeepCollide, 54 Fastron settings)")
    ap.add_argument("--dc-set", action="append", metavar="KEY=VALUE", help="extra DeepCollide setting (repeatable), e.g. width=128")
    ap.add_argument("--fastron-set", action="append", metavar="KEY=VALUE", help="extra Fastron setting (repeatable)")
    ap.add_argument("--seed", type=int, default=0, help="training seed (datasets: train seed 0, test seed 1)")
    ap.add_argument("--workers", type=int, default=None, help="labelling processes (default: all cores)")
    ap.add_argument("--cache", type=Path, default=Path(".dcplan-cache/datasets"), help="dataset cache folder")
    ap.add_argument("-o", "--output", type=Path, default=Path("results/paper_pareto"), help="output folder")
    ap.add_argument("--progress", action="store_true", help="show training progress bars")
    ap.add_argument("--save-models", action="store_true", help="also write every model to OUTPUT/models/")
    args = ap.parse_args(argv)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    bad = sorted(set(models) - {"deepcollide", "fastron"})
    if bad:
        ap.error(f"--models: unknown {', '.join(bad)}; valid: deepcollide, fastron")
    settings = settings_list(args.grid, models, parse_sets(args.dc_set), parse_sets(args.fastron_set))
    args.output.mkdir(parents=True, exist_ok=True)
    args.cache.mkdir(parents=True, exist_ok=True)
    info = machine()
    print(f"machine: {info}", flush=True)
    rows: list[Row] = []
    for name in args.scenes:
        scene = load_scene(name)
        train = cached_dataset(scene, args.n_train, 0, args.cache, args.workers)
        test = cached_dataset(scene, args.n_test, 1, args.cache, args.workers)
        print(f"{scene.name}: occupancy train {100 * train.occupancy:.1f} %, test {100 * test.occupancy:.1f} %", flush=True)
        for s in settings:
            r = run_one(s, scene, train, test, args.seed, args.progress,
                        args.output / "models" if args.save_models else None)
            rows.append(r)
            print(f"  {r.setting:<50} acc {100 * r.accuracy:5.1f} %  TPR {100 * r.tpr:5.1f} %  TNR {100 * r.tnr:5.1f} %  "
                  f"train {r.train_s:6.1f} s  {r.per_config_us:7.2f} us/cfg incl. FK  {r.per_config_us_no_fk:7.2f} no FK  "
                  f"single {r.single_us:7.1f} us  {r.extra}", flush=True)
            write_csv(rows, args.output / "rows.csv")  # after every row: a long run keeps what it has
    aggs = aggregate(rows)
    md = markdown(rows, aggs, info, args)
    (args.output / "summary.md").write_text(md)
    (args.output / "summary.json").write_text(json.dumps({"machine": info, "settings": [s.__dict__ for s in settings],
                                                          "mean": aggs}, indent=1))
    plot(aggs, args.output / "pareto.png")
    print(md)
    print(f"wrote {args.output}/rows.csv, summary.md, summary.json, pareto.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
