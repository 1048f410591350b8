"""Calibrated scores: score -> P(collides), and the threshold that bounds P(collides | says free).

A :class:`Calibration` holds a model's scores on held-out labelled configurations (its validation
split, a held-out part of its training data, or a dataset given later: ``dcplan calibrate``), sorted.
From them:

- :meth:`Calibration.probability`: P(collides | score), the isotonic (pool-adjacent-violators)
  fit of the labels on the scores, a non-decreasing step function;
- :meth:`Calibration.threshold_for`: for a bound ``eps`` in (0, 1), the largest threshold ``t``
  such that P(collides | score <= t), the rate at which a state the model calls free collides,
  is at most ``eps`` on the calibration data. The rate is read off the isotonic fit (its running
  mean over the sorted scores: non-decreasing in ``t``, equal to the empirical rate at the fit's
  block ends), so the crossing is unique and a smaller ``eps`` never gives a higher threshold.

Stored in the model file's header under ``"calibration"`` (:meth:`to_json`, :func:`from_json`);
files written before calibration existed have none, and asking for a threshold then says how to
recalibrate (:func:`require_calibration`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError

METHOD = "isotonic"
#: Fewest calibration samples accepted: below this a rate of a few per cent is noise.
MIN_SAMPLES = 20
#: A threshold for ``eps`` must leave at least ``SUPPORT / eps`` calibration states called free
#: (so about ``SUPPORT`` of them collide: the rate is then known to about 1 / sqrt(SUPPORT) of
#: itself); a bound read off fewer is the noise of the lowest few scores, not a rate. Measured
#: (benchmarks/safety_curve.py --calibration-only, 20k calibration / 5k test samples, 6 scenes):
#: with 3 (the rule of three) thresholds admitting ~100 of 5,000 test states missed EPS 0.02-0.05
#: by 3-5 points (winner's curse at the low end of the ranking); 10 refuses those.
SUPPORT = 10.0
RECALIBRATE = ("recalibrate it on labelled configurations it was not fitted on: "
               "dcplan calibrate MODEL --data FILE (FILE from dcplan data), or dcplan.models.calibrate(model, dataset)")


def check_eps(value: Any, name: str = "--max-false-free") -> float:
    """``value`` as a float in the open interval (0, 1); ModelError naming ``name`` otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(value, bool) or not 0.0 < v < 1.0:  # NaN fails both comparisons
        raise ModelError(f"{name}: expected a probability in (0, 1), e.g. 0.05, got {value!r}")
    return v


def isotonic(y: NDArray[np.float64]) -> NDArray[np.float64]:
    """The non-decreasing least-squares fit (N,) of ``y`` (N,) in its given order (PAV)."""
    means: list[float] = []
    sizes: list[int] = []
    for v in np.asarray(y, dtype=np.float64):
        m, n = float(v), 1
        while means and means[-1] > m:  # merge violating blocks
            pm, pn = means.pop(), sizes.pop()
            m, n = (pm * pn + m * n) / (pn + n), pn + n
        means.append(m)
        sizes.append(n)
    return np.repeat(np.array(means), np.array(sizes, dtype=np.int64))


@dataclass(frozen=True)
class Calibration:
    """Scores (M,) of held-out configurations, ascending, with their labels (M,) bool.

    ``source`` says where the configurations came from (for reports and the file header).
    """

    scores: NDArray[np.float64]
    collides: NDArray[np.bool_]
    source: str = ""
    _p: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _run: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s = np.asarray(self.scores, dtype=np.float64)
        y = np.asarray(self.collides, dtype=bool)
        if s.ndim != 1 or y.shape != s.shape:
            raise ModelError(f"calibration: expected scores (M,) and labels (M,), got {s.shape} and {y.shape}")
        if len(s) < MIN_SAMPLES:
            raise ModelError(f"calibration: expected at least {MIN_SAMPLES} labelled configurations, got {len(s)}")
        if not np.isfinite(s).all():
            raise ModelError("calibration: scores hold NaN or infinite values")
        order = np.argsort(s, kind="stable")
        s, y = s[order], y[order]
        p = isotonic(_tie_means(s, y.astype(np.float64)))
        object.__setattr__(self, "scores", s)
        object.__setattr__(self, "collides", y)
        object.__setattr__(self, "_p", p)
        object.__setattr__(self, "_run", np.cumsum(p) / np.arange(1, len(p) + 1))

    def __len__(self) -> int:
        return len(self.scores)

    @property
    def occupancy(self) -> float:
        """Fraction of the calibration configurations in collision."""
        return float(self.collides.mean())

    def probability(self, scores: Any) -> NDArray[np.float64]:
        """P(collides) (N,) for scores (N,): the isotonic fit at the nearest calibration score
        at or below each (the lowest block below the range)."""
        s = np.asarray(scores, dtype=np.float64)
        i = np.clip(np.searchsorted(self.scores, s, side="right") - 1, 0, len(self) - 1)
        return self._p[i]

    def false_free_rate(self, threshold: float) -> float:
        """Measured P(collides | score <= threshold) on the calibration data (NaN: none below)."""
        k = int(np.searchsorted(self.scores, threshold, side="right"))
        return float(self.collides[:k].mean()) if k else math.nan

    @property
    def smallest_eps(self) -> float:
        """The smallest bound :meth:`threshold_for` can meet: min over k of max(rate of the k
        lowest scores, SUPPORT / k)."""
        k = np.arange(1, len(self) + 1)
        return float(np.min(np.maximum(self._run, SUPPORT / k)))

    def threshold_for(self, eps: Any) -> float:
        """The largest threshold at which P(collides | score <= threshold) <= ``eps`` on the
        calibration data (a state scoring above it is called colliding). ModelError if ``eps``
        is not in (0, 1) or no threshold meets it."""
        eps = check_eps(eps, "eps")
        k = int(np.searchsorted(self._run, eps, side="right"))  # _run is non-decreasing
        if k < SUPPORT / eps:
            raise ModelError(
                f"max-false-free {eps:g}: no threshold reaches it; the lowest P(collides | says free) this "
                f"model's calibration data support ({len(self)} configurations, {self.source or 'held out'}) is "
                f"{self.smallest_eps:.3f} (calibrate on more data, or train scores that carry uncertainty: "
                f"--set loss=logistic)"
            )
        if k >= len(self):
            return float(self.scores[-1])
        return float(0.5 * (self.scores[k - 1] + self.scores[k]))

    def curve(self, bins: int = 10) -> dict[str, list[float]]:
        """Reliability curve: per score-quantile bin, mean score, mean P(collides) fitted and measured."""
        edges = np.unique(np.quantile(np.arange(len(self)), np.linspace(0, 1, bins + 1)).astype(int))
        out: dict[str, list[float]] = {"score": [], "fitted": [], "measured": [], "n": []}
        for lo, hi in zip(edges[:-1], edges[1:]):
            hi = hi + 1 if hi == edges[-1] else hi
            out["score"].append(float(self.scores[lo:hi].mean()))
            out["fitted"].append(float(self._p[lo:hi].mean()))
            out["measured"].append(float(self.collides[lo:hi].mean()))
            out["n"].append(float(hi - lo))
        return out

    def to_json(self) -> dict[str, Any]:
        """The header form: scores rounded to 7 significant digits, labels as a '0'/'1' string."""
        return {
            "method": METHOD,
            "source": self.source,
            "n": len(self),
            "scores": [float(f"{v:.7g}") for v in self.scores],
            "collides": "".join("1" if c else "0" for c in self.collides),
        }


