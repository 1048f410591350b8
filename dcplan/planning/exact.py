"""Exact certification of a path: collision-free along every segment, not only at sampled states.

Conservative advancement (the adaptive dynamic collision check of Schwarzer, Saha and Latombe,
2005). At a state on a segment q_a -> q_b, ground truth gives the distance of every counted pair
closer than a cap (:meth:`dcplan.groundtruth.GroundTruth.pair_clearances`); over the segment, link
i moves by at most ``M_i`` metres (:class:`dcplan.motionbound.MotionBound`), and over a stretch of
parameter length s by at most ``s M_i``. So the state at parameter t certifies every t' with
``|t' - t| <= r``, ``r = min over pairs of d_ij / (M_i + M_j)`` (an obstacle's M is 0; a pair
further than the cap allows ``cap / (M_i + M_j)``): no pair can close its distance within r.
A segment is covered by such intervals, starting from its ends; each new state is placed one
neighbouring radius into the uncovered gap (or at its middle when one radius may close it), so
far from obstacles the steps are long and near them short.

Verdicts: ``certified`` (every segment covered), ``colliding`` (a checked state collides: its
segment and configuration are reported) or ``uncertifiable`` (a gap stays open next to a state
whose limiting pair is closer than ``tolerance`` metres: the path grazes something; where and how
close are reported).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..errors import PlanningError
from ..groundtruth import FreeRadius, GroundTruth
from ..motionbound import MotionBound

#: Default grazing tolerance, metres: a gap next to a state whose limiting pair is closer than
#: this is not pursued further (the path is reported uncertifiable there). Ground-truth RRTConnect
#: paths hug obstacles (simplification pulls them tight): on 19 paths of pareto-0 and dof-2arms-0
#: (benchmarks/certification.py), 1 mm left 6 of them uncertifiable (closest 0.3 mm), 0.1 mm none,
#: at the same cost (median 1.9-2.0x discrete 1/4 either way, a shared 2-core machine).
DEFAULT_TOLERANCE = 1e-4
#: Largest cap (metres) on the pairs measured at one state. Wider caps let one state certify a
#: longer stretch but cost more closest-point queries (pareto-0, 200 uniform states: 300 us at
#: 0.03 m, 440 us at 0.1 m, 1300 us at 0.3 m per state, against ~190 us for a plain check).
CAP_MAX = 0.1
#: Spacing (radians) of the plain checks swept over a gap a graze leaves open, looking for a
#: collision there: 1/24 of the planning resolution of the paper's 21-DoF scenes (0.121 rad).
DEFAULT_PROBE = 0.005
VERDICTS = ("certified", "colliding", "uncertifiable")
#: A new state's radius is sought up to this many times its neighbours' (a limit, so sound): far
#: from obstacles the steps still grow geometrically, and fewer pairs need a look.
GROWTH = 4.0


def check_tolerance(value: Any, name: str = "tolerance") -> float:
    """``value`` as a finite tolerance > 0 metres; PlanningError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)) or not value > 0:
        raise PlanningError(f"{name}: expected a finite distance > 0 metres, got {value!r}")
    return float(value)


@dataclass
class Spot:
    """A place on a path: segment index (waypoint i -> i + 1; -1 for a waypoint alone), parameter
    t in [0, 1] along it, the configuration (dof,) radians, the limiting pair's distance (metres,
    negative when colliding) and that pair as ``((arm, link), (arm, link) | None)`` (None: an
    obstacle or the floor; link 0 is the base)."""

    segment: int
    t: float
    configuration: list[float]
    distance: float
    pair: tuple[tuple[int, int], tuple[int, int] | None] | None

    def as_dict(self) -> dict[str, Any]:
        return {"segment": self.segment, "t": self.t, "configuration": self.configuration,
                "distance_m": self.distance, "pair": self.pair}


