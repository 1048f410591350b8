"""DeepCollide's early-stopping rule: patience P against none (the whole cosine schedule).

The paper trains "to a maximum of 50 epochs, subject to early stopping" and names no patience.
Training is deterministic for a seed and thread count, so a run with patience P is the first
epochs of the run without early stopping, up to the epoch where P epochs passed without a better
validation loss; either keeps the best validation epoch it saw. One run per (scene, seed) with
``patience=0`` therefore measures every P: the held-out accuracy of each epoch's network is
recorded (``fit(on_epoch=...)``), and for each P the epoch that run would have kept is read off.

Writes ``OUTPUT/early_stopping.json`` (per run: epochs, validation losses, held-out accuracy per
epoch, the kept epoch and its accuracy per rule) and ``OUTPUT/early_stopping.md`` (the table).

    python benchmarks/early_stopping.py                    # pareto-0..2 x seeds 0..2, 30k / 5k samples
    python benchmarks/early_stopping.py --quick            # seconds: demo scene, tiny network
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from dcplan.cache import TEST_SEED_OFFSET, cached_uniform, model_key, model_path
from dcplan.files import atomic_write_text
from dcplan.scene import load_scene


def kept_epoch(val_loss: list[float], patience: int) -> tuple[int, int]:
    """(kept epoch, epochs run), both from 1, of a run with ``patience`` (0: never stop) whose
    validation losses per epoch are ``val_loss`` (the loop of :class:`DeepCollide`)."""
    best, best_epoch = float("inf"), 0
    for i, v in enumerate(val_loss):
        if v < best:
            best, best_epoch = v, i + 1
        if patience and i + 1 - best_epoch >= patience:
            return best_epoch, i + 1
    return best_epoch, len(val_loss)


def run(scene_name: str, seed: int, n_train: int, n_test: int, settings: dict[str, Any],
        patiences: list[int], save: bool = True) -> dict[str, Any]:
    """One training run without early stopping, with every rule read off it; ``save``: write the
    model to the model cache (:func:`dcplan.cache.model_path`), where ``cached_model`` finds it."""
    import torch

    from dcplan.models import make_model

    scene = load_scene(scene_name)
    train = cached_uniform(scene, n_train, 0)
    test = cached_uniform(scene, n_test, TEST_SEED_OFFSET)
    model = make_model("deepcollide", scene, **{**settings, "patience": 0, "seed": seed})
    x_test = torch.from_numpy(model.features(test.q).astype(np.float32))
    acc: list[float] = []

    def on_epoch(epoch: int, net: Any) -> None:
        with torch.inference_mode():
            acc.append(float(((net(x_test) > 0).numpy() == test.collides).mean()))

    t0 = time.perf_counter()
    model.fit(train, on_epoch=on_epoch)
    seconds = time.perf_counter() - t0
    if save:  # the very model cached_model would train for these settings: let later benchmarks load it
        given = {**settings, "patience": 0, "seed": seed}
        model.training_summary_["cache_key"] = model_key(scene, "deepcollide", n_train, 0, given)
        where = model_path(scene, "deepcollide", n_train, 0, given)
        where.parent.mkdir(parents=True, exist_ok=True)
        model.save(where)
    hist = model.training_summary_["history"]
    val = [h["val_loss"] for h in hist]
    rules = {}
    for p in patiences:
        epoch, ran = kept_epoch(val, p)
        rules[str(p)] = {"kept_epoch": epoch, "epochs_run": ran, "accuracy": acc[epoch - 1]}
    assert rules["0"]["kept_epoch"] == model.training_summary_["best_epoch"]
    return {"scene": scene.name, "seed": seed, "n_train": n_train, "n_test": n_test, "train_s": seconds,
            "val_loss": val, "test_accuracy": acc, "rules": rules}


def markdown(runs: list[dict[str, Any]], patiences: list[int], args: argparse.Namespace, settings: dict[str, Any],
             seconds: float) -> str:
    names = ["none (whole schedule)" if p == 0 else f"patience {p}" for p in patiences]
    lines = [
        "# DeepCollide early stopping: patience against the whole cosine schedule",
        "",
        f"Scenes {', '.join(args.scenes)}; training seeds {', '.join(map(str, args.seeds))}; {args.n_train} uniform "
        f"training samples (data seed 0), {args.n_test} uniform test samples (seed {TEST_SEED_OFFSET}); settings "
        f"{settings or 'the defaults (the paper recipe)'}; one run per scene and seed with patience 0, the other rules "
        f"read off its validation losses (training is deterministic). Took {seconds:.0f} s.",
        "",
        "| scene | seed | " + " | ".join(f"{n}: acc % (kept/run)" for n in names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for r in runs:
        cells = [f"{100 * r['rules'][str(p)]['accuracy']:.2f} ({r['rules'][str(p)]['kept_epoch']}/"
                 f"{r['rules'][str(p)]['epochs_run']})" for p in patiences]
        lines.append(f"| {r['scene']} | {r['seed']} | " + " | ".join(cells) + " |")
    means = [np.array([r["rules"][str(p)]["accuracy"] for r in runs]) for p in patiences]
    lines.append("| **mean +- std** | | " + " | ".join(f"**{100 * m.mean():.2f} +- {100 * m.std():.2f}**" for m in means)
                 + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper/pareto-0", "paper/pareto-1", "paper/pareto-2"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training seeds")
    ap.add_argument("--n-train", type=int, default=30000)
    ap.add_argument("--n-test", type=int, default=5000)
    ap.add_argument("--patience", nargs="+", type=int, default=[0, 10, 20], help="rules to compare (0: none)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--quick", action="store_true", help="demo scene, 2,000 / 500 samples, a tiny network")
    ap.add_argument("-o", "--output", type=Path, default=Path("results/early_stopping"))
    args = ap.parse_args(argv)
    settings: dict[str, Any] = {"threads": args.threads}
    if args.quick:
        args.scenes, args.seeds, args.n_train, args.n_test = ["demo"], [0, 1], 2000, 500
        settings.update(L=4, width=32, epochs=6)
        args.patience = [0, 2]
    if 0 not in args.patience:
        args.patience = [0, *args.patience]
    t0 = time.perf_counter()
    runs = []
    for name in args.scenes:
        for seed in args.seeds:
            r = run(name, seed, args.n_train, args.n_test, settings, args.patience, save=not args.quick)
            runs.append(r)
            print(f"{r['scene']} seed {seed}: " + ", ".join(
                f"P{p} {100 * v['accuracy']:.2f} % (epoch {v['kept_epoch']}/{v['epochs_run']})"
                for p, v in r["rules"].items()) + f"  [{r['train_s']:.0f} s]", flush=True)
    seconds = time.perf_counter() - t0
    md = markdown(runs, args.patience, args, settings, seconds)
    args.output.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.output / "early_stopping.json", json.dumps(
        {"settings": settings, "scenes": args.scenes, "seeds": args.seeds, "patience": args.patience,
         "seconds": seconds, "runs": runs}, indent=1) + "\n")
    atomic_write_text(args.output / "early_stopping.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
