"""A persistent lazy roadmap: many queries in one static scene, ground truth spent once per edge.

The roadmap is a graph in joint space whose vertices and edges carry what was learned about them:

- the *prior* (a learned checker's verdict on an edge, computed lazily, only for edges a search
  proposes), and
- the *certificate* (ground truth's verdict: a vertex checked, an edge checked at the
  verification resolution, i.e. every state ``a + (b - a) i / k``, ``k = ceil(|b - a| / res)``,
  exactly the states :func:`~dcplan.planning.verify.verify_path` checks for that segment).

A query connects start and goal to their nearest vertices and repeats: shortest path over the
edges not known to collide (certified edges cost less, so proven routes are reused); the learned
prior checks the proposed path's unchecked edges (cheap, batched) and removes those it calls
colliding; ground truth checks the remaining vertices, then the edges in path order, each in the
discrete validator's coarse-to-fine order, stopping at the first collision; a path whose every
edge is certified is returned. When start and goal are not connected, the roadmap grows where the
query goes: a short RRTConnect with the learned checker (corrected by every colliding state ground
truth has found, and trusting ground truth near the endpoints) between them, its tree path added
as a chain of vertices linked to their nearest neighbours; without a prior, uniform samples are
added instead (a LazyPRM). Everything proven stays for later queries.

Without a learned prior (``prior=None``) the same search is the prior-free lazy roadmap: every
unchecked edge is presumed free, so ground truth does all the filtering.
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..errors import CollidingEndpointError, PlanningError
from ..files import atomic_write_bytes
from ..readers import parse_json
from ..scene import Scene
from .checkers import first_collision, single_state_function
from .corrections import Corrections
from .space import check_seconds, edge_states

UNKNOWN, FREE, COLLIDES = 0, 1, 2
FORMAT = "dcplan-roadmap"
VERSION = 2


#: While a learned checker plans, ground truth answers within this distance (rad, joint space) of
#: the start and goal (the model may wrongly call a free endpoint colliding). Measured on a
#: 30-query pareto-0 stream: 1.0 rad 10.8 s, 2.0 rad 7.8-8.4 s, 3.0 rad 7.3-11.7 s in total.
TRUST_RADIUS = 2.0
#: Weight factor of certified edges in the search (< 1: proven routes are reused, so fewer new
#: edges need ground truth). 50-query streams side by side, total / median s: pareto-0 0.5:
#: 30.7 / 0.234, 0.2: 29.2 / 0.188, 0.1: 32.3 / 0.184; pareto-1 0.5: 10.2 / 0.081, 0.2: 7.6 / 0.071,
#: 0.1: 7.4 / 0.068.
CERTIFIED_DISCOUNT = 0.2
#: Radius (rad) of ground truth's corrections (0: none). Off by default: on pareto-0 (50-query
#: streams, one process, side by side) the roadmap with corrections took 32.3 s (radius 0.25) and
#: 35.2 s (0.1) against 26.7 s and 31.3 s without; they block passages the model had right.
HIT_RADIUS = 0.0
#: Spacing of the states the prior checks on an edge, in certification resolutions (8: twice the
#: planning resolution; the model costs ~10 us a state in batches, and ground truth finds what the
#: prior misses between its states in a few checks).
PRIOR_SPACING = 8
#: Growth steps one query may take before it gives up (the caller then plans with ground truth),
#: and growth steps that found no path with the corrected model (its free space does not join
#: start and goal: ground truth planning is the better bet).
MAX_GROWTHS = 12
MAX_FAILED_GROWTHS = 2
#: A growth after k growths of the same query found no path may run grow_time x GROW_ESCALATION^k
#: seconds (RRTConnect's chance to find a narrow passage grows with its time). Measured on the
#: shipped streams (50 queries, quiet machine, roadmap only, `exp` runs side by side): fast-plus
#: prior, pareto-0: escalation 1 fell back to ground truth on query 4 in 2 of 3 runs (9.4, 5.6,
#: 9.2 s), escalation 2 in none of 3 (5.6, 5.8, 5.8 s; grow_time 0.5 throughout: 5.3, 5.9, 5.7 s);
#: paper prior, pareto-0..2, two runs each: 32.0 and 37.4 s at escalation 1, 37.3 and 33.2 s at 2
#: (the spread is its pareto-0 fallbacks, 4-7 a run either way).
GROW_ESCALATION = 2.0
#: Tried on the shipped pareto-0/-2 streams (50 queries, paper model) and not kept, none faster
#: beyond the run-to-run spread (~10 %): judging every new edge with the prior in one batch
#: (pareto-2 10.2 s vs 9.9 s), joining endpoints to 30 neighbours instead of 10 (9.2 vs 9.9 s;
#: pareto-0 19.5 vs 18.5 s), and growing across the gap between the parts of the roadmap that
#: hold start and goal instead of from start to goal (pareto-0 23.0 vs 19.5 s).
#: Searches a query may still run once its growth is spent (the roadmap's other routes; measured on
#: pareto-2, where half the queries have no solution, unbounded searches took the whole budget).
ROUNDS_AFTER_GROWTH = 25


def within(q: NDArray[np.float64], points: NDArray[np.float64], radius: float) -> NDArray[np.bool_]:
    """Whether each state of ``q`` (N, dof) lies within ``radius`` rad of one of ``points`` (K, dof)."""
    if len(points) == 0 or radius <= 0:
        return np.zeros(len(q), dtype=bool)
    return ((q[:, None, :] - points[None, :, :]) ** 2).sum(axis=2).min(axis=1) < radius**2


@njit(cache=True, fastmath=True, nogil=True)
def _within_one(q, points, r2):  # type: ignore[no-untyped-def]
    """Whether ``q`` (dof,) lies closer than sqrt(r2) to one of ``points`` (K, dof): :func:`within`
    for one state, compiled (numpy's reductions cost ~3 us a state, a third of a model check)."""
    for k in range(points.shape[0]):
        d = 0.0
        for j in range(q.shape[0]):
            t = q[j] - points[k, j]
            d += t * t
        if d < r2:
            return True
    return False


@njit(cache=True, nogil=True)
def _astar(indptr, nbr, eid, elen, e_gt, e_prior, v_gt, use_prior, q, s, g, discount):  # type: ignore[no-untyped-def]
    """Predecessors (n,) of an A* search s -> g (-1: not reached); see :meth:`LazyRoadmap.shortest_path`.

    Edge weights are computed on the fly from the verdict arrays (nothing is rewritten per search).
    The heuristic ``discount`` x |q_v - q_g| is consistent (every edge costs at least ``discount``
    x its length), so a vertex is final when it is popped and the search stops at ``g``. The open
    list is a binary heap in two preallocated arrays (one entry per relaxation: at most one per
    directed edge, plus the start), which loads and runs faster than a compiled list of tuples.
    """
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    dof = q.shape[1]
    cap = nbr.shape[0] + 1
    hkey = np.empty(cap)
    hval = np.empty(cap, dtype=np.int64)
    dist[s] = 0.0
    hkey[0], hval[0], size = 0.0, s, 1
    while size > 0:
        u = hval[0]  # pop the smallest key: move the last entry to the root and sift it down
        size -= 1
        kk, vv, i = hkey[size], hval[size], 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and hkey[c + 1] < hkey[c]:
                c += 1
            if hkey[c] >= kk:
                break
            hkey[i], hval[i] = hkey[c], hval[c]
            i = c
        hkey[i], hval[i] = kk, vv
        if closed[u]:
            continue
        if u == g:
            break
        closed[u] = True
        for k in range(indptr[u], indptr[u + 1]):
            v = nbr[k]
            if closed[v] or v_gt[v] == COLLIDES:
                continue
            e = eid[k]
            if e_gt[e] == COLLIDES or (use_prior and e_prior[e] == COLLIDES):
                continue
            nd = dist[u] + (discount if e_gt[e] == FREE else 1.0) * elen[e] + 1e-9
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = u
                d2 = 0.0
                for j in range(dof):
                    t = q[v, j] - q[g, j]
                    d2 += t * t
                key = nd + discount * np.sqrt(d2)
                i = size  # push: append and sift up
                size += 1
                while i > 0:
                    parent = (i - 1) // 2
                    if hkey[parent] <= key:
                        break
                    hkey[i], hval[i] = hkey[parent], hval[parent]
                    i = parent
                hkey[i], hval[i] = key, v
    return pred


class CorrectedChecker:
    """A learned checker corrected by ground truth: ``check(Q) -> bool[N]`` (True = collision).

    - within ``trust_radius`` rad of an ``anchor`` (the query's start and goal, free by the user's
      word and ground truth's) ground truth answers;
    - near a known collision (:class:`~dcplan.planning.corrections.Corrections`: ground truth's
      colliding states, generalised along the joints that place the colliding links) the answer
      is collision;
    - elsewhere the model answers.
    """

    def __init__(
        self,
        model: Any,
        ground_truth: Any,
        anchors: NDArray[np.float64],
        corrections: Corrections | None,
        trust_radius: float,
    ) -> None:
        self.model, self.ground_truth = model, ground_truth
        self.anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, np.shape(anchors)[-1])
        self.corrections = corrections if corrections is not None else Corrections(self.anchors.shape[1], 0.0)
        self.trust_radius = float(trust_radius)
        self._model_one = single_state_function(model)
        self._gt_one = single_state_function(ground_truth)
        self._r2 = self.trust_radius**2 if len(self.anchors) and self.trust_radius > 0 else -1.0
        self.ground_truth_checks = 0

    def check(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.anchors.shape[1])
        trusted = within(q, self.anchors, self.trust_radius)
        out = np.zeros(len(q), dtype=bool)
        if trusted.any():
            out[trusted] = np.asarray(self.ground_truth.check(q[trusted]), dtype=bool)
            self.ground_truth_checks += int(trusted.sum())
        rest = ~trusted
        if rest.any():
            out[rest] = np.asarray(self.model.check(q[rest]), dtype=bool) | self.corrections.near(q[rest])
        return out

    def collides_one(self, q: NDArray[np.float64]) -> bool:
        if _within_one(q, self.anchors, self._r2):
            self.ground_truth_checks += 1
            return bool(self._gt_one(q))
        return bool(self._model_one(q)) or (len(self.corrections) > 0 and self.corrections.near_one(q))


