"""Dense ground-truth verification of a path and repair of the segments that collide.

A path is a list of waypoints (n, dof) radians joined by straight segments. Verification checks,
with the exact checker, the first waypoint and, for every segment a -> b, the states
a + (b - a) i / k, i = 1..k, k = ceil(|b - a| / resolution): every point of the path within
``resolution`` radians (Euclidean in joint space). The default resolution is a quarter of the
planning resolution.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import CollidingEndpointError, PlanningError
from ..scene import Scene
from .space import JointSpace, check_seconds, edge_states

#: Verification resolution as a fraction of the planning resolution.
DEFAULT_VERIFY_FACTOR = 0.25


def _counter(gt: Any) -> int:
    return int(getattr(gt, "n_checked", 0))


def densify(waypoints: NDArray[np.float64], resolution: float) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The verification states (m, dof) of a path and the segment index of each (-1: waypoint 0)."""
    w = np.asarray(waypoints, dtype=np.float64)
    parts = [w[:1]]
    seg = [np.full(1, -1)]
    for i in range(len(w) - 1):
        q = edge_states(w[i], w[i + 1], resolution)
        parts.append(q)
        seg.append(np.full(len(q), i))
    return np.concatenate(parts), np.concatenate(seg).astype(np.intp)


@dataclass
class Verification:
    """Ground-truth verdict on a path.

    Attributes:
        valid: every checked state is collision-free.
        resolution: spacing of the checked states, radians (Euclidean in joint space).
        states_checked: ground-truth checks spent.
        colliding_segments: indices i of segments (waypoint i -> i + 1) with a colliding state.
        first_colliding_segment / first_colliding_configuration: the earliest one (None if valid).
        waypoint_collides: (n,) bool, waypoints in collision.
    """

    valid: bool
    resolution: float
    states_checked: int
    seconds: float
    colliding_segments: list[int]
    first_colliding_configuration: list[float] | None
    waypoint_collides: NDArray[np.bool_] = field(repr=False)
    segments: int = 0

    @property
    def first_colliding_segment(self) -> int | None:
        return self.colliding_segments[0] if self.colliding_segments else None

    def as_dict(self) -> dict[str, Any]:
        return {
            "checker": "groundtruth",
            "valid": self.valid,
            "resolution_rad": self.resolution,
            "segments": self.segments,
            "states_checked": self.states_checked,
            "seconds": self.seconds,
            "first_colliding_segment": self.first_colliding_segment,
            "first_colliding_configuration": self.first_colliding_configuration,
            "colliding_segments": self.colliding_segments,
        }


def verify_path(waypoints: Any, ground_truth: Any, resolution: float) -> Verification:
    """Check a path densely with ``ground_truth`` (``check(Q) -> bool[N]``) at ``resolution`` rad."""
    if not resolution > 0:
        raise PlanningError(f"verification resolution: expected a positive number of radians, got {resolution}")
    w = np.asarray(waypoints, dtype=np.float64)
    if w.ndim != 2 or len(w) == 0:
        raise PlanningError("verification: the path has no waypoints")
    t0 = _time.perf_counter()
    q, seg = densify(w, resolution)
    hits = np.asarray(ground_truth.check(q), dtype=bool)
    seconds = _time.perf_counter() - t0
    # state 0 is waypoint 0; segment i's states end at index sum(k_0..k_i), its end waypoint
    ends = np.cumsum(np.bincount(seg[1:], minlength=len(w) - 1)) if len(w) > 1 else np.zeros(0, np.intp)
    wp = np.r_[hits[0], hits[ends]]
    bad = sorted({int(s) for s in seg[hits] if s >= 0} | ({0} if hits[0] and len(w) > 1 else set()))
    first = q[int(np.argmax(hits))].tolist() if hits.any() else None
    return Verification(
        valid=not bool(hits.any()),
        resolution=float(resolution),
        states_checked=len(q),
        seconds=seconds,
        colliding_segments=bad,
        first_colliding_configuration=first,
        waypoint_collides=wp.astype(bool),
        segments=max(len(w) - 1, 0),
    )


