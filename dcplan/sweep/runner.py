"""Run a sweep: label each dataset once (cached), dispatch pending tasks, append rows as they finish.

Output folder layout:
- ``sweep.json``: the spec (with the profile applied) and the task list;
- ``rows.jsonl``: one JSON row per finished task, appended and fsynced as each task finishes.
  A rerun reads it, skips every task whose id is there, and runs only the rest.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

from ..cache import TEST_SEED_OFFSET, cached_uniform
from ..errors import DcplanError
from ..files import atomic_write_text
from ..groundtruth import default_workers
from ..readers import FileFormatError, parse_json
from ..scene import load_scene
from .executors import LocalExecutor, RayExecutor
from .spec import SweepSpec, Task
from .task import run_task

ROWS = "rows.jsonl"


#: Fields a row must have, with their JSON types: what resuming and the report read.
ROW_FIELDS: dict[str, tuple[type, ...]] = {
    "task": (str,), "scene": (str,), "model": (str,), "setting": (dict,),
    "train_size": (int,), "dof": (int,), "obstacles": (int,),
    **{k: (int, float) for k in ("accuracy", "tpr", "tnr", "test_occupancy", "train_s", "infer_us", "infer_us_no_fk")},
}


def read_rows(out_dir: str | Path) -> list[dict[str, Any]]:
    """Finished rows of a sweep folder; a torn last line (a killed write: no newline) is ignored.

    Raises DcplanError naming the file and line for any other line that is not a row (not
    UTF-8, not JSON, not an object with :data:`ROW_FIELDS`): a damaged file is not skipped.
    """
    path = Path(out_dir) / ROWS
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    if not data.endswith(b"\n"):
        lines.pop()  # the torn tail of a killed append (or b"" for an empty file)
    return [_row(path, i + 1, line) for i, line in enumerate(lines) if line.strip()]


def _row(path: Path, number: int, line: bytes) -> dict[str, Any]:
    """One parsed row of ``rows.jsonl``; DcplanError naming the file and line if it is not one."""
    where = f"{path}: line {number}"
    try:
        row = parse_json(line.decode("utf-8"))
    except UnicodeDecodeError:
        raise DcplanError(f"{where}: not UTF-8 text; the file is damaged (move it away to rerun those tasks)") from None
    except FileFormatError as exc:
        raise DcplanError(f"{where}: {exc.detail}; the file is damaged (move it away to rerun those tasks)") from None
    if not isinstance(row, dict):
        raise DcplanError(f"{where}: expected a JSON object (one sweep row), got {type(row).__name__}")
    for key, types in ROW_FIELDS.items():
        v = row.get(key)
        if isinstance(v, bool) or not isinstance(v, types):
            raise DcplanError(f"{where}: field {key}: expected {' or '.join(t.__name__ for t in types)}, got {v!r:.60}")
    return row


def _repair_tail(path: Path) -> None:
    """Cut a partial last line (from a write that was killed) so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        keep = data[: data.rfind(b"\n") + 1]
        with open(path, "wb") as fh:
            fh.write(keep)
            fh.flush()
            os.fsync(fh.fileno())


def _append(path: Path, row: dict[str, Any]) -> None:
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(row, sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def _task_dict(t: Task) -> dict[str, Any]:
    return {
        "id": t.id, "scene": t.scene, "train_size": t.train_size, "test_size": t.test_size,
        "data_seed": t.data_seed, "model": t.model, "setting": list(t.setting), "seed": t.seed,
        "threads": t.threads,
    }


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    executor: str = "local",
    address: str | None = None,
    progress: bool = True,
    label_workers: int | None = None,
) -> list[dict[str, Any]]:
    """Run every task of ``spec`` not yet in ``out_dir/rows.jsonl``; return all rows of the spec.

    ``executor`` is ``"local"`` (process pool) or ``"ray"`` (``address`` of a cluster, or a local
    Ray instance). Ground-truth labelling happens here, once per (scene, size, seed), cached.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = spec.tasks()
    rows_path = out / ROWS
    done = {r["task"] for r in read_rows(out)}  # a damaged rows file stops the run before any write
    atomic_write_text(out / "sweep.json", json.dumps({"spec": spec.as_dict(), "tasks": [_task_dict(t) for t in tasks]}, indent=1))
    _repair_tail(rows_path)
    pending = [t for t in tasks if t.id not in done]
    workers = spec.workers or max(1, default_workers() // spec.threads)
    workers = min(workers, max(1, len(pending)))  # no more processes than tasks left

    if len(pending) < len(tasks):
        print(f"resuming: {len(tasks) - len(pending)} of {len(tasks)} tasks already finished in {rows_path}",
              file=sys.stderr, flush=True)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=len(tasks) - len(pending), unit="task", desc=f"sweep {spec.name}")

    data: dict[tuple[str, int, int], dict[str, Any]] = {}
    for t in pending:
        for key in ((t.scene, t.train_size, t.data_seed), (t.scene, t.test_size, t.data_seed + TEST_SEED_OFFSET)):
            if key not in data:
                scene = load_scene(key[0])
                ds = cached_uniform(scene, key[1], key[2], workers=label_workers)
                data[key] = {"q": ds.q, "collides": ds.collides}
    payloads = [
        (_task_dict(t), data[(t.scene, t.train_size, t.data_seed)], data[(t.scene, t.test_size, t.data_seed + TEST_SEED_OFFSET)])
        for t in pending
    ]

    ex = RayExecutor(workers, spec.threads, address) if executor == "ray" else LocalExecutor(workers)
    try:
        for i, row in ex.run(run_task, payloads):
            row["executor"] = ex.name
            _append(rows_path, row)
            if bar:
                bar.update(1)
                bar.set_postfix_str(f"{pending[i].model} {pending[i].scene} acc {100 * row['accuracy']:.1f}%")
    finally:
        ex.close()
        if bar:
            bar.close()
    ids = {t.id for t in tasks}
    return [r for r in read_rows(out) if r["task"] in ids]
