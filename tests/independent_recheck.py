"""An independent ground-truth re-check of a path verified at a stated resolution.

A verification at resolution ``r`` checks, on every segment a -> b, the states a + (b - a) i / k,
k = ceil(|b - a| / r). When it passes, every colliding stretch of the path is shorter than the
segment's spacing |b - a| / k <= r (a longer one would contain a checked state). The re-check here
walks each segment ``factor`` times finer, on its own grid, and asserts exactly that: no run of
colliding states spans the verification spacing. A verifier that checked fewer states than it
claims (waypoints only, or a coarser spacing) fails it as soon as a collision is wider than ``r``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Recheck:
    """What the finer re-check saw: states checked and colliding, and the widest colliding stretch as a
    share of its segment's verification spacing (>= 1: the verification must have seen it)."""

    states: int
    colliding: int
    widest: float

    @property
    def consistent(self) -> bool:
        """Every colliding stretch is narrower than the verification spacing of its segment."""
        return self.widest < 1.0


def recheck(waypoints: Any, gt: Any, resolution: float, factor: int = 4) -> Recheck:
    """Re-check ``waypoints`` (n, dof) rad with ``gt`` at ``resolution / factor``, segment by segment."""
    w = np.asarray(waypoints, dtype=np.float64)
    states = colliding = 0
    widest = 0.0
    for a, b in zip(w[:-1], w[1:]):
        length = float(np.linalg.norm(b - a))
        k = max(1, int(np.ceil(length / resolution)))
        fine = max(1, int(np.ceil(length / (resolution / factor))))
        hits = np.asarray(gt.check(a + (b - a) * (np.arange(0, fine + 1) / fine)[:, None]), dtype=bool)
        states += fine + 1
        colliding += int(hits.sum())
        if hits[0] or hits[-1]:  # a waypoint: the verification checked it
            widest = np.inf
        elif hits.any():
            run = best = 0
            for h in hits:
                run = run + 1 if h else 0
                best = max(best, run)
            # a run of m colliding states lies in a colliding stretch wider than (m - 1) fine steps
            widest = max(widest, (best - 1) * (length / fine) / (length / k))
    if len(w) == 1:
        states, colliding = 1, int(np.asarray(gt.check(w), dtype=bool).sum())
        widest = np.inf if colliding else 0.0
    return Recheck(states, colliding, widest)
