"""The exact collision checker (PyBullet), batched, with parallel labelling over processes.

Pair rules (the paper's accompanying code): a configuration collides when any checked pair has
signed distance < 0 (touching is free). Checked pairs: every link and base of arm i against every
link and base of arm j (i < j); every link and base of every arm against every obstacle. When the
scene enables them, also non-adjacent link pairs within one arm (``self_collision``) and every arm
link except the base against the floor plane z = 0 (``floor``). Obstacle-obstacle is never checked.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from .scene import Scene
from .world import World, quiet_pybullet_import

BASE = -1  # PyBullet's link index of a body's base


class GroundTruth:
    """Exact checker for one scene: ``check(Q) -> bool[N]``, True = in collision.

    Owns one PyBullet DIRECT client, created on first use. Not thread-safe; for many
    configurations use :func:`label`, which spreads the work over processes.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self._world: World | None = None
        self.n_checked = 0
        self.seconds = 0.0  # wall time spent inside check / collides_one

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
            if c[8] < 0.0 and self._counts(c[1], c[3], c[2], c[4]):
                return True
        return False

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
            if c[8] < 0.0 and self._counts(c[1], c[3], c[2], c[4]):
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

    def label(self, q: NDArray[np.float64], progress: bool = False, chunk: int | None = None) -> NDArray[np.bool_]:
        """Ground-truth labels (N,) bool for configurations (N, dof) radians."""
        q = np.ascontiguousarray(np.asarray(q, dtype=np.float64).reshape(-1, self.scene.dof))
        size = chunk or _chunk_size(len(q), self.workers)
        with _progress(len(q), progress) as bar:
            parts = []
            for r in self._pool.imap(_work, _chunks(q, size)):
                parts.append(r)
                bar.update(len(r))
        return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)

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
) -> NDArray[np.bool_]:
    """Ground-truth labels (N,) bool for configurations (N, dof), on ``workers`` processes.

    Each worker process builds its own PyBullet client. ``workers=1`` (or a batch smaller than one
    chunk) runs in this process. ``progress`` shows a tqdm bar over configurations.
    """
    q = np.ascontiguousarray(np.asarray(q, dtype=np.float64).reshape(-1, scene.dof))
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers: expected an integer >= 1, got {workers}")
    size = chunk or _chunk_size(len(q), workers)
    workers = min(workers, -(-len(q) // size))  # no more processes than chunks of work
    if workers > 1 and len(q) > size:
        with LabelPool(scene, workers) as pool:
            return pool.label(q, progress=progress, chunk=size)
    gt = GroundTruth(scene)
    try:
        with _progress(len(q), progress) as bar:
            parts = []
            for c in _chunks(q, size):
                parts.append(gt.check(c))
                bar.update(len(c))
    finally:
        gt.close()
    return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)