def _tie_means(s: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``y`` with each run of equal scores ``s`` (sorted) replaced by its mean (ties get one P)."""
    _, start, counts = np.unique(s, return_index=True, return_counts=True)
    if len(start) == len(s):
        return y
    sums = np.add.reduceat(y, start)
    return np.repeat(sums / counts, counts)


def from_json(obj: Any, path: str) -> Calibration | None:
    """The calibration stored in a model header (None when absent); ModelError naming ``path``
    and the field when it is malformed."""
    if obj is None:
        return None
    where = f"{path}: model header field calibration"
    if not isinstance(obj, dict):
        raise ModelError(f"{where}: expected an object, got {obj!r:.60}")
    if obj.get("method") != METHOD:
        raise ModelError(f"{where}.method: expected {METHOD!r}, got {obj.get('method')!r:.40}")
    scores, labels, n = obj.get("scores"), obj.get("collides"), obj.get("n")
    if not isinstance(scores, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in scores
    ):
        raise ModelError(f"{where}.scores: expected a list of finite numbers")
    if not isinstance(labels, str) or set(labels) - {"0", "1"} or len(labels) != len(scores):
        raise ModelError(f"{where}.collides: expected a string of {len(scores)} '0'/'1' characters")
    if isinstance(n, bool) or n != len(scores):
        raise ModelError(f"{where}.n: expected {len(scores)} (the number of scores), got {n!r:.40}")
    source = obj.get("source", "")
    if not isinstance(source, str):
        raise ModelError(f"{where}.source: expected a string, got {source!r:.40}")
    try:
        return Calibration(np.array(scores, dtype=np.float64), np.array([c == "1" for c in labels]), source)
    except ModelError as exc:
        raise ModelError(f"{where}: {str(exc).removeprefix('calibration: ')}") from None


def require_calibration(model: Any) -> Calibration:
    """``model.calibration_``, or ModelError saying how to recalibrate a model that has none."""
    cal = getattr(model, "calibration_", None)
    if cal is None:
        where = getattr(model, "path_", None) or f"this {getattr(model, 'kind', 'model')} model"
        raise ModelError(f"{where} has no calibration (written before models stored one?); {RECALIBRATE}")
    return cal


def threshold_for(model: Any, eps: Any) -> float:
    """The threshold of ``model`` at which P(collides | says free) <= ``eps`` (its calibration)."""
    return require_calibration(model).threshold_for(eps)


def calibrate(model: Any, dataset: Any, source: str | None = None) -> Calibration:
    """Fit ``model``'s calibration on ``dataset`` (labelled configurations it was not fitted on),
    store it in ``model.calibration_`` and return it."""
    dataset.check_scene(model.scene)
    cal = Calibration(np.asarray(model.score(dataset.q), dtype=np.float64).reshape(-1), dataset.collides,
                      source if source is not None else f"{len(dataset)} {dataset.source} samples")
    model.calibration_ = cal
    return cal


def held_out_rows(model: Any, n: int, fraction: float = 0.05, seed: int = 0) -> tuple[NDArray[np.intp] | None, bool]:
    """Rows of an ``n``-sample training set to calibrate on: the model's own validation rows when
    it keeps a validation split (``validation_index``; then False: fit on everything), else a
    seeded ``fraction`` to hold out of its fit (then True). None when that would be fewer than
    :data:`MIN_SAMPLES` rows (the model then has no calibration: :func:`calibrate` it later)."""
    own = getattr(model, "validation_index", None)
    if own is not None:
        rows = np.asarray(own(n))
        return (rows if len(rows) >= MIN_SAMPLES else None), False
    k = int(round(fraction * n))
    if k < MIN_SAMPLES:
        return None, False
    return np.random.default_rng(seed).permutation(n)[:k], True
