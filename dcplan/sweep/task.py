"""One sweep task, run in a worker: train a model on cached data, evaluate it on the test set."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

#: How a row's test set is split for model selection: the first half ("validation_accuracy") picks a
#: series' best setting, the second ("heldout_*") is what the report shows for it.
VALIDATION_HALF = "first half of the test set selects, the second half reports"

#: Row fields that depend on the machine and its load, not on the spec (left out when comparing).
TIMING_FIELDS = ("train_s", "infer_us", "infer_us_no_fk", "single_us", "finished_at", "executor", "host", "pid")


def run_task(task: dict[str, Any], train: dict[str, np.ndarray], test: dict[str, np.ndarray]) -> dict[str, Any]:
    """Train ``task["model"]`` with ``task["setting"]`` and return one result row.

    ``train`` / ``test`` hold ``q`` (N, dof) radians and ``collides`` (N,) bool. torch uses exactly
    ``task["threads"]`` threads, so a task's result does not depend on which executor ran it.
    """
    import os
    import socket

    import torch

    from ..dataset import Dataset
    from ..metrics import confusion, inference_timings
    from ..models import named_model, train_model
    from ..scene import load_scene

    torch.set_num_threads(int(task["threads"]))
    scene = load_scene(task["scene"])
    train_ds = Dataset(train["q"], train["collides"], scene.fingerprint, scene.name)
    test_ds = Dataset(test["q"], test["collides"], scene.fingerprint, scene.name)
    kind, named = named_model(task["model"])  # a named DeepCollide setting: its values, then the grid's
    settings = {**named, **dict(task["setting"])}
    settings.setdefault("seed", task["seed"])
    if kind == "deepcollide":
        settings.setdefault("threads", int(task["threads"]))
    t0 = time.perf_counter()
    model = train_model(kind, scene, train_ds, settings)
    train_s = time.perf_counter() - t0
    pred = model.collides(test_ds.q)
    c = confusion(pred, test_ds.collides)
    # the report picks each series' best setting on one half of the test set and reports the other
    # half (VALIDATION_HALF), so that no figure is selected on the data it is scored on
    half = len(pred) // 2
    val, held = confusion(pred[:half], test_ds.collides[:half]), confusion(pred[half:], test_ds.collides[half:])
    m = {"accuracy": c.accuracy, "tpr": c.tpr, "tnr": c.tnr, **inference_timings(model, test_ds.q)}
    row = {
        "task": task["id"],
        "scene": scene.name,
        "fingerprint": scene.fingerprint,
        "arms": len(scene.arms),
        "dof": scene.dof,
        "obstacles": len(scene.obstacles),
        "arrangement": scene.provenance.get("arrangement", ""),
        "train_size": task["train_size"],
        "test_size": task["test_size"],
        "data_seed": task["data_seed"],
        "model": task["model"],
        "setting": settings,
        "seed": task["seed"],
        "threads": task["threads"],
        "test_occupancy": float(np.mean(test["collides"])),
        "accuracy": m["accuracy"],
        "tpr": m["tpr"],
        "tnr": m["tnr"],
        "validation_accuracy": val.accuracy,
        "heldout_accuracy": held.accuracy,
        "heldout_tpr": held.tpr,
        "heldout_tnr": held.tnr,
        "train_s": train_s,
        "infer_us": m["per_config_us"],
        "infer_us_no_fk": m["per_config_us_no_fk"],
        "single_us": m["single_us"],
        "training": getattr(model, "training_", None) or {},
        "finished_at": time.time(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }
    return row