#: Verification methods: ``discrete`` (every state at a resolution) or ``exact`` (the whole path,
#: :mod:`.exact`: clearances and the motion bound).
METHODS = ("discrete", "exact")


def check_method(method: Any, name: str = "verification method") -> str:
    """``method`` if it is one of :data:`METHODS`; PlanningError naming ``name`` otherwise."""
    if method not in METHODS:
        raise PlanningError(f"{name}: expected one of {', '.join(METHODS)}, got {method!r}")
    return str(method)


def check_path(waypoints: Any, ground_truth: Any, resolution: float, method: str = "discrete",
               tolerance: float | None = None) -> Any:
    """Verify a path with ``method``: :func:`verify_path` at ``resolution`` radians (discrete) or
    :func:`~.exact.certify_path` with ``tolerance`` metres (exact; ``resolution`` unused).
    Both verdicts have ``valid``, ``colliding_segments`` (exact: also the uncertifiable ones),
    ``waypoint_collides``, ``states_checked``, ``seconds`` and ``as_dict()``."""
    if check_method(method) == "discrete":
        return verify_path(waypoints, ground_truth, resolution)
    from .exact import DEFAULT_TOLERANCE, certify_path

    return certify_path(waypoints, ground_truth, DEFAULT_TOLERANCE if tolerance is None else tolerance)


def planning_resolution(scene: Scene, segment_fraction: float) -> float:
    """The planning resolution (radians) that ``segment_fraction`` gives in ``scene``."""
    return JointSpace(scene, segment_fraction).resolution


def _runs(segments: list[int]) -> list[tuple[int, int]]:
    """Contiguous runs [first, last] of segment indices."""
    out: list[tuple[int, int]] = []
    for s in segments:
        if out and s == out[-1][1] + 1:
            out[-1] = (out[-1][0], s)
        else:
            out.append((s, s))
    return out


@dataclass
class RepairReport:
    """What repair did: rounds, segments replanned, ground-truth checks spent, the final verdict."""

    attempted: bool
    valid: bool
    rounds: int = 0
    stretches_replanned: int = 0
    whole_path_replanned: bool = False
    ground_truth_checks: int = 0
    seconds: float = 0.0
    verification: Verification | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "attempted": self.attempted,
            "valid": self.valid,
            "rounds": self.rounds,
            "stretches_replanned": self.stretches_replanned,
            "whole_path_replanned": self.whole_path_replanned,
            "ground_truth_checks": self.ground_truth_checks,
            "seconds": self.seconds,
            "verification": self.verification.as_dict() if self.verification else None,
        }


