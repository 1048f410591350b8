"""Fastron, the kernel perceptron baseline, on FK features ("Fastron FK"; facts section 6).

:class:`FastronKernelModel` is the algorithm on raw feature arrays (usable on any toy problem);
:class:`FastronFK` wraps it as a :class:`CollisionModel` on a scene's FK features (metres, not
normalized).

Kernel (rational quadratic): G(x, x') = (1 + gamma/2 ||x - x'||^2)^-2. Score
f(x) = sum_i alpha_i G(x_i, x); f > 0 means collision. Labels y = +1 collision, -1 free.

Training (up to ``max_updates`` iterations, F = G alpha kept up to date, Gram columns computed
when first needed and cached):

1. margins m = y F; take the index of the smallest margin;
2. if it is <= 0: target = beta (y = +1) or -1 (y = -1), delta = target - F_idx; a support point
   gets alpha += delta; a new point becomes one (alpha = delta) while fewer than
   ``max_support_points`` are in use; F += delta G[:, idx]; next iteration;
3. otherwise (no correction made): among support points, y_i (F_i - alpha_i) is the margin
   without the point's own term; if the largest is > 0, remove that point (F -= alpha_i G[:, i],
   alpha_i = 0); next iteration;
4. otherwise stop: "converged" (every margin > 0), or "support_full" (a point is misclassified
   but no support point is free). Only the points with alpha != 0 are kept.

Active learning: ``allowance`` new points per round, k = min(kNS, allowance // n_support)
Gaussian perturbations (std ``sigma``, clipped to the bounds) of every support point, the rest
uniform; labelled by a labeller callable (the ground-truth checker), then the model is updated
with the support points and the new points.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ModelError
from .base import CollisionModel, check_bounds, require_tensors

Labeller = Callable[[NDArray[np.float64]], NDArray[np.bool_]]
CHUNK = 2048  # query rows per kernel block in batched scoring


def rq_kernel(a: NDArray[np.float64], b: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """Rational-quadratic kernel matrix (len(a), len(b)) between rows of a (n, D) and b (m, D)."""
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
    np.maximum(d2, 0.0, out=d2)
    d2 *= 0.5 * gamma
    d2 += 1.0
    np.square(d2, out=d2)
    return np.reciprocal(d2, out=d2)


class FastronKernelModel:
    """The Fastron algorithm on feature arrays.

    Args:
        gamma: kernel width parameter (1 / length^2 of the features).
        beta: target of collision points (the collision bias; free points target -1).
        max_updates: iteration limit of one update.
        max_support_points: most support points in use at once.
        cache_bytes: memory for cached Gram columns; columns beyond it are recomputed.
        featurize: maps points (n, d) of the input space to features (n, D); identity if None.

    After :meth:`fit`: ``support_points_`` (S, d), ``support_features_`` (S, D), ``alpha_`` (S,),
    ``support_labels_`` (S,) bool, ``n_iterations_``, ``stop_reason_`` ("converged",
    "support_full" or "max_updates").
    """

    def __init__(
        self,
        gamma: float = 10.0,
        beta: float = 100.0,
        max_updates: int = 5000,
        max_support_points: int = 3000,
        cache_bytes: int = 1 << 30,
        featurize: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
    ) -> None:
        self.gamma = float(gamma)
        self.beta = float(beta)
        self.max_updates = int(max_updates)
        self.max_support_points = int(max_support_points)
        self.cache_bytes = int(cache_bytes)
        self.featurize = featurize
        self.support_points_ = np.zeros((0, 0))
        self.support_features_ = np.zeros((0, 0))
        self.alpha_ = np.zeros(0)
        self.support_labels_ = np.zeros(0, dtype=bool)
        self.n_iterations_ = 0
        self.stop_reason_ = ""
        self.history_: list[dict[str, Any]] = []
        self._sq: NDArray[np.float64] | None = None
        self._one: dict[str, NDArray[np.float64]] = {}

    def _features(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        return p if self.featurize is None else self.featurize(p)

    # ----------------------------------------------------------------- training

    def fit(
        self,
        points: NDArray[np.float64],
        y: NDArray[np.bool_],
        features: NDArray[np.float64] | None = None,
    ) -> FastronKernelModel:
        """Train from scratch on points (N, d) with labels (N,) bool (True = collision)."""
        points = np.asarray(points, dtype=np.float64)
        x = self._features(points) if features is None else np.asarray(features, dtype=np.float64)
        self._train(points, x, np.asarray(y, dtype=bool), np.zeros(len(points)))
        return self

    def _train(
        self, points: NDArray[np.float64], x: NDArray[np.float64], y_bool: NDArray[np.bool_], alpha: NDArray[np.float64]
    ) -> None:
        """Run the update loop from ``alpha`` (N,) over the set (points, x, y), then sparsify."""
        n = len(x)
        if n == 0:
            raise ModelError("fastron: no training points")
        y = np.where(y_bool, 1.0, -1.0)
        target = np.where(y_bool, self.beta, -1.0)
        sq = (x * x).sum(1)
        cache: dict[int, NDArray[np.float64]] = {}
        max_cached = max(0, self.cache_bytes // (8 * n))

        def column(i: int) -> NDArray[np.float64]:
            col = cache.get(i)
            if col is None:
                d2 = sq + sq[i] - 2.0 * (x @ x[i])
                np.maximum(d2, 0.0, out=d2)
                d2 *= 0.5 * self.gamma
                d2 += 1.0
                np.square(d2, out=d2)
                col = np.reciprocal(d2, out=d2)
                col[i] = 1.0
                if len(cache) < max_cached:
                    cache[i] = col
            return col

        support = np.flatnonzero(alpha)
        f = np.zeros(n)
        for i in support:  # F = G alpha for a warm start (active learning)
            f += alpha[i] * column(int(i))
        n_support = len(support)
        is_support = alpha != 0
        stop = "max_updates"
        it = 0
        for it in range(1, self.max_updates + 1):
            margin = y * f
            idx = int(np.argmin(margin))
            misclassified = margin[idx] <= 0
            if misclassified:
                delta = target[idx] - f[idx]
                if is_support[idx]:
                    alpha[idx] += delta
                    f += delta * column(idx)
                    continue
                if n_support < self.max_support_points:
                    alpha[idx] = delta
                    is_support[idx] = True
                    n_support += 1
                    f += delta * column(idx)
                    continue
            # No correction made: remove the most redundant support point, if any.
            sp = np.flatnonzero(is_support)
            if len(sp):
                r = y[sp] * (f[sp] - alpha[sp])
                j = int(np.argmax(r))
                if r[j] > 0:
                    i = int(sp[j])
                    f -= alpha[i] * column(i)
                    alpha[i] = 0.0
                    is_support[i] = False
                    n_support -= 1
                    cache.pop(i, None)
                    continue
            stop = "support_full" if misclassified else "converged"
            break
        keep = np.flatnonzero(is_support & (alpha != 0))
        self.n_iterations_ = it
        self.stop_reason_ = stop
        self.support_points_ = points[keep].copy()
        self.support_features_ = np.ascontiguousarray(x[keep])
        self.alpha_ = alpha[keep].copy()
        self.support_labels_ = y_bool[keep].copy()
        self._sq = None
        self._one = {}
        self.history_.append(
            {
                "n_points": n,
                "iterations": it,
                "stop_reason": stop,
                "n_support": len(keep),
                "training_accuracy": float(np.mean((f > 0) == y_bool)),
            }
        )

    def active_learning(
        self,
        labeller: Labeller,
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        allowance: int,
        kns: int,
        sigma: float,
        rng: np.random.Generator,
    ) -> int:
        """One round: propose ``allowance`` points, label them, update. Returns points added.

        k = min(kns, allowance // n_support) perturbations N(0, sigma^2) of every support point
        (clipped to [lower, upper]), the rest uniform in [lower, upper].
        """
        s = len(self.alpha_)
        if s == 0 or allowance < 1:
            return 0
        lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        k = min(int(kns), allowance // s)
        near = np.repeat(self.support_points_, k, axis=0)
        near = np.clip(near + rng.normal(0.0, sigma, size=near.shape), lower, upper)
        far = rng.uniform(lower, upper, size=(allowance - len(near), len(lower)))
        new = np.concatenate([near, far])
        labels = np.asarray(labeller(new), dtype=bool).reshape(len(new))
        points = np.concatenate([self.support_points_, new])
        x = np.concatenate([self.support_features_, self._features(new)])
        y = np.concatenate([self.support_labels_, labels])
        alpha = np.concatenate([self.alpha_, np.zeros(len(new))])
        self._train(points, x, y, alpha)
        return len(new)

    # ----------------------------------------------------------------- inference

    def score_features(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (n,) for features (n, D)."""
        if self._sq is None:
            self._sq = (self.support_features_ ** 2).sum(1)
        out = np.empty(len(x))
        if len(self.alpha_) == 0:
            out[:] = 0.0
            return out
        s, sq = self.support_features_, self._sq
        for lo in range(0, len(x), CHUNK):
            xb = x[lo : lo + CHUNK]
            d2 = (xb * xb).sum(1)[:, None] + sq[None, :] - 2.0 * (xb @ s.T)
            np.maximum(d2, 0.0, out=d2)
            d2 *= 0.5 * self.gamma
            d2 += 1.0
            np.square(d2, out=d2)
            out[lo : lo + CHUNK] = (1.0 / d2) @ self.alpha_
        return out

    def score(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (n,) for points (n, d) of the input space."""
        return self.score_features(self._features(np.asarray(points, dtype=np.float64)))

    def score_one_features(self, x: NDArray[np.float64]) -> float:
        """Score of one feature vector (D,), through preallocated buffers."""
        if len(self.alpha_) == 0:
            return 0.0
        if self._sq is None:
            self._sq = (self.support_features_ ** 2).sum(1)
        b = self._one
        if not b:
            b["d"] = np.empty(len(self.alpha_))
        d = b["d"]
        np.dot(self.support_features_, x, out=d)
        d *= -2.0
        d += self._sq
        d += float(x @ x)
        np.maximum(d, 0.0, out=d)
        d *= 0.5 * self.gamma
        d += 1.0
        np.square(d, out=d)
        np.reciprocal(d, out=d)
        return float(d @ self.alpha_)


@dataclass
class FastronHyperparameters:
    """Fastron FK settings; defaults are the authors' example (gamma 10, beta 100, 3000, 5000)."""

    gamma: float = 10.0
    beta: float = 100.0
    max_updates: int = 5000
    max_support_points: int = 3000
    active_rounds: int = 0  # active-learning rounds after the first fit (needs a labeller)
    allowance: int = 0  # new points per round (0: 5 % of the training set)
    kNS: int = 0  # perturbations per support point (0: 2 x dof)
    sigma: float = 0.1  # perturbation std, radians
    seed: int = 0

    def validate(self, owner: str) -> None:
        checks = [
            ("gamma", self.gamma > 0, "a number > 0"),
            ("beta", self.beta > 0, "a number > 0"),
            ("max_updates", self.max_updates >= 1, "an integer >= 1"),
            ("max_support_points", self.max_support_points >= 1, "an integer >= 1"),
            ("active_rounds", self.active_rounds >= 0, "an integer >= 0"),
            ("allowance", self.allowance >= 0, "an integer >= 0"),
            ("kNS", self.kNS >= 0, "an integer >= 0"),
            ("sigma", self.sigma > 0, "a number > 0"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ModelError(f"{owner} hyperparameter {name}: expected {expected}, got {getattr(self, name)!r}")
        check_bounds(owner, self, FASTRON_BOUNDS)


#: Upper bounds of the settings, checked before anything is allocated: far above any useful value
#: (defaults gamma 10, beta 100, 5000 updates, 3000 support points; joint ranges are ~6 rad, so
#: sigma beyond 10 rad is uniform sampling), low enough that a typo is refused instead of
#: allocating ``allowance`` x dof or ``max_support_points`` arrays without end.
FASTRON_BOUNDS: dict[str, tuple[float, float]] = {
    "gamma": (0, 1e6), "beta": (0, 1e9), "max_updates": (1, 10**8), "max_support_points": (1, 10**7),
    "active_rounds": (0, 10_000), "allowance": (0, 10**7), "kNS": (0, 10_000), "sigma": (0, 10.0),
    "seed": (0, 2**32 - 1),
}


class FastronFK(CollisionModel):
    """Fastron on a scene's FK features. ``fit(dataset, labeller=None, progress=False)``.

    With ``active_rounds > 0`` the model runs that many active-learning rounds after the first
    fit, labelling new configurations with ``labeller`` (default: the scene's ground truth).
    """

    kind = "fastron"
    Hyperparameters = FastronHyperparameters

    def __init__(self, scene: Any, threshold: float = 0.0, **hyperparameters: Any) -> None:
        super().__init__(scene, threshold=threshold, **hyperparameters)
        self.kernel_ = self._new_kernel()

    def _new_kernel(self) -> FastronKernelModel:
        hp = self.hp
        return FastronKernelModel(
            hp.gamma, hp.beta, hp.max_updates, hp.max_support_points, featurize=self.kinematics.features
        )

    def _fit(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.bool_],
        dataset: Any,
        labeller: Labeller | None = None,
        progress: bool = False,
    ) -> dict[str, Any]:
        hp = self.hp
        t0 = time.perf_counter()
        k = self._new_kernel()
        k._train(np.asarray(dataset.q, dtype=np.float64), x, np.asarray(y, dtype=bool), np.zeros(len(x)))
        labelled = 0
        if hp.active_rounds:
            gt = None
            if labeller is None:
                from ..groundtruth import GroundTruth

                gt = GroundTruth(self.scene)
                labeller = gt.check
            rng = np.random.default_rng(hp.seed)
            allowance = hp.allowance or max(1, int(round(0.05 * len(x))))
            kns = hp.kNS or 2 * self.scene.dof
            try:
                for _ in range(hp.active_rounds):
                    labelled += k.active_learning(labeller, self.scene.lower, self.scene.upper, allowance, kns, hp.sigma, rng)
            finally:
                if gt is not None:
                    gt.close()
        self.kernel_ = k
        return {
            "n_support": len(k.alpha_),
            "iterations": k.n_iterations_,
            "stop_reason": k.stop_reason_,
            "active_labelled": labelled,
            "rounds": k.history_,
            "train_seconds": time.perf_counter() - t0,
        }

    def _score_features(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.kernel_.score_features(x)

    def _score_one(self, x: NDArray[np.float64]) -> float:
        return self.kernel_.score_one_features(x)

    @property
    def n_support(self) -> int:
        """Number of support points."""
        return len(self.kernel_.alpha_)

    def _tensors(self) -> dict[str, NDArray[Any]]:
        k = self.kernel_
        return {
            "support_points": k.support_points_.reshape(-1, self.scene.dof),
            "support_features": k.support_features_.reshape(-1, self.n_features),
            "alpha": k.alpha_,
            "support_labels": k.support_labels_.astype(np.uint8),
        }

    def _load_tensors(self, tensors: dict[str, NDArray[Any]], header: dict[str, Any], path: str) -> None:
        require_tensors(
            tensors,
            {
                "support_points": (None, self.scene.dof),
                "support_features": (None, self.n_features),
                "alpha": (None,),
                "support_labels": (None,),
            },
            path,
        )
        s = len(tensors["alpha"])
        if not all(len(tensors[n]) == s for n in ("support_points", "support_features", "support_labels")):
            raise ModelError(f"{path}: fastron tensors disagree on the number of support points")
        for name in ("support_points", "support_features", "alpha"):
            if not np.all(np.isfinite(tensors[name])):
                raise ModelError(f"{path}: model tensor {name!r} holds NaN or infinite values")
        k = self._new_kernel()
        k.support_points_ = np.array(tensors["support_points"], dtype=np.float64)
        k.support_features_ = np.ascontiguousarray(tensors["support_features"], dtype=np.float64)
        k.alpha_ = np.array(tensors["alpha"], dtype=np.float64)
        k.support_labels_ = np.array(tensors["support_labels"]).astype(bool)
        t = header.get("training") or {}
        iterations = t.get("iterations", 0)
        if isinstance(iterations, bool) or not isinstance(iterations, int):
            raise ModelError(f"{path}: model header field training.iterations: expected an integer, got {iterations!r:.60}")
        k.n_iterations_ = iterations
        k.stop_reason_ = str(t.get("stop_reason", ""))
        self.kernel_ = k
