"""The exact collision checker (PyBullet), batched, with parallel labelling over processes.

Pair rules (the paper's accompanying code): a configuration collides when any checked pair has
signed distance < 0 (touching is free). Checked pairs: every link and base of arm i against every
link and base of arm j (i < j); every link and base of every arm against every obstacle. When the
scene enables them, also non-adjacent link pairs within one arm (``self_collision``) and every arm
link except the base against the floor plane z = 0 (``floor``). Obstacle-obstacle is never checked.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Iterator
from itertools import chain
from typing import Any
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .scene import Scene
from .world import World, quiet_pybullet_import

BASE = -1  # PyBullet's link index of a body's base
#: Contacts shallower than this (metres) are confirmed by a fresh closest-point query (see
#: ``GroundTruth._penetrates``): PyBullet's persistent contact points make grazing verdicts depend
#: on the state checked before.
SHALLOW = 1e-3


@dataclass(frozen=True)
class PairClearances:
    """The counted pairs closer than ``cap`` at one configuration (:meth:`GroundTruth.pair_clearances`).

    Ends are flat arm-link indices ``arm * links_per_arm + link`` (link 0 = the base ``link_0``,
    i = PyBullet link i - 1); ``b`` is -1 for a static body (obstacle or floor). Pairs not listed
    are at least ``cap`` apart.
    """

    a: NDArray[np.int64]  # (P,)
    b: NDArray[np.int64]  # (P,), -1 = static
    distance: NDArray[np.float64]  # (P,) metres, signed: < 0 penetrating
    cap: float  # metres
    n_ends: int  # arms * links_per_arm: the range of a and b

    @property
    def clearance(self) -> float:
        """The smallest distance, or ``cap`` when no pair is closer (metres)."""
        return min(self.cap, float(self.distance.min())) if len(self.distance) else self.cap


@dataclass(frozen=True)
class _Candidates:
    """Counted (body, link) pairs, one row each (P rows), for :meth:`GroundTruth._pair_distances`.

    ``moving``: the (body, link) of every arm link, in flat order (E of them); ``calls``: per row
    the (body_a, body_b, link_a, link_b) of its closest-point query; ``a``, ``b``: flat ends (P,)
    (-1 = static); ``row_arm`` (E, E) and ``row_static`` (E, S): the row of each counted pair of
    arm links and of arm link and static body (-1: not counted).
    """

    moving: list[tuple[int, int]]
    calls: list[tuple[int, int, int, int]]
    a: NDArray[np.int64]
    b: NDArray[np.int64]
    row_arm: NDArray[np.int64]
    row_static: NDArray[np.int64]
    static_lo: NDArray[np.float64]  # (S, 3)
    static_hi: NDArray[np.float64]
    no_floor: NDArray[np.float64]  # (P,) -inf: no known lower bound on any pair's distance
    fk_boxes: Any = None  # a dcplan.linkboxes.LinkBoxes where the chain allows (else PyBullet's AABBs)


@dataclass(frozen=True)
class FreeRadius:
    """One answer of :meth:`GroundTruth.free_radii`: the radius s (parameter units), the limiting
    pair's flat ends (b = -1 static; None when ``limit`` or the cap binds), its distance (metres,
    inf when none limits) and whether that pair collides (then s = 0)."""

    radius: float
    pair: tuple[int, int] | None
    distance: float
    collides: bool
    #: the pairs measured: their rows (see :meth:`GroundTruth.counted_pairs`) and a lower bound on
    #: each one's distance, metres (the distance itself, or the query's bound when none was closer)
    measured: tuple[tuple[int, ...], tuple[float, ...]] = ((), ())


@njit(cache=True, nogil=True)
def _radius_candidates(boxes: NDArray[np.float64], static_lo: NDArray[np.float64], static_hi: NDArray[np.float64],
                       row_arm: NDArray[np.int64], row_static: NDArray[np.int64], motion: NDArray[np.float64],
                       limit: float, floor: NDArray[np.float64]
                       ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Counted pairs that may allow a radius below ``limit``: rows, lower bounds (AABB gap over
    summed motion, or a known ``floor`` (P,) on the distance when larger) and summed motions, sorted by lower bound. Pairs that do not move are kept
    (lower bound 0) only where their AABBs touch: only there can they collide."""
    e, s = row_static.shape
    rows = np.empty(e * e + e * s, dtype=np.int64)
    lbs = np.empty(e * e + e * s)
    sums = np.empty(e * e + e * s)
    n = 0
    for i in range(e):
        for j in range(e + s):
            if j < e:
                r = row_arm[i, j]
                if r < 0:
                    continue
                msum = motion[i] + motion[j]
            else:
                r = row_static[i, j - e]
                if r < 0:
                    continue
                msum = motion[i]
            d2 = 0.0
            for k in range(3):
                if j < e:
                    g = max(boxes[j, 0, k] - boxes[i, 1, k], boxes[i, 0, k] - boxes[j, 1, k], 0.0)
                else:
                    g = max(static_lo[j - e, k] - boxes[i, 1, k], boxes[i, 0, k] - static_hi[j - e, k], 0.0)
                d2 += g * g
            gap = max(np.sqrt(d2), floor[r])
            if msum <= 0.0:
                lb = 0.0 if gap <= 0.0 else np.inf  # still: may it collide here?
            else:
                lb = gap / msum
            if lb < limit:
                rows[n] = r
                lbs[n] = lb
                sums[n] = msum
                n += 1
    order = np.argsort(lbs[:n])
    return rows[:n][order], lbs[:n][order], sums[:n][order]