def repair(
    scene: Scene,
    waypoints: Any,
    ground_truth: Any,
    resolution: float,
    time: float = 2.0,
    seed: int = 0,
    max_rounds: int = 4,
    preset: Any = "RRTConnect",
    method: str = "discrete",
    tolerance: float | None = None,
) -> tuple[NDArray[np.float64], RepairReport]:
    """Replan with ground truth the stretches of a path that collide under ground truth.

    Each colliding stretch is widened to collision-free waypoints and replanned between them
    with ``ground_truth`` as the checker, motions checked at ``resolution`` (the verification
    resolution), so the spliced-in piece passes verification by construction; the whole path is
    then verified again. When a stretch cannot be replanned in ``time`` seconds it is widened;
    as a last resort the whole path start -> goal is replanned. Returns the new waypoints (n, dof)
    and a report; ``report.valid`` is the final ground-truth verdict at ``resolution``.
    With ``method="exact"`` verification is :func:`check_path`'s exact certification (``tolerance``
    metres) and repair replans the segments that are not certified (colliding or grazing).
    """
    from .plan import plan
    from .presets import load_preset

    time = check_seconds(time, "repair time")
    base = load_preset(preset)
    t0 = _time.perf_counter()
    c0 = _counter(ground_truth)
    w = np.asarray(waypoints, dtype=np.float64)
    extent = JointSpace(scene).space.getMaximumExtent()
    fraction = min(1.0, resolution / extent)
    report = RepairReport(attempted=False, valid=False)
    v = check_path(w, ground_truth, resolution, method, tolerance)
    round_ = 0
    while not v.valid and round_ < max_rounds:
        report.attempted = True
        round_ += 1
        free = ~v.waypoint_collides
        if not (free[0] and free[-1]):
            raise CollidingEndpointError("repair: the path's start or goal is in collision under ground truth")
        widen = 2 ** (round_ - 1)
        stretches: list[tuple[int, int]] = []
        for s, e in _runs(v.colliding_segments):
            a, b = max(0, s - (widen - 1)), min(len(w) - 1, e + 1 + (widen - 1))
            while not free[a]:
                a -= 1
            while not free[b]:
                b += 1
            if stretches and a <= stretches[-1][1]:
                stretches[-1] = (stretches[-1][0], max(b, stretches[-1][1]))
            else:
                stretches.append((a, b))
        if round_ == max_rounds:  # last resort: the whole path
            stretches = [(0, len(w) - 1)]
            report.whole_path_replanned = True
        pieces: list[NDArray[np.float64]] = []
        prev = 0
        for a, b in stretches:
            r = plan(scene, ground_truth, w[a], w[b], preset=base, time=time, seed=seed + round_,
                     segment_fraction=fraction, name="groundtruth")
            report.stretches_replanned += 1
            pieces.append(w[prev:a])
            if r.exact:
                pieces.append(r.waypoints[:-1])
            else:
                pieces.append(w[a:b])
            prev = b
        pieces.append(w[prev:])
        w = np.concatenate([p for p in pieces if len(p)])
        v = check_path(w, ground_truth, resolution, method, tolerance)
    report.rounds = round_
    report.valid = v.valid
    report.verification = v
    report.ground_truth_checks = _counter(ground_truth) - c0
    report.seconds = _time.perf_counter() - t0
    return w, report


@dataclass
class Checked:
    """A path after verification (and repair when asked and needed).

    ``waypoints`` is the repaired path when repair made it valid, else the input path; ``valid`` is
    the final ground-truth verdict at ``verification.resolution``.
    """

    waypoints: NDArray[np.float64]
    valid: bool
    verification: Verification
    repair: RepairReport | None

    @property
    def ground_truth_checks(self) -> int:
        return self.verification.states_checked + (self.repair.ground_truth_checks if self.repair else 0)

    def as_dict(self, planning_resolution: float | None = None) -> dict[str, Any]:
        return {
            "resolution_rad": self.verification.resolution,
            "planning_resolution_rad": planning_resolution,
            "initial": self.verification.as_dict(),
            "repair": self.repair.as_dict() if self.repair else None,
            "valid": self.valid,
            "ground_truth_checks": self.ground_truth_checks,
        }


def verify_and_repair(
    scene: Scene,
    waypoints: Any,
    ground_truth: Any,
    resolution: float,
    do_repair: bool = True,
    time: float = 2.0,
    seed: int = 0,
    method: str = "discrete",
    tolerance: float | None = None,
) -> Checked:
    """Verify a path densely with ground truth; with ``do_repair``, repair it when invalid.

    A repair that cannot replan (the path's start or goal collides under ground truth) leaves the
    path as it was, reported invalid; any other PlanningError (a bad ``time``) is raised.
    """
    if do_repair:
        time = check_seconds(time, "repair time")
    w = np.asarray(waypoints, dtype=np.float64)
    v = check_path(w, ground_truth, resolution, method, tolerance)
    if v.valid or not do_repair:
        return Checked(w, v.valid, v, None)
    try:
        w2, rep = repair(scene, w, ground_truth, resolution, time=time, seed=seed, method=method, tolerance=tolerance)
    except CollidingEndpointError:
        return Checked(w, False, v, RepairReport(attempted=True, valid=False))
    return Checked(w2 if rep.valid else w, rep.valid, v, rep)
