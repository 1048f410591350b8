"""A query's endpoints under a learned checker: refusals that say why, and trusted endpoints.

A start the robot is in, or a goal the user gives, is free by the user's word. When a learned
model calls one colliding, :func:`refusal` says so with the model's score and what helps;
:class:`TrustedEndpoints` wraps a checker so that states within ``radius`` radians (Euclidean in
joint space) of a given endpoint are taken as free, at the user's risk; :func:`samples_around`
draws configurations around an endpoint to label and add to the training data
(``dcplan data --around Q --radius R``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import PlanningError


def refusal(what: str, checker: Any, q: NDArray[np.float64], who: str) -> str:
    """The message for a ``what`` ("start"/"goal") configuration ``q`` (dof,) the checker calls colliding."""
    score = getattr(checker, "score_one", None)
    if score is None or not hasattr(checker, "threshold"):
        return f"{what} configuration is in collision according to the checker ({who})"
    s = float(score(q))
    return (f"{what} configuration is in collision according to the checker ({who}): score {s:.3f} > threshold "
            f"{checker.threshold:.3f}; if it is free, pass --trust-endpoints RADIUS (states within RADIUS rad of "
            f"an endpoint taken as free, at your risk) or add labelled samples around it to the training data "
            f"(dcplan data --around Q --radius R, then dcplan train)")


class TrustedEndpoints:
    """``checker`` with states within ``radius`` radians of any of ``endpoints`` (k, dof) called free.

    Has the checker contract (``check``, ``collides_one``); other attributes (threshold, kind,
    score, ...) are the wrapped checker's.
    """

    def __init__(self, checker: Any, endpoints: Any, radius: float) -> None:
        r = float(radius)
        if not (np.isfinite(r) and r > 0):
            raise PlanningError(f"--trust-endpoints: expected a radius in radians > 0, got {radius!r}")
        self.checker = checker
        self.endpoints = np.atleast_2d(np.asarray(endpoints, dtype=np.float64))
        self.radius = r
        self.trusted = 0  # states the checker called colliding that were taken as free

    def near(self, q: Any) -> NDArray[np.bool_]:
        """Whether each configuration (N, dof) lies within ``radius`` of an endpoint: (N,) bool."""
        q2 = np.atleast_2d(np.asarray(q, dtype=np.float64))
        d2 = ((q2[:, None, :] - self.endpoints[None, :, :]) ** 2).sum(axis=2)
        return (d2 <= self.radius**2).any(axis=1)

    def check(self, q: Any) -> NDArray[np.bool_]:
        """Collision labels (N,) bool for (N, dof); (dof,) -> 0-d."""
        hit = np.asarray(self.checker.check(q), dtype=bool)
        if hit.any():
            near = self.near(q).reshape(hit.shape)
            self.trusted += int((hit & near).sum())
            hit = hit & ~near
        return hit

    collides = check

    def collides_one(self, q: Any) -> bool:
        one = getattr(self.checker, "collides_one", None)
        hit = bool(one(q)) if one is not None else bool(np.asarray(self.checker.check(np.asarray(q)[None, :]))[0])
        if hit and bool(self.near(q)[0]):
            self.trusted += 1
            return False
        return hit

    def __getattr__(self, name: str) -> Any:
        if name == "checker":  # not yet set (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.checker, name)


def samples_around(scene: Any, q: Any, radius: float, n: int, seed: int = 0) -> NDArray[np.float64]:
    """``n`` configurations (n, dof) uniform in the joint-space ball of ``radius`` radians around
    ``q`` (dof,), clipped to the joint limits."""
    q = np.asarray(q, dtype=np.float64).reshape(scene.dof)
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, scene.dof))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = radius * rng.uniform(size=(n, 1)) ** (1.0 / scene.dof)
    return np.clip(q + r * d, scene.lower, scene.upper)
