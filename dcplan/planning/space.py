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

from ..errors import PlanningError
from ..scene import Scene

#: MoveIt's default motion-check resolution, as a fraction of the space's maximum extent.
DEFAULT_SEGMENT_FRACTION = 0.005
#: The most states one motion check visits. A motion spans at most the space's maximum extent, so
#: a segment fraction f gives at most ceil(1 / f) states per edge; each edge is allocated whole,
#: and a preset's fraction of 1e-9 asked for 1e9 states (168 GB at 21 DoF) per edge. 100,000
#: states keep an edge under 34 MB at 42 DoF. :class:`JointSpace` takes fractions down to
#: 1 / MAX_EDGE_STATES.
MAX_EDGE_STATES = 100_000
#: The finest planning resolution (a preset's ``longest_valid_segment_fraction``), 50x finer than
#: MoveIt's default: at most 10,000 states per planned edge, and verification at a quarter of it
#: (the default) stays well within :data:`MAX_EDGE_STATES`.
MIN_SEGMENT_FRACTION = 1e-4


def check_segment_fraction(value: Any, name: str = "longest_valid_segment_fraction",
                           minimum: float = MIN_SEGMENT_FRACTION) -> float:
    """``value`` as a segment fraction in [``minimum``, 1) (OMPL refuses 1 and more);
    PlanningError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not minimum <= value < 1.0:
        raise PlanningError(
            f"{name}: expected a number in [{minimum:g}, 1) (at most {int(round(1 / minimum)):,} states "
            f"per edge), got {value!r}"
        )
    return float(value)


#: The longest time limit accepted, seconds. OMPL's timed termination condition adds the limit to
#: a steady clock in int64 nanoseconds; near 9e9 s that overflows and planning stops at once
#: (measured: a 1e10 s limit terminates immediately). 1e6 s (11.6 days) is far above any budget.
MAX_SECONDS = 1e6


def check_seconds(value: Any, name: str = "time") -> float:
    """``value`` as a time limit in (0, :data:`MAX_SECONDS`] seconds; PlanningError naming ``name``
    otherwise (NaN, inf, zero, negative or not a number)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not 0 < value <= MAX_SECONDS:
        raise PlanningError(f"{name}: expected a positive number of seconds up to {MAX_SECONDS:.0f}, got {value!r}")
    return float(value)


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
        segment_fraction = check_segment_fraction(segment_fraction, "segment_fraction", 1.0 / MAX_EDGE_STATES)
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
    a + (b - a) i / k, i = 1..k, k = ceil(|b - a| / resolution) (b included, a not).

    PlanningError, before anything is allocated, when k exceeds :data:`MAX_EDGE_STATES`."""
    k = segment_count(a, b, resolution)
    if k > MAX_EDGE_STATES:
        raise PlanningError(
            f"a motion of {float(np.linalg.norm(np.asarray(b) - np.asarray(a))):.3g} rad checked every "
            f"{resolution:.3g} rad needs {k:,} states, more than the {MAX_EDGE_STATES:,} accepted; use a coarser resolution"
        )
    return interpolate_edge(a, b, k)


def path_length(waypoints: NDArray[np.float64]) -> float:
    """Length of a path (n, dof), radians: the sum of its Euclidean segment lengths (0 if n < 2)."""
    w = np.asarray(waypoints, dtype=np.float64)
    return float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum()) if len(w) > 1 else 0.0
