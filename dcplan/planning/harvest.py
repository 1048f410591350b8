"""Exploration reuse: the states a planner checked, labelled by ground truth, as a Dataset.

Every state the validity checker and the motion validator were asked about (sampled states and
interpolated edge states) is recorded during planning. With the ground-truth checker the recorded
answers are the labels; otherwise the states are labelled afterwards with ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..dataset import Dataset, concatenate
from ..errors import PlanningError
from ..groundtruth import label
from ..scene import Scene
from .checkers import Recorder


@dataclass
class HarvestReport:
    """How many states were recorded, kept (distinct), labelled by ground truth, and the file size."""

    path: str
    recorded: int
    distinct: int
    labelled_by_ground_truth: int
    appended_to: int
    total: int
    occupancy: float

    def as_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def harvested_dataset(
    scene: Scene,
    recorder: Recorder,
    exact: bool,
    workers: int | None = None,
    seed: int = -1,
) -> tuple[Dataset, int]:
    """The distinct recorded states (n, dof) with ground-truth labels; also the GT checks spent."""
    q = recorder.q
    if len(q) == 0:
        return Dataset(np.zeros((0, scene.dof)), np.zeros(0, bool), scene.fingerprint, scene.name, "harvest", seed), 0
    _, first = np.unique(q, axis=0, return_index=True)
    order = np.sort(first)  # keep the order in which the planner asked
    q = q[order]
    if exact:
        labels: NDArray[np.bool_] = recorder.collides[order]
        spent = 0
    else:
        labels = label(scene, q, workers=workers)
        spent = len(q)
    return Dataset(q, labels, scene.fingerprint, scene.name, "harvest", seed), spent


def harvest(
    scene: Scene,
    recorder: Recorder,
    path: str | Path,
    exact: bool,
    workers: int | None = None,
    seed: int = -1,
) -> HarvestReport:
    """Save the recorded states to ``path`` (append when it holds a dataset of the same scene).

    Raises DatasetError when ``path`` holds a dataset of another scene.
    """
    path = Path(path)
    old = Dataset.load(path, scene) if path.exists() else None
    ds, spent = harvested_dataset(scene, recorder, exact, workers, seed)
    if len(ds) == 0 and old is None:
        raise PlanningError("harvest: the planner checked no states")
    out = ds if old is None else concatenate([old, ds])
    out.save(path)
    return HarvestReport(
        path=str(path),
        recorded=recorder.n,
        distinct=len(ds),
        labelled_by_ground_truth=spent,
        appended_to=0 if old is None else len(old),
        total=len(out),
        occupancy=float(ds.occupancy) if len(ds) else float("nan"),
    )