@njit(cache=True, nogil=True)
def _near_rows(boxes: NDArray[np.float64], static_lo: NDArray[np.float64], static_hi: NDArray[np.float64],
               row_arm: NDArray[np.int64], row_static: NDArray[np.int64], cap: float) -> NDArray[np.int64]:
    """Rows of the counted pairs whose AABBs (arm links (E, 2, 3); statics (S, 3) corners) lie
    within ``cap`` metres of each other: the only pairs that can be closer than ``cap``."""
    e, s = row_static.shape
    out = np.empty(e * e + e * s, dtype=np.int64)
    n = 0
    cap2 = cap * cap
    for i in range(e):
        for j in range(e):
            r = row_arm[i, j]
            if r >= 0:
                d2 = 0.0
                for k in range(3):
                    g = max(boxes[j, 0, k] - boxes[i, 1, k], boxes[i, 0, k] - boxes[j, 1, k], 0.0)
                    d2 += g * g
                if d2 <= cap2:
                    out[n] = r
                    n += 1
        for j in range(s):
            r = row_static[i, j]
            if r >= 0:
                d2 = 0.0
                for k in range(3):
                    g = max(static_lo[j, k] - boxes[i, 1, k], boxes[i, 0, k] - static_hi[j, k], 0.0)
                    d2 += g * g
                if d2 <= cap2:
                    out[n] = r
                    n += 1
    return out[:n]


def _fk_boxes(scene: Scene, world: World) -> Any:
    """Compiled link boxes for ``scene`` (:class:`dcplan.linkboxes.LinkBoxes`), or None where its
    chain is not one the kernel does or its links do not match the world's bodies."""
    from .linkboxes import LinkBoxes

    boxes = LinkBoxes(scene)
    return boxes if boxes.available and boxes.n == len(world.arms) * (world.n_links + 1) else None