@dataclass
class Certification:
    """Ground truth's exact verdict on a path (duck-compatible with :class:`.verify.Verification`).

    Attributes:
        verdict: one of :data:`VERDICTS`.
        tolerance: grazing tolerance, metres.
        states_checked: ground-truth states spent (one clearance query each).
        colliding_segments / uncertifiable_segments: segment indices of each kind.
        collisions / grazes: one :class:`Spot` per such segment (the first found on it).
        waypoint_collides: (n,) bool.
        min_clearance: smallest limiting distance seen at a checked free state, metres (capped).
    """

    verdict: str
    tolerance: float
    states_checked: int
    seconds: float
    segments: int
    colliding_segments_: list[int]
    uncertifiable_segments: list[int]
    collisions: list[Spot]
    grazes: list[Spot]
    waypoint_collides: NDArray[np.bool_] = field(repr=False)
    min_clearance: float = math.inf
    resolution: float | None = None  # no resolution: exact

    @property
    def valid(self) -> bool:
        return self.verdict == "certified"

    @property
    def colliding_segments(self) -> list[int]:
        """Every segment that is not certified (colliding or uncertifiable): what repair replans."""
        return sorted(set(self.colliding_segments_) | set(self.uncertifiable_segments))

    @property
    def first_colliding_segment(self) -> int | None:
        return self.collisions[0].segment if self.collisions else None

    @property
    def first_colliding_configuration(self) -> list[float] | None:
        return self.collisions[0].configuration if self.collisions else None

    def as_dict(self) -> dict[str, Any]:
        return {
            "checker": "groundtruth",
            "method": "exact",
            "verdict": self.verdict,
            "valid": self.valid,
            "tolerance_m": self.tolerance,
            "segments": self.segments,
            "states_checked": self.states_checked,
            "seconds": self.seconds,
            "min_clearance_m": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "first_colliding_segment": self.first_colliding_segment,
            "first_colliding_configuration": self.first_colliding_configuration,
            "colliding_segments": sorted(self.colliding_segments_),
            "uncertifiable_segments": self.uncertifiable_segments,
            "collisions": [s.as_dict() for s in self.collisions],
            "grazes": [s.as_dict() for s in self.grazes],
        }


