"""Figures and REPORT.md from a sweep folder's rows, with the paper's numbers beside ours."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DcplanError
from ..files import atomic_write_text
from ..readers import FileFormatError, load_json
from .runner import read_rows

#: The paper's headline figures (facts section 1): 3 arms, 25 obstacles, 30k/5k samples.
PAPER = {
    "deepcollide": {"accuracy": 0.880, "tpr": 0.901, "tnr": 0.825, "infer_us_no_fk": 81.0, "train_s": 18.8},
}
PAPER_NOTE = (
    "Paper (recommended DeepCollide L=12, beta=1, sigma=1 on its 3 pareto scenes, 30k/5k samples): "
    "accuracy 88.0 %, TPR 90.1 %, TNR 82.5 %, 81 us per inference (CPU, batch 5,000, FK excluded), "
    "18.8 s training on an RTX 2080 Ti GPU. The paper's other figures are plots without tabulated values; "
    "its claims: DeepCollide inference flat in training-set size and nearly flat in DoF, training linear in "
    "training-set size; Fastron FK inference linear and training near-quadratic in set size."
)
METRICS = [("accuracy", "accuracy"), ("tpr", "TPR"), ("tnr", "TNR"),
           ("train_s", "train time (s)"), ("infer_us", "inference incl. FK (us/config)")]
AXIS_LABEL = {"dof": "DoF", "obstacles": "obstacles", "train_size": "training samples", "pareto": "scene"}


def _x(row: dict[str, Any], axis: str) -> Any:
    return row["scene"] if axis == "pareto" else row[axis]


def _groups(rows: list[dict[str, Any]], axis: str) -> dict[tuple[str, str], dict[Any, list[dict[str, Any]]]]:
    """(model, series) -> x -> rows; the series splits the density sweep by arrangement."""
    out: dict[tuple[str, str], dict[Any, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        series = r.get("arrangement", "") if axis == "obstacles" else ""
        out[(r["model"], series)][_x(r, axis)].append(r)
    return out


def _stats(values: list[float]) -> tuple[float, float, float]:
    a = np.asarray(values, dtype=float)
    return float(np.median(a)), float(np.percentile(a, 25)), float(np.percentile(a, 75))


def _majority(rows: list[dict[str, Any]]) -> float:
    """Accuracy of always answering the test set's majority label (mean over the rows' test sets)."""
    return float(np.mean([max(r["test_occupancy"], 1 - r["test_occupancy"]) for r in rows]))


def _selects_on_validation(rows: list[dict[str, Any]]) -> bool:
    """Rows carry a validation split (:data:`dcplan.sweep.task.VALIDATION_HALF`); older rows do not."""
    return all("validation_accuracy" in r and "heldout_accuracy" in r for r in rows)


def _best(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The best setting among ``rows``: highest accuracy on the validation half of the test set
    (rows written before the split existed: on the whole test set, which the report then says)."""
    key = "validation_accuracy" if _selects_on_validation(rows) else "accuracy"
    return max(rows, key=lambda r: r[key])


def _best_value(rows: list[dict[str, Any]], key: str = "accuracy") -> float:
    """``key`` of the best setting, scored on the held-out half (never the half that selected it)."""
    row = _best(rows)
    held = f"heldout_{key}"
    return float(row[held]) if _selects_on_validation(rows) and held in row else float(row[key])


def _plots(rows: list[dict[str, Any]], axis: str, out: Path, title: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    if axis == "pareto":
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for model, marker in (("deepcollide", "o"), ("fastron", "s")):
            sel = [r for r in rows if r["model"] == model]
            if sel:
                ax.scatter([r["infer_us_no_fk"] for r in sel], [100 * (1 - r["accuracy"]) for r in sel],
                           marker=marker, label=f"{model} (ours, FK excluded)", alpha=0.8)
        ax.scatter([PAPER["deepcollide"]["infer_us_no_fk"]], [100 * (1 - PAPER["deepcollide"]["accuracy"])],
                   marker="*", s=200, c="k", label="DeepCollide (paper)")
        ax.set_xscale("log")
        ax.set_xlabel("inference time per configuration (us, batch of the test set, FK excluded)")
        ax.set_ylabel("error (%)")
        ax.set_title(title)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "pareto.png", dpi=120)
        plt.close(fig)
        return ["pareto.png"]
    groups = _groups(rows, axis)
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4 * len(METRICS), 3.6))
    for ax, (key, label) in zip(axes, METRICS):
        for (model, series), by_x in sorted(groups.items()):
            xs = sorted(by_x)
            med = np.array([_stats([r[key] for r in by_x[x]]) for x in xs])
            best = [_best_value(by_x[x], key) for x in xs]
            scale = 100.0 if key in ("accuracy", "tpr", "tnr") else 1.0
            name = f"{model}{' ' + series if series else ''}"
            line = ax.plot(xs, scale * med[:, 0], marker="o", label=f"{name} median")[0]
            ax.fill_between(xs, scale * med[:, 1], scale * med[:, 2], color=line.get_color(), alpha=0.2)
            ax.plot(xs, scale * np.array(best), ls="--", color=line.get_color(), label=f"{name} best")
        ax.set_xlabel(AXIS_LABEL[axis])
        ax.set_ylabel(label + (" (%)" if key in ("accuracy", "tpr", "tnr") else ""))
        if axis == "train_size":
            ax.set_xscale("log")
        if key in ("train_s", "infer_us"):
            ax.set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    name = f"{axis}.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    files.append(name)
    return files