def _cap(cap: float) -> float:
    """``cap`` as a float, or ValueError naming it unless finite and > 0 (metres)."""
    try:
        value = float(cap)
    except (TypeError, ValueError):
        raise ValueError(f"cap: expected a finite distance > 0 m, got {cap!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"cap: expected a finite distance > 0 m, got {cap!r}")
    return value


class GroundTruth:
    """Exact checker for one scene: ``check(Q) -> bool[N]``, True = in collision.

    Owns one PyBullet DIRECT client, created on first use. Not thread-safe; for many
    configurations use :func:`label`, which spreads the work over processes.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._world: World | None = None
        self.n_checked = 0
        self.seconds = 0.0  # wall time spent inside check / collides_one / clearances
        self._cand: _Candidates | None = None
        self._cand_world: World | None = None

    @property
    def world(self) -> World:
        if self._world is None:
            self._world = World.build(self.scene)
        return self._world

    def check(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Collision labels (N,) bool for configurations (N, dof) or (dof,) radians."""
        t0 = time.perf_counter()
        q = np.asarray(q, dtype=np.float64)
        single = q.ndim == 1
        q2 = q.reshape(-1, self.scene.dof)
        out = np.fromiter((self._check_one(row) for row in q2), dtype=bool, count=len(q2))
        self.n_checked += len(q2)
        self.seconds += time.perf_counter() - t0
        return out[0] if single else out  # type: ignore[return-value]

    __call__ = check

    def collides_one(self, q: NDArray[np.float64]) -> bool:
        """Whether one configuration (dof,) radians collides (counted and timed like ``check``)."""
        t0 = time.perf_counter()
        hit = self._check_one(q)
        self.n_checked += 1
        self.seconds += time.perf_counter() - t0
        return hit

    def _check_one(self, q: NDArray[np.float64]) -> bool:
        import pybullet as p

        w = self.world
        w.set_configuration(q)
        p.performCollisionDetection(physicsClientId=w.client)
        for c in p.getContactPoints(physicsClientId=w.client):
            if self._penetrates(c):
                return True
        return False

    def _penetrates(self, c: tuple) -> bool:
        """Whether contact point ``c`` (PyBullet's tuple) is a counted collision at the current state.

        A shallow contact (depth under :data:`SHALLOW` metres) is confirmed by a fresh closest-point
        query of its pair: PyBullet keeps contact points from earlier states in its persistent
        manifolds, so a grazing state could otherwise be called colliding or not depending on the
        state checked before it (measured: -0.09 mm reported after the neighbouring edge state,
        +0.25 mm by closest points, free when checked first). Deeper contacts are taken as they are.
        """
        import pybullet as p

        if not (c[8] < 0.0 and self._counts(c[1], c[3], c[2], c[4])):
            return False
        if c[8] < -SHALLOW:
            return True
        near = p.getClosestPoints(c[1], c[2], 0.0, linkIndexA=c[3], linkIndexB=c[4], physicsClientId=self.world.client)
        return any(k[8] < 0.0 for k in near)

    def colliding_pairs(self, q: NDArray[np.float64]) -> set[tuple[tuple[int, int], tuple[int, int] | None]]:
        """Counted contacts at one configuration ``q`` (dof,) radians, as pairs of arm links.

        Each pair is ``((arm, link), other)``: arm in scene order, link a URDF link index along
        the chain (0 = the base ``link_0``, i = PyBullet link i - 1); ``other`` is the second arm
        link, or None for an obstacle or the floor. Empty exactly when :meth:`check` says free.
        Not counted in ``n_checked`` (callers ask about states they have just checked).
        """
        import pybullet as p

        w = self.world
        w.set_configuration(np.asarray(q, dtype=np.float64).reshape(self.scene.dof))
        p.performCollisionDetection(physicsClientId=w.client)
        arm_of = {body: i for i, body in enumerate(w.arms)}
        pairs: set[tuple[tuple[int, int], tuple[int, int] | None]] = set()
        for c in p.getContactPoints(physicsClientId=w.client):
            if self._penetrates(c):
                ends = sorted((arm_of[b], link - BASE) for b, link in ((c[1], c[3]), (c[2], c[4])) if b in arm_of)
                pairs.add((ends[0], ends[1] if len(ends) > 1 else None))
        return pairs

    def colliding_links(self, q: NDArray[np.float64]) -> set[tuple[int, int]]:
        """Arm links ``(arm, link)`` in a counted contact at ``q`` (see :meth:`colliding_pairs`).

        Empty exactly when :meth:`check` says free. Used by the viewer to colour the links that collide.
        """
        return {end for pair in self.colliding_pairs(q) for end in pair if end is not None}

    def collision_masks(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """For each counted contact at ``q`` (dof,), the joints that place its links: (P, dof) bool.

        A link ``i`` of an arm is placed by that arm's first ``i`` joints (0 for the base), so any
        configuration that agrees with ``q`` on a row's joints puts the pair's links where they
        collide at ``q``. Rows with no joint (two static bases) are left out. Counted and timed
        as one check.
        """
        t0 = time.perf_counter()
        k = len(self.world.joints)
        rows = []
        for pair in self.colliding_pairs(q):
            m = np.zeros(self.scene.dof, dtype=bool)
            for end in pair:
                if end is not None:
                    arm, link = end
                    m[arm * k : arm * k + min(link, k)] = True
            if m.any():
                rows.append(m)
        self.n_checked += 1
        self.seconds += time.perf_counter() - t0
        return np.array(rows, dtype=bool).reshape(-1, self.scene.dof)

    # ------------------------------------------------------------------ clearances

    def clearances(self, q: NDArray[np.float64], cap: float) -> NDArray[np.float64]:
        """Clearance (N,) metres of configurations (N, dof) or (dof,) radians: the smallest signed
        distance over every pair counted by the scene's rules (as :meth:`check`), capped at ``cap``
        metres (pairs farther than ``cap`` are not measured; the value is then ``cap``). Negative
        when colliding (touching, 0, is free). Counted and timed like :meth:`check`.
        """
        cap = _cap(cap)
        t0 = time.perf_counter()
        q = np.asarray(q, dtype=np.float64)
        single = q.ndim == 1
        q2 = q.reshape(-1, self.scene.dof)
        out = np.empty(len(q2))
        for i, row in enumerate(q2):
            self.world.set_configuration(row)
            d = self._pair_distances(cap)[2]
            out[i] = min(cap, float(d.min())) if len(d) else cap
        self.n_checked += len(q2)
        self.seconds += time.perf_counter() - t0
        return out[0] if single else out  # type: ignore[return-value]

    def pair_clearances(self, q: NDArray[np.float64], cap: float) -> PairClearances:
        """Every counted pair closer than ``cap`` metres at one configuration ``q`` (dof,) radians.

        Counted and timed as one check. The smallest distance is :meth:`clearances` (below ``cap``).
        """
        cap = _cap(cap)
        t0 = time.perf_counter()
        self.world.set_configuration(np.asarray(q, dtype=np.float64).reshape(self.scene.dof))
        a, b, d = self._pair_distances(cap)
        self.n_checked += 1
        self.seconds += time.perf_counter() - t0
        return PairClearances(a, b, d, cap, len(self.world.arms) * (self.world.n_links + 1))

    def counted_pairs(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Flat ends (P,), (P,) of every pair the scene's rules count (b = -1: static), in the row
        order of ``floor`` in :meth:`free_radii` and of :attr:`FreeRadius.measured`."""
        cand = self._candidates()
        return cand.a, cand.b

    def free_radii(self, q: NDArray[np.float64], motion: NDArray[np.float64], limit: NDArray[np.float64],
                   cap: float, floor: NDArray[np.float64] | None = None) -> list[FreeRadius]:
        """How far the links may move from one configuration ``q`` (dof,) radians before any counted
        pair could close its distance, for K motions at once.

        Row k of ``motion`` (K, links) gives each link's largest displacement (metres) per unit of
        some parameter s (flat arm-link indices as in :class:`PairClearances`). Result k is the
        largest s <= ``limit[k]`` with ``d_ij > s (motion_i + motion_j)`` for every counted pair
        (an obstacle's motion is 0), so no pair can touch within it. Pairs are measured only where
        their AABB gap allows a smaller s, nearest first, and only up to ``cap`` metres (a pair
        further than ``cap`` allows ``cap / (motion_i + motion_j)``); pairs that do not move, only
        where their AABBs touch. ``floor`` (P,) metres, optional: known lower bounds on each counted
        pair's distance at ``q`` (from a nearby state; -inf where unknown), used like the AABB gap.
        ``collides`` (then s = 0) is exactly :meth:`check`'s verdict for ``limit[k] > 0`` (and a
        true ``floor``). Counted and timed as one check.
        """
        import pybullet as p

        cap = _cap(cap)
        t0 = time.perf_counter()
        w = self.world
        q = np.asarray(q, dtype=np.float64).reshape(self.scene.dof)
        w.set_configuration(q)
        cand = self._candidates()
        boxes = cand.fk_boxes.boxes(q) if cand.fk_boxes is not None else self._boxes(cand)
        calls = cand.calls
        motion = np.ascontiguousarray(motion, dtype=np.float64).reshape(-1, len(cand.moving))
        limit = np.asarray(limit, dtype=np.float64).reshape(-1).tolist()
        if len(limit) == 1:
            limit = limit * len(motion)
        out = []
        floor = cand.no_floor if floor is None else np.ascontiguousarray(floor, dtype=np.float64)
        for m, lim in zip(motion, limit):
            rows, lbs, sums = _radius_candidates(boxes, cand.static_lo, cand.static_hi, cand.row_arm,
                                                 cand.row_static, m, lim, floor)
            best, arg, dist, hit = float(lim), -1, math.inf, False
            seen_rows, seen_d = [], []
            for i in range(len(rows)):  # nearest first; usually only the first few are asked
                lb = float(lbs[i])
                if lb >= best:
                    break
                row, msum = int(rows[i]), float(sums[i])
                body_a, body_b, link_a, link_b = calls[row]
                bound = min(best * msum, cap)
                pts = p.getClosestPoints(body_a, body_b, bound, link_a, link_b, physicsClientId=w.client)
                d = min((c[8] for c in pts), default=bound)
                seen_rows.append(row)
                seen_d.append(d)
                if d < 0.0:
                    best, arg, dist, hit = 0.0, row, d, True
                    break
                if msum > 0.0 and d / msum < best:
                    best, arg, dist = d / msum, (row if pts else -1), (d if pts else math.inf)
            ends = (int(cand.a[arg]), int(cand.b[arg])) if arg >= 0 else None
            out.append(FreeRadius(best, ends, dist, hit, (tuple(seen_rows), tuple(seen_d))))
        self.n_checked += 1
        self.seconds += time.perf_counter() - t0
        return out

    def _boxes(self, cand: _Candidates) -> NDArray[np.float64]:
        """AABBs (E, 2, 3) of every arm link at the world's current configuration (min, max corner)."""
        import pybullet as p

        c = self.world.client
        return np.fromiter(
            chain.from_iterable(chain.from_iterable(p.getAABB(body, link, physicsClientId=c) for body, link in cand.moving)),
            dtype=np.float64, count=6 * len(cand.moving),
        ).reshape(-1, 2, 3)

    def _pair_distances(self, cap: float) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Counted pairs within ``cap`` at the world's current configuration: ends (P,), (P,) as
        flat arm-link indices (-1 = static) and signed distances (P,) metres.

        Link AABBs (a lower bound on every pair's distance) select the pairs worth a closest-point
        query; only those are asked of PyBullet.
        """
        import pybullet as p

        w = self.world
        cand = self._candidates()
        boxes = self._boxes(cand)
        near = _near_rows(boxes, cand.static_lo, cand.static_hi, cand.row_arm, cand.row_static, cap).tolist()
        keep, dist = [], []
        calls = cand.calls
        for i in near:
            body_a, body_b, link_a, link_b = calls[i]
            pts = p.getClosestPoints(body_a, body_b, cap, link_a, link_b, physicsClientId=w.client)
            if pts:
                keep.append(i)
                dist.append(min(c[8] for c in pts))
        idx = np.array(keep, dtype=np.int64)
        return cand.a[idx], cand.b[idx], np.array(dist, dtype=np.float64)

    def _candidates(self) -> _Candidates:
        """Every (body, link) pair the rules count, built once per world."""
        if self._cand is not None and self._cand_world is self._world:
            return self._cand
        import pybullet as p

        w = self.world
        n = w.n_links + 1  # URDF links per arm, base included
        links = [-1, *range(w.n_links)]
        statics = [*w.obstacles, *([w.floor] if w.floor is not None else [])]
        rows: list[tuple[int, int, int, int, int, int]] = []  # body_a, link_a, body_b, link_b, a, b
        for ai, a in enumerate(w.arms):
            for bi in range(ai, len(w.arms)):
                b = w.arms[bi]
                for la in links:
                    for lb in links:
                        if (ai < bi or la < lb) and self._counts(a, la, b, lb):
                            rows.append((a, la, b, lb, ai * n + la + 1, bi * n + lb + 1))
            for o in statics:
                for la in links:
                    if self._counts(a, la, o, -1):
                        rows.append((a, la, o, -1, ai * n + la + 1, -1))
        arr = np.array(rows, dtype=np.int64).reshape(-1, 6)
        static = np.array([p.getAABB(o, -1, physicsClientId=w.client) for o in statics], dtype=np.float64).reshape(-1, 2, 3)
        slot = {o: i for i, o in enumerate(statics)}
        m = len(w.arms) * n
        row_arm = np.full((m, m), -1, dtype=np.int64)
        row_static = np.full((m, len(statics)), -1, dtype=np.int64)
        for i, r in enumerate(rows):
            if r[5] >= 0:
                row_arm[r[4], r[5]] = i
            else:
                row_static[r[4], slot[r[2]]] = i
        self._cand = _Candidates(
            moving=[(body, link) for body in w.arms for link in links],
            calls=[(r[0], r[2], r[1], r[3]) for r in rows],
            a=arr[:, 4], b=arr[:, 5], row_arm=row_arm, row_static=row_static,
            static_lo=np.ascontiguousarray(static[:, 0]), static_hi=np.ascontiguousarray(static[:, 1]),
            no_floor=np.full(len(rows), -np.inf), fk_boxes=_fk_boxes(self.scene, w),
        )
        self._cand_world = self._world
        return self._cand

    def _counts(self, body_a: int, link_a: int, body_b: int, link_b: int) -> bool:
        """Whether a contact between (body, link) pairs counts under the scene's rules."""
        w = self.world
        arms = w.arms
        a_arm, b_arm = body_a in arms, body_b in arms
        if a_arm and b_arm:
            if body_a != body_b:
                return True
            return self.scene.collision.self_collision and abs(link_a - link_b) > 1
        if a_arm or b_arm:
            other, link = (body_b, link_a) if a_arm else (body_a, link_b)
            if other == w.floor:
                return link != BASE
            return other in w.obstacles
        return False

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------- process pool

_worker: GroundTruth | None = None


def _init_worker(scene: Scene) -> None:
    """Build the worker's world, in a session of its own.

    Ctrl-C or a SIGTERM sent to the whole process group is the parent's to handle: it terminates
    the pool in the order that is safe (a worker killed while it holds a queue's lock would hang
    ``Pool.terminate``) and prints one line. So a worker leaves the group, and it started with
    SIGINT ignored (:func:`_sigint_ignored`, inherited through exec). SIGTERM keeps its default
    action from the start: it is how ``Pool.terminate`` stops a worker (no traceback), also one
    still starting up (ignoring it there would let that worker outlive the terminate and hang it).
    """
    global _worker
    with contextlib.suppress(OSError):
        os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    quiet_pybullet_import()
    _worker = GroundTruth(scene)


def _work(chunk: NDArray[np.float64]) -> NDArray[np.bool_]:
    assert _worker is not None
    return _worker.check(chunk)


def margin_labels(gt: GroundTruth, q: NDArray[np.float64], clearance: float) -> NDArray[np.bool_]:
    """Labels (2, N) bool of configurations (N, dof): row 0 exact (:meth:`GroundTruth.check`),
    row 1 also True where a counted pair is closer than ``clearance`` metres (> 0): a superset."""
    exact = gt.check(q)
    near = gt.clearances(q, cap=clearance) < clearance
    return np.stack([exact, exact | near])


def _work_margin(task: tuple[NDArray[np.float64], float]) -> NDArray[np.bool_]:
    assert _worker is not None
    return margin_labels(_worker, *task)


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored within the block (main thread only: elsewhere signals cannot be set); a
    process spawned in it starts with SIGINT ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _chunks(q: NDArray[np.float64], size: int) -> Iterator[NDArray[np.float64]]:
    for i in range(0, len(q), size):
        yield q[i : i + size]


class LabelPool:
    """A pool of ``workers`` processes, each with its own PyBullet world of ``scene``.

    Reuse one pool for many :meth:`label` calls to pay the start-up (about a second) once::

        with LabelPool(scene, workers=2) as pool:
            y = pool.label(q)
    """

    def __init__(self, scene: Scene, workers: int | None = None) -> None:
        workers = default_workers() if workers is None else int(workers)
        if workers < 1:
            raise ValueError(f"workers: expected an integer >= 1, got {workers}")
        self.scene = scene
        self.workers = workers
        with _sigint_ignored():  # see _init_worker
            self._pool = mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(scene,))

    def label(self, q: NDArray[np.float64], progress: bool = False, chunk: int | None = None,
              clearance: float = 0.0) -> NDArray[np.bool_]:
        """Ground-truth labels (N,) bool for configurations (N, dof) radians; with ``clearance``
        > 0 metres, labels (2, N): exact and with the margin (:func:`margin_labels`)."""
        q = np.ascontiguousarray(np.asarray(q, dtype=np.float64).reshape(-1, self.scene.dof))
        size = chunk or _chunk_size(len(q), self.workers)
        if clearance > 0:
            fn, tasks = _work_margin, ((c, clearance) for c in _chunks(q, size))
        else:
            fn, tasks = _work, _chunks(q, size)  # type: ignore[assignment]
        with _progress(len(q), progress) as bar:
            parts = []
            for r in self._pool.imap(fn, tasks):
                parts.append(r)
                bar.update(r.shape[-1])
        if not parts:
            return np.zeros((2, 0) if clearance > 0 else 0, dtype=bool)
        return np.concatenate(parts, axis=-1)

    def close(self) -> None:
        self._pool.terminate()
        self._pool.join()

    def __enter__(self) -> LabelPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _chunk_size(n: int, workers: int) -> int:
    return int(np.clip(n // (workers * 8), 32, 1024))


class _NoBar:
    def update(self, n: int) -> None:
        pass


class _progress:
    """A tqdm bar over configurations when ``enabled``, else a no-op (context manager)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled = total, enabled

    def __enter__(self):  # type: ignore[no-untyped-def]
        if not self.enabled:
            self.bar = _NoBar()
        else:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="cfg", desc="ground truth", leave=False)
        return self.bar

    def __exit__(self, *exc: object) -> None:
        if self.enabled:
            self.bar.close()


def label(
    scene: Scene,
    q: NDArray[np.float64],
    workers: int | None = None,
    progress: bool = False,
    chunk: int | None = None,
    clearance: float = 0.0,
) -> NDArray[np.bool_]:
    """Ground-truth labels (N,) bool for configurations (N, dof), on ``workers`` processes.

    Each worker process builds its own PyBullet client. ``workers=1`` (or a batch smaller than one
    chunk) runs in this process. ``progress`` shows a tqdm bar over configurations. With
    ``clearance`` > 0 metres: labels (2, N), exact and with that margin (:func:`margin_labels`).
    """
    q = np.ascontiguousarray(np.asarray(q, dtype=np.float64).reshape(-1, scene.dof))
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers}")
    size = chunk or _chunk_size(len(q), workers)
    workers = min(workers, -(-len(q) // size))  # no more processes than chunks of work
    if workers > 1 and len(q) > size:
        with LabelPool(scene, workers) as pool:
            return pool.label(q, progress=progress, chunk=size, **({"clearance": clearance} if clearance > 0 else {}))
    gt = GroundTruth(scene)
    try:
        with _progress(len(q), progress) as bar:
            parts = []
            for c in _chunks(q, size):
                parts.append(margin_labels(gt, c, clearance) if clearance > 0 else gt.check(c))
                bar.update(len(c))
    finally:
        gt.close()
    if not parts:
        return np.zeros((2, 0) if clearance > 0 else 0, dtype=bool)
    return np.concatenate(parts, axis=-1)
