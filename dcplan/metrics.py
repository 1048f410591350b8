"""Correctness and timing helpers shared by benchmarks, the CLI and tests.

Labels: True = in collision (positive). TPR = TP / (TP + FN) (collisions caught), TNR =
TN / (TN + FP) (free space recognised). A rate with an empty denominator is NaN.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Confusion:
    """Confusion counts and the derived rates of predicted vs true labels."""

    tp: int
    tn: int
    fp: int
    fn: int

    @property
    def n(self) -> int:
        return self.tp + self.tn + self.fp + self.fn

    @property
    def accuracy(self) -> float:
        return (self.tp + self.tn) / self.n if self.n else float("nan")

    @property
    def tpr(self) -> float:
        d = self.tp + self.fn
        return self.tp / d if d else float("nan")

    @property
    def tnr(self) -> float:
        d = self.tn + self.fp
        return self.tn / d if d else float("nan")

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "n": self.n, "accuracy": self.accuracy, "tpr": self.tpr, "tnr": self.tnr}


def confusion(predicted: Any, truth: Any) -> Confusion:
    """Confusion of ``predicted`` (N,) bool against ``truth`` (N,) bool."""
    p = np.asarray(predicted, dtype=bool)
    t = np.asarray(truth, dtype=bool)
    if p.shape != t.shape or p.ndim != 1:
        raise ValueError(f"predicted and truth must be (N,) arrays of one length, got {p.shape} and {t.shape}")
    return Confusion(
        tp=int(np.sum(p & t)), tn=int(np.sum(~p & ~t)), fp=int(np.sum(p & ~t)), fn=int(np.sum(~p & t))
    )


def majority_accuracy(truth: Any) -> float:
    """Accuracy of always predicting the majority label of ``truth`` (N,) bool."""
    t = np.asarray(truth, dtype=bool)
    if t.size == 0:
        return float("nan")
    m = float(t.mean())
    return max(m, 1.0 - m)


def time_per_call(fn: Callable[[], Any], repeats: int = 5, warmup: int = 1) -> float:
    """Best wall-clock seconds of ``repeats`` calls of ``fn`` after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def inference_timings(model: Any, q: NDArray[np.float64], repeats: int = 5, single: int = 200) -> dict[str, float]:
    """Per-configuration microseconds of ``model`` on the batch ``q`` (N, dof).

    Keys: ``per_config_us`` (batched score incl. FK), ``per_config_us_no_fk`` (batched, FK
    features precomputed), ``fk_us`` (FK alone, batched), ``single_us`` (``score_one`` on one
    configuration at a time, incl. FK, over ``single`` configurations), ``batch`` (N).
    """
    n = len(q)
    if n == 0:
        from .errors import ConfigurationError

        raise ConfigurationError("q: expected at least one configuration to time, got none")
    x = model.features(q)
    t_all = time_per_call(lambda: model.score(q), repeats)
    t_nofk = time_per_call(lambda: model.score_features(x), repeats)
    t_fk = time_per_call(lambda: model.features(q), repeats)
    qs = q[: min(single, n)]

    def one_by_one() -> None:
        for row in qs:
            model.score_one(row)

    t_one = time_per_call(one_by_one, repeats=max(1, repeats // 2))
    return {
        "per_config_us": 1e6 * t_all / n,
        "per_config_us_no_fk": 1e6 * t_nofk / n,
        "fk_us": 1e6 * t_fk / n,
        "single_us": 1e6 * t_one / max(1, len(qs)),
        "batch": float(n),
    }
