"""The OMPL state space of a scene: one real dimension per joint, bounded by the joint limits.

Configurations are (dof,) float64 radians, arms in scene order. OMPL states are allocated with
``si.allocState()`` (the wheel has no ScopedState) and read or written with ``s[0:dof]``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob

from ..scene import Scene

#: MoveIt's default motion-check resolution, as a fraction of the space's maximum extent.
DEFAULT_SEGMENT_FRACTION = 0.005


class JointSpace:
    """A RealVectorStateSpace over a scene's joint limits and its SpaceInformation.

    Args:
        scene: the scene; its ``lower``/``upper`` (dof,) radians become the bounds.
        segment_fraction: ``longest_valid_segment_fraction``: motions are checked at a resolution
            of this fraction times the space's maximum extent (radians, Euclidean in joint space).

    Attributes:
        space, si: the OMPL objects (kept referenced here for as long as the JointSpace lives).
        dof: the dimension.
    """

    def __init__(self, scene: Scene, segment_fraction: float = DEFAULT_SEGMENT_FRACTION) -> None:
        if not 0.0 < segment_fraction <= 1.0:
            raise ValueError(f"segment_fraction: expected a number in (0, 1], got {segment_fraction}")
        self.scene = scene
        self.dof = scene.dof
        self.space = ob.RealVectorStateSpace(self.dof)
        bounds = ob.RealVectorBounds(self.dof)
        for i, (lo, hi) in enumerate(zip(scene.lower, scene.upper)):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        self.space.setBounds(bounds)
        self._bounds = bounds
        self.space.setLongestValidSegmentFraction(float(segment_fraction))
        self.si = ob.SpaceInformation(self.space)
        self._owned: list[Any] = []  # checkers and validators handed to OMPL: keep them alive

    @property
    def segment_fraction(self) -> float:
        return float(self.space.getLongestValidSegmentFraction())

    @property
    def resolution(self) -> float:
        """Longest segment checked without an intermediate state, radians (Euclidean)."""
        return float(self.space.getMaximumExtent()) * self.segment_fraction

    def keep(self, obj: Any) -> Any:
        """Hold a Python reference to ``obj`` (anything handed to OMPL) and return it."""
        self._owned.append(obj)
        return obj

    def state(self, q: NDArray[np.float64]) -> Any:
        """A new OMPL state holding configuration ``q`` (dof,) radians."""
        s = self.si.allocState()
        s[0 : self.dof] = [float(v) for v in q]
        return s

    def values(self, s: Any) -> NDArray[np.float64]:
        """Configuration (dof,) float64 radians of OMPL state ``s``."""
        return np.array(s[0 : self.dof], dtype=np.float64)

    def path_array(self, path: Any) -> NDArray[np.float64]:
        """Waypoints (n, dof) radians of an OMPL PathGeometric."""
        n = path.getStateCount()
        out = np.empty((n, self.dof))
        for i in range(n):
            out[i] = path.getState(i)[0 : self.dof]
        return out


def segment_count(a: NDArray[np.float64], b: NDArray[np.float64], resolution: float) -> int:
    """Number of segments OMPL's discrete checking splits a->b into: ceil(|b - a| / resolution)."""
    return int(np.ceil(float(np.linalg.norm(np.asarray(b) - np.asarray(a))) / resolution))


@lru_cache(maxsize=1024)
def _fractions(n: int) -> NDArray[np.float64]:
    """i / n for i = 1..n as a read-only column (n, 1)."""
    t = (np.arange(1, n + 1, dtype=np.float64) / n)[:, None]
    t.flags.writeable = False
    return t


def interpolate_edge(a: NDArray[np.float64], b: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """States a + (b - a) i / n for i = 1..n (n >= 1), shape (n, dof): what a discrete check visits."""
    return a + (b - a) * _fractions(max(int(n), 1))


def edge_states(a: NDArray[np.float64], b: NDArray[np.float64], resolution: float) -> NDArray[np.float64]:
    """The states (k, dof) a discrete check of segment a -> b visits at ``resolution`` radians:
    a + (b - a) i / k, i = 1..k, k = ceil(|b - a| / resolution) (b included, a not)."""
    return interpolate_edge(a, b, segment_count(a, b, resolution))


def path_length(waypoints: NDArray[np.float64]) -> float:
    """Length of a path (n, dof), radians: the sum of its Euclidean segment lengths (0 if n < 2)."""
    w = np.asarray(waypoints, dtype=np.float64)
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) if len(w) > 1 else 0.0