class ExactCertifier:
    """Certifies paths of one scene with ``ground_truth`` (a :class:`GroundTruth`).

    Args:
        tolerance: grazing tolerance, metres (finite, > 0).
        cap_max: the widest clearance cap asked at one state, metres.
        probe: spacing (radians, Euclidean in joint space) of the plain checks that look for a
            collision in a gap left open by a graze.
    """

    def __init__(self, ground_truth: GroundTruth, tolerance: float = DEFAULT_TOLERANCE,
                 cap_max: float = CAP_MAX, probe: float = DEFAULT_PROBE) -> None:
        if not hasattr(ground_truth, "free_radii"):
            raise PlanningError("exact verification: needs the ground-truth checker (with pair clearances), "
                                f"got {type(ground_truth).__name__}")
        self.gt = ground_truth
        self.scene = ground_truth.scene
        self.tolerance = check_tolerance(tolerance)
        self.cap_max = check_tolerance(cap_max, "cap_max")
        self.probe = check_tolerance(probe, "probe")
        self.bound = MotionBound(self.scene)
        self._links = self.bound.links_per_arm

    def _end(self, flat: int) -> tuple[int, int] | None:
        return None if flat < 0 else (int(flat) // self._links, int(flat) % self._links)

    def _spot(self, seg: int, t: float, q: NDArray[np.float64], fr: FreeRadius | None) -> Spot:
        pair = None
        if fr is not None and fr.pair is not None:
            pair = (self._end(fr.pair[0]), self._end(fr.pair[1]))
        if fr is not None:
            dist = fr.distance
        else:  # a state found by a plain check: measure how deep (or close) it is
            dist = float(self.gt.clearances(q, self.cap_max))
        return Spot(seg, float(t), [float(v) for v in q], float(dist), pair)  # type: ignore[arg-type]

    def certify(self, waypoints: Any) -> Certification:
        """The exact verdict on the path through ``waypoints`` (n, dof) radians (straight segments)."""
        w = self.scene.validate_configurations(waypoints, "waypoints")
        if len(w) == 0:
            raise PlanningError("verification: the path has no waypoints")
        return _Cover(self, w).run()

    def _probe(self, path: _Path, lo: float, hi: float) -> float | None:
        """The first path parameter in [lo, hi] on a grid of :attr:`probe` radians at which ground
        truth says collision (one batched check), or None."""
        us = path.grid(lo, hi, self.probe)
        hits = np.asarray(self.gt.check(path.at(us)), dtype=bool).reshape(len(us))
        return float(us[int(np.argmax(hits))]) if hits.any() else None


class _Path:
    """A polyline (n, dof) parametrised by u in [0, n - 1]: segment k is u in [k, k + 1]."""

    def __init__(self, w: NDArray[np.float64], bound: MotionBound) -> None:
        self.w = w
        self.n_seg = len(w) - 1
        self.length = np.linalg.norm(np.diff(w, axis=0), axis=1)  # (n_seg,) radians
        # per-segment link motions (n_seg, n_ends), metres per unit of u, and their running sum
        self.motion = bound.displacement(np.diff(w, axis=0)).reshape(self.n_seg, bound.n_ends)
        self.cumulative = np.vstack([np.zeros((1, bound.n_ends)), np.cumsum(self.motion, axis=0)])
        self._rates: dict[tuple[int, int], tuple[NDArray[np.float64], float]] = {}

    def travel(self, u: float) -> NDArray[np.float64]:
        """Bound (n_ends,) metres on how far each link has moved along the path from u = 0 to u."""
        if self.n_seg == 0:
            return self.cumulative[0]
        k = self.segment(u)
        return self.cumulative[k] + (u - k) * self.motion[k]

    def segment(self, u: float) -> int:
        return int(min(max(math.floor(u), 0), max(self.n_seg - 1, 0)))

    def at(self, u: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Configurations (m, dof) at parameters u (m,) (or (dof,) for a scalar u)."""
        uu = np.atleast_1d(np.asarray(u, dtype=np.float64))
        if self.n_seg == 0:
            out = np.repeat(self.w[:1], len(uu), axis=0)
        else:
            k = np.clip(np.floor(uu).astype(np.int64), 0, self.n_seg - 1)
            t = (uu - k)[:, None]
            out = self.w[k] + t * (self.w[k + 1] - self.w[k])
        return out[0] if np.ndim(u) == 0 else out

    def point(self, u: float) -> NDArray[np.float64]:
        """The configuration (dof,) at one parameter u."""
        if self.n_seg == 0:
            return self.w[0].copy()
        k = self.segment(u)
        return self.w[k] + (u - k) * (self.w[k + 1] - self.w[k])

    def rate(self, lo: float, hi: float) -> tuple[NDArray[np.float64], float]:
        """Elementwise largest link motion per unit u over the segments meeting [lo, hi]: (n_ends,),
        and the largest summed motion of two links (:meth:`MotionBound.pair_max`) of it. Cached."""
        a = self.segment(lo)
        b = max(a, self.segment(hi - 1e-12) if hi > lo else a)
        got = self._rates.get((a, b))
        if got is None:
            rate = self.motion[a : b + 1].max(axis=0)
            got = self._rates[(a, b)] = (rate, MotionBound.pair_max(rate))
        return got

    def grid(self, lo: float, hi: float, step: float) -> NDArray[np.float64]:
        """Parameters covering [lo, hi] with consecutive states at most ``step`` radians apart."""
        out = [lo]
        k = self.segment(lo)
        while True:
            end = min(hi, k + 1.0)
            n = max(1, int(math.ceil((end - out[-1]) * self.length[k] / step)))
            out.extend(np.linspace(out[-1], end, n + 1)[1:].tolist())
            if end >= hi:
                break
            k += 1
        return np.array(out)


@njit(cache=True, nogil=True)
def _floors(mem: NDArray[np.float64], a: NDArray[np.int64], b: NDArray[np.int64],
            travel: NDArray[np.float64], travel_mem: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lower bounds (P,) on each pair's distance now: ``mem`` (at the earlier state) less how far
    both ends may have moved between the two, |travel - travel_mem| (n_ends,); b = n_ends: static."""
    out = np.empty(len(mem))
    n = len(travel)
    for r in range(len(mem)):
        d = mem[r] - abs(travel[a[r]] - travel_mem[a[r]])
        if b[r] < n:
            d -= abs(travel[b[r]] - travel_mem[b[r]])
        out[r] = d
    return out


class _Cover:
    """One certification run: covers [0, n - 1] with intervals certified by states' free radii."""

    def __init__(self, cert: ExactCertifier, w: NDArray[np.float64]) -> None:
        self.c = cert
        self.path = _Path(w, cert.bound)
        self.bad: dict[int, tuple[str, Spot]] = {}  # segment -> (outcome, spot)
        self.low = math.inf
        # lower bounds on every counted pair's distance at the last state, metres: the
        # next state's floors are these less the pair's travel between the two
        a, b = cert.gt.counted_pairs()
        self.pair_a, self.pair_b = a, np.where(b >= 0, b, cert.bound.n_ends)  # n_ends: a zero slot
        self.mem = np.full(len(a), -np.inf)
        self.t_mem = self.path.travel(0.0)  # the links' travel up to the state of ``mem``

    def _state(self, u: float, lo: float, hi: float, grow: float = math.inf) -> FreeRadius:
        """Free radius (in u) of the state at u, needed to reach over [lo, hi] (its window), at
        most ``grow`` (a smaller limit is always sound; it keeps the pairs considered few)."""
        rate, pm = self.path.rate(lo, hi)
        need = max(min(u - lo, grow), min(hi - u, grow), 1e-12)
        cap = min(self.c.cap_max, max(need * pm, self.c.tolerance))
        travel = self.path.travel(u)
        floor = _floors(self.mem, self.pair_a, self.pair_b, travel, self.t_mem)
        fr = self.c.gt.free_radii(self.path.point(u), rate, need, cap, floor)[0]
        rows, dist = fr.measured
        if rows:
            floor[list(rows)] = dist
        self.mem, self.t_mem = floor, travel
        return fr

    def _spot(self, u: float, fr: FreeRadius | None) -> Spot:
        k = self.path.segment(u)
        return self.c._spot(k, u - k, self.path.at(u), fr)

    def _mark(self, u: float, outcome: str, spot: Spot) -> None:
        k = self.path.segment(u)
        old = self.bad.get(k)
        if old is None or (outcome == "colliding" and old[0] != "colliding") or \
                (outcome == old[0] == "uncertifiable" and spot.distance < old[1].distance):
            self.bad[k] = (outcome, spot)

    def run(self) -> Certification:
        c, path = self.c, self.path
        t0 = _time.perf_counter()
        n0 = c.gt.n_checked
        end = float(path.n_seg)
        first = self._state(0.0, 0.0, min(end, 1.0)) if end > 0 else None
        gaps: list[tuple[float, float, float, float]] = []
        if end == 0:
            hit = bool(np.asarray(c.gt.check(path.w[:1]), dtype=bool).reshape(1)[0])
            if hit:
                self.bad[-1] = ("colliding", c._spot(-1, 0.0, path.w[0], None))
        else:
            last = self._state(end, max(0.0, end - 1.0), end)
            for u, fr in ((0.0, first), (end, last)):
                assert fr is not None
                if fr.collides:
                    self._mark(u, "colliding", self._spot(u, fr))
            if not (first.collides or last.collides):  # type: ignore[union-attr]
                r0, r1 = first.radius, last.radius  # type: ignore[union-attr]
                self.low = min(first.distance, last.distance)  # type: ignore[union-attr]
                if r0 + r1 < end:
                    gaps.append((r0, end - r1, r0, r1))
        while gaps:
            gaps.extend(self._step(*gaps.pop()))
        return self._verdict(t0, n0)

    def _step(self, lo: float, hi: float, left: float, right: float) -> list[tuple[float, float, float, float]]:
        """Place one state in the gap (lo, hi); return the gaps left (the left one last: popped first)."""
        width = hi - lo
        if width <= 2.0 * min(left, right):
            u = 0.5 * (lo + hi)
        elif left <= right:
            u = lo + left
        else:
            u = hi - right
        fr = self._state(u, lo, hi, GROWTH * max(left, right))
        need = max(u - lo, hi - u)
        if fr.collides or (fr.radius < need and fr.distance < self.c.tolerance):
            if fr.collides:
                self._mark(u, "colliding", self._spot(u, fr))
            else:
                self.low = min(self.low, fr.distance)
                self._mark(u, "uncertifiable", self._spot(u, fr))
                k = self.path.segment(u)
                hit = self.c._probe(self.path, max(lo, k), min(hi, k + 1.0))
                if hit is not None:
                    self._mark(hit, "colliding", self._spot(hit, None))
            # the segment holding u is settled: go on with the rest of the gap
            k = self.path.segment(u)
            out = []
            if hi > k + 1.0:
                out.append((k + 1.0, hi, 0.0, right))
            if lo < k:
                out.append((lo, float(k), left, 0.0))
            return [(a, b, max(x, 1e-9), max(y, 1e-9)) for a, b, x, y in out]
        self.low = min(self.low, fr.distance)
        r = fr.radius
        out = []
        if hi > u + r:
            out.append((u + r, hi, r, right))
        if u - r > lo:
            out.append((lo, u - r, left, r))
        return out

    def _verdict(self, t0: float, n0: int) -> Certification:
        c, path = self.c, self.path
        colliding = sorted(k for k, (o, _) in self.bad.items() if o == "colliding" and k >= 0)
        grazing = sorted(k for k, (o, _) in self.bad.items() if o == "uncertifiable")
        collisions = [self.bad[k][1] for k in sorted(self.bad) if self.bad[k][0] == "colliding"]
        grazes = [self.bad[k][1] for k in grazing]
        if self.bad:
            wp_hit = np.asarray(c.gt.check(path.w), dtype=bool).reshape(len(path.w))
        else:
            wp_hit = np.zeros(len(path.w), dtype=bool)
        verdict = "colliding" if collisions else "uncertifiable" if grazes else "certified"
        return Certification(
            verdict=verdict, tolerance=c.tolerance, states_checked=c.gt.n_checked - n0,
            seconds=_time.perf_counter() - t0, segments=path.n_seg, colliding_segments_=colliding,
            uncertifiable_segments=grazing, collisions=collisions, grazes=grazes,
            waypoint_collides=wp_hit, min_clearance=self.low,
        )


def certify_path(waypoints: Any, ground_truth: GroundTruth, tolerance: float = DEFAULT_TOLERANCE,
                 cap_max: float = CAP_MAX, probe: float = DEFAULT_PROBE) -> Certification:
    """Exact verdict on a path (n, dof) radians; see :class:`ExactCertifier`."""
    return ExactCertifier(ground_truth, tolerance, cap_max, probe).certify(waypoints)