def _pct(v: float) -> str:
    return f"{100 * v:.1f}"


def _table(rows: list[dict[str, Any]], axis: str) -> list[str]:
    lines = [
        f"| model | {AXIS_LABEL[axis]} | series | runs | majority-class % | best acc % (held-out half) | median acc % [IQR] | median TPR % "
        "| median TNR % | median train s | median infer us (incl. FK) | median infer us (no FK) |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for (model, series), by_x in sorted(_groups(rows, axis).items()):
        for x in sorted(by_x):
            rs = by_x[x]
            m, lo, hi = _stats([r["accuracy"] for r in rs])
            lines.append(
                f"| {model} | {x} | {series or '-'} | {len(rs)} | {_pct(_majority(rs))} | {_pct(_best_value(rs))} "
                f"| {_pct(m)} [{_pct(lo)}-{_pct(hi)}] "
                f"| {_pct(_stats([r['tpr'] for r in rs])[0])} | {_pct(_stats([r['tnr'] for r in rs])[0])} "
                f"| {_stats([r['train_s'] for r in rs])[0]:.1f} | {_stats([r['infer_us'] for r in rs])[0]:.1f} "
                f"| {_stats([r['infer_us_no_fk'] for r in rs])[0]:.1f} |"
            )
    return lines


def _findings(rows: list[dict[str, Any]], axis: str) -> list[str]:
    """Plain statements of the targets and claims this sweep can check, with the numbers."""
    out = []
    dc = [r for r in rows if r["model"] == "deepcollide"]
    fa = [r for r in rows if r["model"] == "fastron"]
    if axis == "train_size":
        for name, sel in (("DeepCollide", dc), ("Fastron FK", fa)):
            by = defaultdict(list)
            for r in sel:
                by[r["train_size"]].append(r)
            sizes = sorted(by)
            if len(sizes) >= 2:
                inf = {n: _stats([r["infer_us"] for r in by[n]])[0] for n in sizes}
                tr = {n: _stats([r["train_s"] for r in by[n]])[0] for n in sizes}
                big = [n for n in sizes if n >= 1000] or sizes
                slope = float(np.polyfit(np.log10(big), np.log10([tr[n] for n in big]), 1)[0]) if len(big) >= 2 else math.nan
                out.append(f"- {name}: inference {inf[sizes[0]]:.1f} us at {sizes[0]} -> {inf[sizes[-1]]:.1f} us at {sizes[-1]} "
                           f"samples ({inf[sizes[-1]] / inf[sizes[0]]:.2f}x); training log-log slope {slope:.2f} over sizes {big}.")
                if name == "DeepCollide" and 1000 in inf and 100000 in inf:
                    ratio = inf[100000] / inf[1000]
                    out.append(f"  - target: 1e5 model within 1.2x of the 1e3 model: {ratio:.2f}x, {'met' if ratio <= 1.2 else 'NOT met'}.")
    if axis == "dof" and dc and fa:
        for d in sorted({r["dof"] for r in rows}):
            dc_d, fa_d = [r for r in dc if r["dof"] == d], [r for r in fa if r["dof"] == d]
            a = _best_value(dc_d) if dc_d else math.nan
            best_fa = _best(fa_d) if fa_d else None
            b = _best_value(fa_d) if fa_d else math.nan
            verdict = "met" if a >= b else "NOT met (worse than Fastron FK)"
            maj = _majority([r for r in rows if r["dof"] == d])
            trivial = " (Fastron FK's best answers 'collision' almost always: TNR {:.1f} %)".format(100 * best_fa["tnr"]) \
                if best_fa and best_fa["tnr"] < 0.05 else ""
            out.append(f"- {d} DoF: DeepCollide best {_pct(a)} % vs Fastron FK best {_pct(b)} %, majority class "
                       f"{_pct(maj)} %: {verdict}{trivial}.")
    plus = [r for r in rows if r["model"] == "deepcollide-plus"]
    if axis == "dof" and plus:
        for d in sorted({r["dof"] for r in plus}):
            a = _best_value([r for r in plus if r["dof"] == d])
            maj = _majority([r for r in plus if r["dof"] == d])
            verdict = "met" if a - maj >= 0.03 else "NOT met"
            out.append(f"- {d} DoF: deepcollide-plus {_pct(a)} % vs majority class {_pct(maj)} % "
                       f"({100 * (a - maj):+.1f} points; target >= +3): {verdict}.")
    if axis == "pareto" and dc:
        rec = [r for r in dc if r["setting"].get("L") == 12 and float(r["setting"].get("beta", 1)) == 1 and float(r["setting"].get("sigma", 1)) == 1]
        if rec:
            acc = float(np.mean([r["accuracy"] for r in rec]))
            tpr = float(np.mean([r["tpr"] for r in rec]))
            n = sorted({r["train_size"] for r in rec})
            worse = "worse than" if acc < PAPER["deepcollide"]["accuracy"] else "at or above"
            out.append(f"- DeepCollide L=12, beta=1, sigma=1: mean accuracy {_pct(acc)} % (paper 88.0 %, {worse} the paper), "
                       f"TPR {_pct(tpr)} % (paper 90.1 %), trained on {n} samples (paper: 30,000).")
    return out


def _read_meta(path: Path) -> tuple[dict[str, Any], set[str]]:
    """The spec and the task ids of a sweep folder's ``sweep.json``; DcplanError naming the file."""
    try:
        meta = load_json(path, "JSON sweep.json")
    except (OSError, FileFormatError) as exc:
        detail = exc.detail if isinstance(exc, FileFormatError) else f"cannot read ({exc.strerror})"
        raise DcplanError(f"{path}: {detail}") from None
    spec = meta.get("spec") if isinstance(meta, dict) else None
    tasks = meta.get("tasks") if isinstance(meta, dict) else None
    need = {"name": str, "profile": str, "axis": str, "description": str, "scenes": list, "train_sizes": list,
            "test_size": int, "data_seed": int, "threads": int}
    if not isinstance(spec, dict) or not all(isinstance(spec.get(k), t) for k, t in need.items()) \
            or spec["axis"] not in AXIS_LABEL:
        raise DcplanError(f"{path}: spec: expected an object with {', '.join(need)} (written by dcplan sweep)")
    if not isinstance(tasks, list) or not all(isinstance(t, dict) and isinstance(t.get("id"), str) for t in tasks):
        raise DcplanError(f"{path}: tasks: expected a list of objects with an id (written by dcplan sweep)")
    return spec, {t["id"] for t in tasks}


def make_report(out_dir: str | Path) -> Path:
    """Draw the figures and write ``out_dir/REPORT.md``; return its path."""
    out = Path(out_dir)
    meta_path = out / "sweep.json"
    if not meta_path.exists():
        raise DcplanError(f"{out}: not a sweep folder (no sweep.json); run `dcplan sweep SPEC -o {out}` first")
    spec, ids = _read_meta(meta_path)
    rows = [r for r in read_rows(out) if r["task"] in ids]
    if not rows:
        raise DcplanError(f"{out}: no finished rows yet in rows.jsonl")
    axis = spec["axis"]
    title = f"{spec['name']} sweep ({spec['profile']} profile)"
    figures = _plots(rows, axis, out, title)
    machine = sorted({r.get("host", "?") for r in rows})
    lines = [
        f"# {title}",
        "",
        spec.get("description", "").strip(),
        "",
        f"Rows: {len(rows)} of {len(ids)} tasks finished. Scenes: {', '.join(spec['scenes'])}. Training sizes: "
        f"{spec['train_sizes']}; test size {spec['test_size']}; data seed {spec['data_seed']} (test seed +1000); "
        f"{spec['threads']} torch thread(s) per task; executors: {sorted({r.get('executor', '?') for r in rows})}; "
        f"hosts: {machine}. Inference times are per configuration on the whole test batch; 'incl. FK' counts our "
        "batched forward kinematics, 'no FK' starts from precomputed features (as the paper measures). "
        "Median and interquartile range are over settings, seeds and scenes at each point; "
        + ("'best' is the setting with the highest accuracy on the first half of each test set (validation), "
           "shown with its accuracy on the second half (held out), so that no best figure is selected on the data "
           "it is scored on." if _selects_on_validation(rows) else
           "'best' is the setting with the highest test accuracy (these rows predate the validation split, so the "
           "best figures are selected on the test set and read optimistic; rerun the sweep to split)."),
        "",
        "## Paper",
        "",
        PAPER_NOTE,
        "",
        "## Findings",
        "",
        *(_findings(rows, axis) or ["- (nothing this sweep can check against a target)"]),
        "",
        "## Table",
        "",
        *_table(rows, axis),
        "",
        "## Figures",
        "",
        *[f"![{f}]({f})" for f in figures],
        "",
    ]
    path = out / "REPORT.md"
    atomic_write_text(path, "\n".join(lines))
    return path