def _require_number(name: str, v: Any, lo: float, hi: float = np.inf, lo_open: bool = False) -> None:
    """PlanningError naming ``name`` unless ``v`` is a finite real number in the range (lo, hi] / [lo, hi]."""
    ok = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and np.isfinite(v)
    ok = ok and (v > lo if lo_open else v >= lo) and v <= hi
    if not ok:
        bound = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise PlanningError(f"{name}: expected a finite number in {bound}, got {v!r}")


@dataclass
class QueryReport:
    """What one roadmap query did.

    Attributes:
        found: a path with every edge certified by ground truth was returned.
        waypoints: (n, dof) radians, the roadmap path (empty when not found).
        rounds: searches run; grown: growth steps; seconds: wall time of the whole query.
        ground_truth_checks: by phase: "endpoints", "vertices", "edges", "growth" (ground truth
            inside the endpoints' trust radius while growing).
        model_states: states the learned prior was asked about (edges and growth).
        edges_rejected_by_prior / edges_rejected_by_ground_truth / edges_certified: counts in
            this query; reused_edges: edges of the returned path proven before its last search.
    """

    found: bool
    waypoints: NDArray[np.float64]
    rounds: int = 0
    grown: int = 0
    seconds: float = 0.0
    ground_truth_checks: dict[str, int] = field(default_factory=dict)
    model_states: int = 0
    edges_rejected_by_prior: int = 0
    edges_rejected_by_ground_truth: int = 0
    edges_certified: int = 0
    reused_edges: int = 0
    path_edges: int = 0
    growth_seconds: float = 0.0
    grown_found: int = 0

    @property
    def total_ground_truth_checks(self) -> int:
        return int(sum(self.ground_truth_checks.values()))

    def as_dict(self) -> dict[str, Any]:
        return {
            "found": self.found,
            "rounds": self.rounds,
            "grown": self.grown,
            "grown_found": self.grown_found,
            "seconds": self.seconds,
            "growth_seconds": self.growth_seconds,
            "ground_truth_checks": dict(self.ground_truth_checks),
            "ground_truth_checks_total": self.total_ground_truth_checks,
            "model_states": self.model_states,
            "edges_rejected_by_prior": self.edges_rejected_by_prior,
            "edges_rejected_by_ground_truth": self.edges_rejected_by_ground_truth,
            "edges_certified": self.edges_certified,
            "reused_edges": self.reused_edges,
            "path_edges": self.path_edges,
        }


