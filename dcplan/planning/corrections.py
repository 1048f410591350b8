"""Ground truth's collisions, generalised along the joints that place the colliding links.

When ground truth finds a state ``x`` in collision, PyBullet names the colliding pairs of links; a
link of an arm is placed by that arm's first joints only, so every configuration that agrees with
``x`` on those joints (within a radius) puts the pair where it collided. A :class:`Corrections`
holds such rows (state, joint mask) and answers "near a known collision?" for a batch or a single
state: ``sum_j mask_j (q_j - x_j)^2 < radius^2``. In 21 DoF a row on 4 joints of one arm covers
every placement of the other 17, where a ball in joint space would cover almost nothing.

The answer is a guide for a learned planner (states it calls colliding), never a certificate: a
configuration near a correction may still be free, and ground truth certifies what is returned.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray


class Corrections:
    """Known-colliding states with joint masks: ``near(Q) -> bool[N]``.

    Args:
        dof: configuration size.
        radius: distance (rad) over a row's masked joints within which a state counts as near.
    """

    def __init__(self, dof: int, radius: float) -> None:
        self.dof, self.radius = int(dof), float(radius)
        self.q = np.zeros((0, self.dof))
        self.mask = np.zeros((0, self.dof), dtype=bool)
        self._sync()

    def __len__(self) -> int:
        return len(self.q)

    def _sync(self) -> None:
        m = self.mask.astype(np.float64)
        self._m = m  # (H, dof): sum_j m (q - x)^2 = q^2 @ m.T - 2 q @ (m x).T + sum m x^2
        self._mx = m * self.q
        self._c = (self._mx * self.q).sum(axis=1) - self.radius**2

    def add(self, x: NDArray[np.float64], masks: NDArray[np.bool_]) -> None:
        """Add the colliding state ``x`` (dof,) with its pairs' joint masks (P, dof).

        Only the most general masks are kept (a mask that contains another adds nothing). With no
        mask (a checker that cannot name pairs) the row is a ball over every joint.
        """
        x = np.asarray(x, dtype=np.float64).reshape(self.dof)
        masks = np.asarray(masks, dtype=bool).reshape(-1, self.dof)
        if len(masks) == 0:
            masks = np.ones((1, self.dof), dtype=bool)
        masks = np.unique(masks, axis=0)
        counts = masks.sum(axis=1)
        keep = [i for i in range(len(masks))
                if not any(j != i and counts[j] < counts[i] and not (masks[j] & ~masks[i]).any()
                           for j in range(len(masks)))]
        self.extend(np.repeat(x[None], len(keep), axis=0), masks[keep])

    def extend(self, q: NDArray[np.float64], mask: NDArray[np.bool_]) -> None:
        """Append rows as they are: states (k, dof) and masks (k, dof)."""
        self.q = np.concatenate([self.q, np.asarray(q, dtype=np.float64).reshape(-1, self.dof)])
        self.mask = np.concatenate([self.mask, np.asarray(mask, dtype=bool).reshape(-1, self.dof)])
        self._sync()

    def near(self, q: NDArray[np.float64], since: int = 0) -> NDArray[np.bool_]:
        """Whether each state (N, dof) is within ``radius`` of a row (rows ``since`` onward only)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.dof)
        if len(self.q) <= since or len(q) == 0 or self.radius <= 0:
            return np.zeros(len(q), dtype=bool)
        out = np.zeros(len(q), dtype=bool)
        m, mx, c = self._m[since:], self._mx[since:], self._c[since:]
        step = max(1, 4_000_000 // max(len(m), 1))
        for a in range(0, len(q), step):
            b = q[a : a + step]
            d = (b * b) @ m.T - 2.0 * (b @ mx.T) + c
            out[a : a + step] = (d < 0.0).any(axis=1)
        return out

    def near_one(self, q: NDArray[np.float64]) -> bool:
        """:meth:`near` for one state (dof,)."""
        if len(self.q) == 0 or self.radius <= 0:
            return False
        d = self._m @ (q * q) - 2.0 * (self._mx @ q) + self._c
        return bool(d.min() < 0.0)

    def learn(self, ground_truth: Any, x: NDArray[np.float64]) -> bool:
        """Add ``x``, which ``ground_truth`` found colliding, with the masks it names (if it can).

        Returns whether ground truth was asked (naming the pairs costs it one check).
        """
        masks_of = getattr(ground_truth, "collision_masks", None)
        self.add(x, masks_of(x) if masks_of is not None else np.zeros((0, self.dof), dtype=bool))
        return masks_of is not None