class LazyRoadmap:
    """A persistent lazy roadmap of one scene (see the module docstring).

    Args:
        scene: the scene (its fingerprint binds a saved roadmap).
        resolution: certification resolution of edges, radians (the verification resolution:
            a quarter of the planning resolution by default in the callers).
        prior: a learned checker (``check(Q) -> bool[N]``) used as the edge prior, or None for
            the prior-free lazy roadmap.
        prior_resolution: spacing of the states the prior checks on an edge, radians (default
            PRIOR_SPACING x resolution).
        neighbors: edges from each new vertex to its nearest vertices.
        certified_discount: weight factor of certified edges in the search (< 1 prefers reuse).
        trust_radius: while growing, ground truth answers within this distance (rad) of the start
            and goal (the model may wrongly call a user's free endpoint colliding).
        hit_radius: radius (rad) of the corrections: a state this close to a colliding state ground
            truth found, over the joints that place the colliding links, counts as colliding for
            the prior and while growing.
        grow_time: seconds of a query's first learned growth (an RRTConnect that stops at its
            first path); grow_escalation: each growth of the query that found no path multiplies
            the next one's time by this (>= 1; 1: every growth gets ``grow_time``).
        seed: seeds the roadmap's own sampling.
    """

    def __init__(
        self,
        scene: Scene,
        resolution: float,
        prior: Any = None,
        prior_resolution: float | None = None,
        neighbors: int = 10,
        certified_discount: float = CERTIFIED_DISCOUNT,
        trust_radius: float = TRUST_RADIUS,
        hit_radius: float = HIT_RADIUS,
        grow_time: float = 0.25,
        grow_escalation: float = GROW_ESCALATION,
        grow_samples: int = 200,
        tree_neighbors: int = 5,
        max_growths: int = MAX_GROWTHS,
        max_failed_growths: int = MAX_FAILED_GROWTHS,
        seed: int = 0,
    ) -> None:
        positive = {"resolution": resolution, "grow_time": grow_time}
        _require_number("grow_escalation", grow_escalation, lo=1.0, hi=64.0)
        if prior_resolution is not None:
            positive["prior_resolution"] = prior_resolution
        for name, v in positive.items():
            _require_number(name, v, lo=0.0, lo_open=True)
        for name, v in (("trust_radius", trust_radius), ("hit_radius", hit_radius)):
            _require_number(name, v, lo=0.0)
        _require_number("certified_discount", certified_discount, lo=0.0, hi=1.0, lo_open=True)
        for name, v, lo, hi in (("neighbors", neighbors, 1, 1000), ("grow_samples", grow_samples, 1, 100_000),
                                ("tree_neighbors", tree_neighbors, 0, 1000), ("max_growths", max_growths, 1, 10**6),
                                ("max_failed_growths", max_failed_growths, 1, 10**6),
                                ("seed", seed, 0, 2**63 - 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise PlanningError(f"{name}: expected an integer in [{lo}, {hi}], got {v!r}")
        self.scene = scene
        self.dof = scene.dof
        self.resolution = float(resolution)
        self.prior = prior
        self.prior_resolution = float(prior_resolution or PRIOR_SPACING * resolution)
        self.neighbors = int(neighbors)
        self.certified_discount = float(certified_discount)
        self.trust_radius = float(trust_radius)
        self.hit_radius = float(hit_radius)
        self.grow_time = float(grow_time)
        self.grow_escalation = float(grow_escalation)
        self.grow_samples = int(grow_samples)
        self.tree_neighbors = int(tree_neighbors)
        self.max_growths = int(max_growths)
        self.max_failed_growths = int(max_failed_growths)
        self.rng = np.random.default_rng(seed)
        self._seed = int(seed)
        self.q = np.zeros((0, self.dof))
        self.v_gt = np.zeros(0, dtype=np.int8)
        self.ea = np.zeros(0, dtype=np.int64)
        self.eb = np.zeros(0, dtype=np.int64)
        self.elen = np.zeros(0)
        self.e_prior = np.zeros(0, dtype=np.int8)
        self.e_gt = np.zeros(0, dtype=np.int8)
        self.e_prior_at = np.zeros(0, dtype=np.int64)  # corrections counted when the prior judged the edge
        self.corrections = Corrections(self.dof, self.hit_radius)
        self._edge_index: dict[tuple[int, int], int] = {}
        self._adj: Any = None  # the search graph's structure (see _adjacency)
        self.queries = 0

    # ------------------------------------------------------------------ graph

    @property
    def n_vertices(self) -> int:
        return len(self.q)

    @property
    def n_edges(self) -> int:
        return len(self.ea)

    def add_vertices(self, q: NDArray[np.float64], gt_state: int = UNKNOWN) -> NDArray[np.int64]:
        """Append vertices (k, dof); returns their indices."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, self.dof)
        first = len(self.q)
        self.q = np.concatenate([self.q, q])
        self.v_gt = np.concatenate([self.v_gt, np.full(len(q), gt_state, dtype=np.int8)])
        return np.arange(first, first + len(q), dtype=np.int64)

    def add_edges(self, pairs: list[tuple[int, int]], prior: int = UNKNOWN) -> None:
        """Add undirected edges (i, j) not present yet (self-loops ignored)."""
        new_a, new_b = [], []
        for i, j in pairs:
            i, j = int(i), int(j)
            if i == j:
                continue
            key = (min(i, j), max(i, j))
            if key in self._edge_index:
                continue
            self._edge_index[key] = len(self.ea) + len(new_a)
            new_a.append(key[0])
            new_b.append(key[1])
        if not new_a:
            return
        a, b = np.asarray(new_a, dtype=np.int64), np.asarray(new_b, dtype=np.int64)
        self.ea = np.concatenate([self.ea, a])
        self.eb = np.concatenate([self.eb, b])
        self.elen = np.concatenate([self.elen, np.linalg.norm(self.q[a] - self.q[b], axis=1)])
        self.e_prior = np.concatenate([self.e_prior, np.full(len(a), prior, dtype=np.int8)])
        self.e_gt = np.concatenate([self.e_gt, np.zeros(len(a), dtype=np.int8)])
        self.e_prior_at = np.concatenate([self.e_prior_at, np.zeros(len(a), dtype=np.int64)])

    def connect(self, idx: NDArray[np.int64], k: int | None = None) -> None:
        """Edges from each vertex in ``idx`` to its ``k`` nearest vertices not known to collide."""
        k = self.neighbors if k is None else k
        usable = np.flatnonzero(self.v_gt != COLLIDES)
        kk = min(k, len(usable) - 1)
        if kk < 1 or len(idx) == 0:
            return
        pts = self.q[usable]
        sq = (pts**2).sum(axis=1)
        pairs: list[tuple[int, int]] = []
        for start in range(0, len(idx), 512):
            chunk = np.asarray(idx[start : start + 512])
            x = self.q[chunk]
            d2 = (x**2).sum(axis=1)[:, None] + sq[None, :] - 2.0 * x @ pts.T
            d2[usable[None, :] == chunk[:, None]] = np.inf
            nn = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
            for r, v in enumerate(chunk):
                pairs.extend((int(v), int(usable[j])) for j in nn[r] if np.isfinite(d2[r, j]))
        self.add_edges(pairs)

    def _adjacency(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Both directions of every edge by source vertex: (indptr (n + 1,), neighbour, edge id),
        rebuilt only when vertices or edges were added (a search runs after every rejected edge)."""
        n, m = self.n_vertices, self.n_edges
        if self._adj is None or len(self._adj[0]) != n + 1 or len(self._adj[1]) != 2 * m:
            rows, cols = np.r_[self.ea, self.eb], np.r_[self.eb, self.ea]
            order = np.argsort(rows, kind="stable")
            indptr = np.r_[0, np.cumsum(np.bincount(rows, minlength=n))].astype(np.int64)
            self._adj = (indptr, cols[order].astype(np.int64), np.r_[np.arange(m), np.arange(m)][order].astype(np.int64))
        return self._adj

    def shortest_path(self, s: int, g: int, use_prior: bool = True) -> list[int] | None:
        """Vertex indices of the cheapest s -> g path over usable edges, or None.

        An edge is usable unless ground truth, or (with ``use_prior``) the prior, found it colliding,
        or ground truth found one of its vertices colliding; it costs its length, times
        ``certified_discount`` when certified. A* (:func:`_astar`) with the heuristic
        ``certified_discount`` x the straight distance to ``g`` (never above the true cost), so the
        answer is a shortest path, found without settling the whole graph.
        """
        if self.n_edges == 0:
            return None
        if s == g:
            return [s]
        indptr, nbr, eid = self._adjacency()
        pred = _astar(indptr, nbr, eid, self.elen, self.e_gt, self.e_prior, self.v_gt, bool(use_prior),
                      self.q, int(s), int(g), self.certified_discount)
        if pred[g] < 0:
            return None
        path = [g]
        while path[-1] != s:
            path.append(int(pred[path[-1]]))
        return path[::-1]

    def edge_id(self, i: int, j: int) -> int:
        return self._edge_index[(min(i, j), max(i, j))]

    # ------------------------------------------------------------------ query

    def query(
        self,
        ground_truth: Any,
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        time: float = 10.0,
        max_rounds: int = 10_000,
    ) -> QueryReport:
        """Find a path start -> goal whose every edge ground truth certifies (see the module doc).

        ``start`` and ``goal`` (dof,) radians must be free under ground truth (PlanningError if not).
        Returns a :class:`QueryReport`; ``found`` False when ``time`` seconds ran out.
        """
        time = check_seconds(time)
        t0 = _time.perf_counter()
        gt_one = single_state_function(ground_truth)
        rep = QueryReport(found=False, waypoints=np.zeros((0, self.dof)),
                          ground_truth_checks={"endpoints": 0, "vertices": 0, "edges": 0, "corrections": 0, "growth": 0})
        ends = np.stack([np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)])
        for what, q in zip(("start", "goal"), ends):
            rep.ground_truth_checks["endpoints"] += 1
            if gt_one(q):
                raise CollidingEndpointError(f"{what} configuration is in collision according to ground truth")
        self.queries += 1
        s, g = (self.vertex(q) for q in ends)
        use_prior = self.prior is not None
        spent_at = None  # the round at which growth was spent
        while rep.rounds < max_rounds and _time.perf_counter() - t0 < time:
            rep.rounds += 1
            if spent_at is None and self._growth_spent(rep):
                spent_at = rep.rounds
            if spent_at is not None and rep.rounds - spent_at > ROUNDS_AFTER_GROWTH:
                break  # the roadmap does not reach this query: the caller's fallback plans it
            path = self.shortest_path(s, g, use_prior)
            if path is None:
                if spent_at is not None:
                    break
                self._grow(ground_truth, ends, (s, g), rep, deadline=t0 + time)
                continue
            eids = [self.edge_id(a, b) for a, b in zip(path[:-1], path[1:])]
            if use_prior and self._prior_rejects(eids, s, g, rep):
                continue
            if self._vertices_collide(path, ground_truth, gt_one, rep):
                continue
            before = {e for e in eids if self.e_gt[e] == FREE}
            if self._edges_collide(eids, ground_truth, gt_one, rep):
                continue
            rep.reused_edges = len(before)
            rep.found = True
            rep.waypoints = self.q[path].copy()
            rep.path_edges = len(eids)
            break
        rep.seconds = _time.perf_counter() - t0
        return rep

    def _growth_spent(self, rep: QueryReport) -> bool:
        return rep.grown >= self.max_growths or rep.grown - rep.grown_found >= self.max_failed_growths

    def vertex(self, q: NDArray[np.float64]) -> int:
        """The vertex at ``q`` (dof,), free by ground truth (an endpoint), or a new one joined to its neighbours."""
        if self.n_vertices:
            d2 = ((self.q - q) ** 2).sum(axis=1)
            i = int(np.argmin(d2))
            if d2[i] < 1e-18:
                self.v_gt[i] = FREE
                return i
        v = self.add_vertices(q[None], FREE)
        self.connect(v)
        return int(v[0])

    def _prior_rejects(self, eids: list[int], s: int, g: int, rep: QueryReport) -> bool:
        """Check the path's edges ground truth has not seen with the prior; report whether any collides.

        The prior is the model and the corrections: an edge the model has judged before is only
        re-checked against the corrections found since.
        """
        todo = [e for e in eids if self.e_gt[e] == UNKNOWN and (
            self.e_prior[e] == UNKNOWN or (self.e_prior[e] == FREE and self.e_prior_at[e] < len(self.corrections)))]
        if not todo:
            return False
        ends = self.q[[s, g]]
        parts, owner = [], []
        for e in todo:
            q = edge_states(self.q[self.ea[e]], self.q[self.eb[e]], self.prior_resolution)
            q = q[~within(q, ends, self.trust_radius)]  # near the user's endpoints ground truth decides
            parts.append(q)
            owner.append(np.full(len(q), e))
        q, owner_of = np.concatenate(parts), np.concatenate(owner)
        hits = np.zeros(len(q), dtype=bool)
        if len(q):
            new = self.e_prior[owner_of] == UNKNOWN
            if new.any():
                hits[new] = np.asarray(self.prior.check(q[new]), dtype=bool)
                rep.model_states += int(new.sum())
            since = 0 if new.any() else int(min(self.e_prior_at[e] for e in todo))
            hits |= self.corrections.near(q, since=since)
        bad_edges = {int(e) for e in owner_of[hits]}
        for e in todo:
            self.e_prior[e] = COLLIDES if e in bad_edges else FREE
            self.e_prior_at[e] = len(self.corrections)
        rep.edges_rejected_by_prior += len(bad_edges)
        return bool(bad_edges)

    def _learn(self, ground_truth: Any, x: NDArray[np.float64], rep: QueryReport) -> None:
        """A state ground truth found colliding becomes a correction (naming its pairs costs a check)."""
        if self.corrections.radius <= 0:  # corrections off: nothing to learn
            return
        if self.corrections.learn(ground_truth, x):
            rep.ground_truth_checks["corrections"] += 1

    def _vertices_collide(self, path: list[int], ground_truth: Any, gt_one: Any, rep: QueryReport) -> bool:
        bad = False
        for v in path:
            if self.v_gt[v] == UNKNOWN:
                rep.ground_truth_checks["vertices"] += 1
                hit = bool(gt_one(self.q[v]))
                self.v_gt[v] = COLLIDES if hit else FREE
                if hit:
                    self._learn(ground_truth, self.q[v], rep)
                    bad = True
        return bad

    def _edges_collide(self, eids: list[int], ground_truth: Any, gt_one: Any, rep: QueryReport) -> bool:
        for e in eids:
            if self.e_gt[e] != UNKNOWN:
                continue
            q = edge_states(self.q[self.ea[e]], self.q[self.eb[e]], self.resolution)
            row, checked = first_collision(gt_one, q)
            rep.ground_truth_checks["edges"] += checked
            if row is None:
                self.e_gt[e] = FREE
                rep.edges_certified += 1
            else:
                self.e_gt[e] = COLLIDES
                self._learn(ground_truth, q[row], rep)
                rep.edges_rejected_by_ground_truth += 1
                return True
        return False

    def _grow(self, ground_truth: Any, ends: NDArray[np.float64], ids: tuple[int, int], rep: QueryReport,
              deadline: float) -> None:
        t0 = _time.perf_counter()
        rep.grown += 1
        if self.prior is None:
            new = self.add_vertices(self.rng.uniform(self.scene.lower, self.scene.upper, (self.grow_samples, self.dof)))
            self.connect(new)
        else:
            self._grow_with_prior(ground_truth, ends, ids, rep, deadline)
        rep.growth_seconds += _time.perf_counter() - t0

    def _grow_with_prior(self, ground_truth: Any, ends: NDArray[np.float64], ids: tuple[int, int], rep: QueryReport,
                         deadline: float) -> None:
        """A short RRTConnect with the corrected learned checker; its trees join the roadmap."""
        from .plan import plan

        checker = CorrectedChecker(self.prior, ground_truth, ends, self.corrections, self.trust_radius)
        failed = rep.grown - 1 - rep.grown_found  # this query's growths so far that found no path
        budget = max(0.01, min(self.grow_time * self.grow_escalation**failed, deadline - _time.perf_counter()))
        seed = int(self.rng.integers(1 << 30))
        try:
            r = plan(self.scene, checker, ends[0], ends[1], time=budget, seed=seed, simplify=False,
                     interpolate=False, stop_on_first=True, name="roadmap-growth", planner_data=True)
        except PlanningError:  # the corrected checker calls an endpoint colliding: cannot happen
            return             # (ground truth answers there), kept for safety
        rep.ground_truth_checks["growth"] += checker.ground_truth_checks
        rep.model_states += r.counts.states + r.counts.motion_states
        assert r.graph is not None
        states, edges, tree_ends = r.graph
        s_idx, g_idx = ids
        rep.grown_found += int(r.exact)
        if r.exact and len(r.waypoints) > 2:  # found: the path joins the roadmap as a chain
            inner = self.add_vertices(r.waypoints[1:-1])
            chain = [s_idx, *inner.tolist(), g_idx]
            self.add_edges(list(zip(chain[:-1], chain[1:])), prior=FREE)
            self.connect(inner)
            return
        # not found: the trees (model-free states and edges around the endpoints) join the roadmap
        self.add_tree(states, edges, tree_ends, ids)

    def add_tree(self, states: NDArray[np.float64], edges: NDArray[np.int64], tree_ends: NDArray[np.int64],
                 ids: tuple[int, int], vertex_state: int = UNKNOWN) -> None:
        """Add a planner's graph (states (n, dof), edges (m, 2), its [start, goal] state indices).

        The graph's start and goal become the query's vertices ``ids``; its other states join as
        vertices (``vertex_state``: FREE when ground truth planned them), its edges with a free
        prior (the planner's checker found them free at the planning resolution; ground truth
        still certifies them before a path uses them), and each new vertex is linked to its
        ``tree_neighbors`` nearest vertices.
        """
        if self.tree_neighbors <= 0 or len(states) == 0:
            return
        index = np.full(len(states), -1, dtype=np.int64)
        for end, v in zip(tree_ends, ids):
            if end >= 0:
                index[end] = v
        rest = np.flatnonzero(index < 0)
        index[rest] = self.add_vertices(states[rest], vertex_state)
        self.add_edges([(int(index[a]), int(index[b])) for a, b in edges], prior=FREE)
        self.connect(index[rest], k=self.tree_neighbors)

    # ------------------------------------------------------------------ persistence

    def stats(self) -> dict[str, Any]:
        return {
            "vertices": self.n_vertices,
            "edges": self.n_edges,
            "vertices_free": int((self.v_gt == FREE).sum()),
            "vertices_colliding": int((self.v_gt == COLLIDES).sum()),
            "edges_certified": int((self.e_gt == FREE).sum()),
            "edges_colliding": int((self.e_gt == COLLIDES).sum()),
            "edges_prior_colliding": int((self.e_prior == COLLIDES).sum()),
            "corrections": len(self.corrections),
            "queries": self.queries,
        }

    def settings(self) -> dict[str, Any]:
        """The constructor settings (saved with the roadmap)."""
        return {
            "resolution": self.resolution,
            "prior_resolution": self.prior_resolution,
            "neighbors": self.neighbors,
            "certified_discount": self.certified_discount,
            "trust_radius": self.trust_radius,
            "hit_radius": self.hit_radius,
            "grow_time": self.grow_time,
            "grow_escalation": self.grow_escalation,
            "grow_samples": self.grow_samples,
            "tree_neighbors": self.tree_neighbors,
            "max_growths": self.max_growths,
            "max_failed_growths": self.max_failed_growths,
            "seed": self._seed,
        }

    def add_certified_path(self, waypoints: NDArray[np.float64]) -> None:
        """Add a path ground truth certified at this roadmap's resolution (e.g. a fallback's)."""
        w = np.asarray(waypoints, dtype=np.float64).reshape(-1, self.dof)
        if len(w) < 2:
            return
        idx = self.add_vertices(w, FREE)
        pairs = list(zip(idx[:-1].tolist(), idx[1:].tolist()))
        self.add_edges(pairs, prior=FREE)
        for i, j in pairs:
            self.e_gt[self.edge_id(i, j)] = FREE
        self.connect(idx)

    def save(self, path: str | Path, model_id: str | None = None) -> None:
        """Write the roadmap (safetensors + JSON header bound to the scene and the prior), atomically."""
        from safetensors.numpy import save as st_save

        header = {
            "format": FORMAT,
            "version": VERSION,
            "scene": {"name": self.scene.name, "fingerprint": self.scene.fingerprint, "dof": self.dof},
            "prior": model_id,
            "settings": self.settings(),
            "queries": self.queries,
            "stats": self.stats(),
        }
        tensors = {
            "q": np.ascontiguousarray(self.q), "v_gt": self.v_gt, "ea": self.ea, "eb": self.eb,
            "e_prior": self.e_prior, "e_gt": self.e_gt,
            "hits": np.ascontiguousarray(self.corrections.q), "hit_masks": self.corrections.mask.astype(np.uint8),
        }
        atomic_write_bytes(path, st_save(tensors, metadata={"dcplan": json.dumps(header)}))

    @classmethod
    def load(cls, path: str | Path, scene: Scene, prior: Any = None, model_id: str | None = None,
             resolution: float | None = None) -> LazyRoadmap:
        """Read a roadmap file for ``scene`` and ``prior`` (identified by ``model_id``).

        Raises PlanningError naming the file when it is unreadable, of another scene, of another
        prior model, of another certification resolution, or inconsistent.
        """
        from safetensors import safe_open

        path = Path(path)
        where = f"{path}"
        try:
            with safe_open(str(path), framework="numpy") as fh:
                meta = fh.metadata() or {}
                arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118
            header = parse_json(meta["dcplan"])
        except FileNotFoundError:
            raise PlanningError(f"{where}: no such memory file") from None
        except Exception as exc:  # noqa: BLE001  (safetensors and json raise their own types)
            raise PlanningError(f"{where}: not a readable dcplan memory file ({type(exc).__name__}: {exc})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT or header.get("version") != VERSION:
            raise PlanningError(f"{where}: not a dcplan memory file (header format is not {FORMAT!r} v{VERSION})")
        of = header.get("scene") if isinstance(header.get("scene"), dict) else {}
        if of.get("fingerprint") != scene.fingerprint:
            raise PlanningError(f"{where}: memory of scene {of.get('name')!r} (fingerprint {of.get('fingerprint')}), "
                                f"expected scene {scene.name!r} ({scene.fingerprint})")
        if header.get("prior") != model_id:
            raise PlanningError(f"{where}: memory built with another learned prior ({header.get('prior')}), "
                                f"this checker is {model_id}; use a new memory file for a new model")
        settings = header.get("settings")
        if not isinstance(settings, dict):
            raise PlanningError(f"{where}: field settings: expected an object")
        try:
            rm = cls(scene, prior=prior, **settings)
        except (TypeError, PlanningError) as exc:
            raise PlanningError(f"{where}: field settings: {exc}") from None
        if resolution is not None and not np.isclose(rm.resolution, resolution, rtol=1e-9):
            raise PlanningError(f"{where}: certified at {rm.resolution} rad, this run verifies at "
                                f"{resolution} rad; use a new memory file")
        queries = header.get("queries", 0)
        if isinstance(queries, bool) or not isinstance(queries, int) or queries < 0:
            raise PlanningError(f"{where}: field queries: expected an integer >= 0, got {queries!r}")
        need = {"q": 2, "v_gt": 1, "ea": 1, "eb": 1, "e_prior": 1, "e_gt": 1, "hits": 2, "hit_masks": 2}
        for k, nd in need.items():
            if k not in arrays or arrays[k].ndim != nd:
                raise PlanningError(f"{where}: tensor {k!r} missing or of the wrong rank")
        q, hits = arrays["q"].astype(np.float64), arrays["hits"].astype(np.float64)
        n, m = len(q), len(arrays["ea"])
        hit_masks = arrays["hit_masks"]
        ok = (q.shape[1] == scene.dof and hits.shape[1] == scene.dof and hit_masks.shape == hits.shape
              and (hit_masks.size == 0 or int(hit_masks.min()) >= 0 and int(hit_masks.max()) <= 1)
              and len(arrays["v_gt"]) == n
              and all(len(arrays[k]) == m for k in ("eb", "e_prior", "e_gt"))
              and np.isfinite(q).all() and np.isfinite(hits).all())
        ea, eb = arrays["ea"].astype(np.int64), arrays["eb"].astype(np.int64)
        if ok and m:  # edges stored once, as (i, j) with 0 <= i < j < n
            ok = bool(ea.min() >= 0 and eb.max() < n and (ea < eb).all()
                      and len(np.unique(ea * n + eb)) == m)
        states = [arrays[k] for k in ("v_gt", "e_prior", "e_gt")]
        ok = ok and all(s.size == 0 or (s.min() >= UNKNOWN and s.max() <= COLLIDES) for s in states)
        if not ok:
            raise PlanningError(f"{where}: inconsistent memory tensors (shapes, indices or values)")
        rm.q = q
        rm.corrections.extend(hits, hit_masks.astype(bool))
        rm.v_gt, rm.e_prior, rm.e_gt = (s.astype(np.int8) for s in states)
        rm.ea, rm.eb = ea, eb
        rm.e_prior_at = np.zeros(m, dtype=np.int64)  # judged before any correction: re-checked once
        rm.elen = np.linalg.norm(q[ea] - q[eb], axis=1) if m else np.zeros(0)
        rm._edge_index = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(ea, eb))}
        rm.queries = queries
        return rm
