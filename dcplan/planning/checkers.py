"""OMPL validity checking backed by any checker ``check(Q: (N, dof)) -> bool[N]`` (True = collision).

- :class:`CheckerValidity` answers OMPL's one-state ``isValid`` through the checker's lean
  single-state path (``collides_one`` when it has one).
- :class:`BatchedMotionValidator` answers ``checkMotion(s1, s2)`` by interpolating the edge at the
  space's resolution and checking its states in batched ``check`` calls: all in one call, or in
  stages taken in the discrete validator's order, stopping at the first batch with a collision
  (:data:`DEFAULT_STAGES`, what :func:`install` uses: 8 single states, then the rest). It visits the same states as OMPL's
  DiscreteMotionValidator (``validSegmentCount`` segments, states i/n for i = 1..n; s1 is assumed
  valid) and so gives the same answer. Sequential checkers (ground truth) are instead walked in the
  discrete validator's own bisection order and stop at the first collision: the same answer,
  without checking states the discrete validator would not.

Both count what they were asked and can record every state they checked (for harvesting).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob

from .space import JointSpace, interpolate_edge


class Checker(Protocol):
    """The checker contract shared by ground truth and learned models."""

    def check(self, q: NDArray[np.float64]) -> NDArray[np.bool_]: ...


def is_exact(checker: Any) -> bool:
    """Whether ``checker`` is the ground truth (its answers are labels)."""
    from ..groundtruth import GroundTruth

    while isinstance(checker, RecordingChecker):  # a recording wrapper answers as what it wraps
        checker = checker.checker
    return isinstance(checker, GroundTruth)


def single_state_function(checker: Any) -> Any:
    """A function q (dof,) -> bool (True = collision) using the checker's leanest one-state path."""
    one = getattr(checker, "collides_one", None)
    if one is not None:
        return one
    check = checker.check

    def collides(q: NDArray[np.float64]) -> bool:
        return bool(np.asarray(check(q[None, :]))[0])

    return collides


class Recorder:
    """Every configuration checked and the checker's answer, in growing preallocated buffers."""

    def __init__(self, dof: int, capacity: int = 4096) -> None:
        self.dof = dof
        self._q = np.empty((capacity, dof))
        self._c = np.empty(capacity, dtype=bool)
        self.n = 0

    def _grow(self, need: int) -> None:
        cap = len(self._q)
        while cap < need:
            cap *= 2
        if cap != len(self._q):
            q = np.empty((cap, self.dof))
            c = np.empty(cap, dtype=bool)
            q[: self.n] = self._q[: self.n]
            c[: self.n] = self._c[: self.n]
            self._q, self._c = q, c

    def add(self, q: NDArray[np.float64], collides: Any) -> None:
        q = np.asarray(q).reshape(-1, self.dof)
        k = len(q)
        self._grow(self.n + k)
        self._q[self.n : self.n + k] = q
        self._c[self.n : self.n + k] = collides
        self.n += k

    @property
    def q(self) -> NDArray[np.float64]:
        return self._q[: self.n].copy()

    @property
    def collides(self) -> NDArray[np.bool_]:
        return self._c[: self.n].copy()


class RecordingChecker:
    """A checker that records every state it is asked about and its answer (``recorder``).

    Wraps ``checker`` (``check(Q) -> bool[N]``, optionally ``collides_one(q) -> bool``); every other
    attribute (ground truth's ``n_checked`` and ``seconds`` counters, ...) is the wrapped checker's.
    Wrapping ground truth records its verdicts on the states a planner visited: labelled data
    that :func:`dcplan.models.train_model` takes.
    """

    def __init__(self, checker: Any, dof: int) -> None:
        self.checker = checker
        self.recorder = Recorder(dof)
        self._one = single_state_function(checker)

    def check(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        out = np.asarray(self.checker.check(q), dtype=bool)
        self.recorder.add(q, out)
        return out

    def collides_one(self, q: NDArray[np.float64]) -> bool:
        out = bool(self._one(q))
        self.recorder.add(q, out)
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self.checker, name)


@dataclass
class CheckCounts:
    """What OMPL asked: single states, motions, and the states checked inside motions."""

    states: int = 0
    motions: int = 0
    motion_states: int = 0
    invalid_motions: int = 0

    def as_dict(self) -> dict[str, int]:
        return {
            "states": self.states,
            "motions": self.motions,
            "motion_states": self.motion_states,
            "invalid_motions": self.invalid_motions,
        }


class CheckerValidity(ob.StateValidityChecker):
    """OMPL state validity from a checker: valid = not in collision."""

    def __init__(
        self,
        js: JointSpace,
        checker: Any,
        counts: CheckCounts | None = None,
        recorder: Recorder | None = None,
    ) -> None:
        super().__init__(js.si)
        self.dof = js.dof
        self.checker = checker
        self.counts = counts if counts is not None else CheckCounts()
        self.recorder = recorder
        self._collides = single_state_function(checker)

    def isValid(self, state: Any) -> bool:
        q = np.array(state[0 : self.dof], dtype=np.float64)
        hit = bool(self._collides(q))
        self.counts.states += 1
        if self.recorder is not None:
            self.recorder.add(q, hit)
        return not hit


@lru_cache(maxsize=4096)
def bisection_order(n: int) -> tuple[int, ...]:
    """Indices i (1..n) in the order OMPL's DiscreteMotionValidator checks states i/n.

    The end state (i = n) first, then the middle of [1, n-1] and so on, breadth first.
    """
    order = [n] if n >= 1 else [1]
    if n >= 2:
        queue = deque([(1, n - 1)])
        while queue:
            lo, hi = queue.popleft()
            mid = (lo + hi) // 2
            order.append(mid)
            if lo < mid:
                queue.append((lo, mid - 1))
            if hi > mid:
                queue.append((mid + 1, hi))
    return tuple(order)


def first_collision(one: Any, q: NDArray[np.float64]) -> tuple[int | None, int]:
    """Walk an edge's states ``q`` (n, dof) in :func:`bisection_order` with a one-state checker ``one``.

    Returns (row of the first colliding state, or None; states checked), stopping at the first collision.
    """
    checked = 0
    for i in bisection_order(len(q)):
        checked += 1
        if one(q[i - 1]):
            return i - 1, checked
    return None, checked


#: Motion-check schedule: batches of 1, 2, 4, ... states (see :class:`BatchedMotionValidator`).
DOUBLING = "doubling"
#: Motion-check schedule: the first 8 states of the discrete validator's order (end state, middle,
#: quarters, ...) one at a time through the lean one-state path, then the rest in one batch.
LEADING_SINGLES: tuple[int, ...] = (1,) * 8
#: The schedule :func:`install` and :func:`~dcplan.planning.plan.plan` use unless told otherwise.
#: Measured on pareto-0 (20 RRTConnect queries, paper DeepCollide, same answers throughout): 4.9x
#: faster than ground truth with LEADING_SINGLES, 3.8-3.9x with DOUBLING, 1.8x with one call per
#: edge (benchmarks/checker_cost.py, median of 3 runs: 4.7x, 3.6x, 1.7x); the fast setting ~27x
#: with either staged schedule. Most edges a planner tries are invalid
#: and collide at one of their first few states; the valid ones are checked in one batch.
DEFAULT_STAGES: tuple[int, ...] | str = LEADING_SINGLES


def validate_stages(stages: Any) -> tuple[int, ...] | str:
    """``stages`` checked: :data:`DOUBLING` or a tuple of batch sizes >= 1."""
    if isinstance(stages, str):
        if stages != DOUBLING:
            raise ValueError(f"stages: expected {DOUBLING!r} or a tuple of sizes >= 1, got {stages!r}")
        return stages
    sizes = tuple(int(k) for k in stages)
    if any(k < 1 for k in sizes):
        raise ValueError(f"stages: expected sizes >= 1, got {stages}")
    return sizes


def stage_sizes(stages: tuple[int, ...] | str, n: int) -> tuple[int, ...]:
    """Batch sizes for an edge of ``n`` states: the leading ``stages`` (or 1, 2, 4, ...), then the rest."""
    if stages == DOUBLING:
        sizes, k, done = [], 1, 0
        while done < n:
            sizes.append(min(k, n - done))
            done += sizes[-1]
            k *= 2
        return tuple(sizes)
    return (*stages, n)


@lru_cache(maxsize=4096)
def staged_rows(stages: tuple[int, ...] | str, n: int) -> tuple[NDArray[np.intp], ...]:
    """0-based rows of an ``n``-state edge per batch: :func:`bisection_order` cut by :func:`stage_sizes`."""
    order = np.asarray(bisection_order(n), dtype=np.intp) - 1
    bounds = np.minimum(np.cumsum((0,) + stage_sizes(stages, n)), n)  # leading stages may exceed n
    return tuple(order[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo)


class BatchedMotionValidator(ob.MotionValidator):
    """Edge checks at the space's resolution: the interpolated states in one batched call, or staged.

    Args:
        js: the joint space (its ``validSegmentCount`` fixes the number of states per edge).
        checker: ``check(Q) -> bool[N]``.
        sequential: walk the states one by one in the discrete validator's order and stop at the
            first collision (the right choice for ground truth, whose batch is a loop anyway).
            Default: sequential for ground truth, batched otherwise.
        stages: sizes of leading batches taken in the discrete validator's (coarse-to-fine) order
            before one batch of all remaining states; the check stops after the first batch with a
            collision. ``()`` (this class's default; :func:`install` and ``plan()`` use
            :data:`DEFAULT_STAGES`): the whole edge in one call. ``(1,)``: the edge's end
            state first (most invalid motions end in collision), then the rest. ``"doubling"``
            (:data:`DOUBLING`): batches of 1, 2, 4, ... states, so an invalid edge costs about as
            many states as the sequential walk and a valid one log2(n) calls. The answer is the
            same either way; only the number of calls and of states checked changes.
    """

    def __init__(
        self,
        js: JointSpace,
        checker: Any,
        counts: CheckCounts | None = None,
        recorder: Recorder | None = None,
        sequential: bool | None = None,
        stages: tuple[int, ...] | str = (),
    ) -> None:
        super().__init__(js.si)
        self.dof = js.dof
        self.space = js.space
        self.checker = checker
        self.counts = counts if counts is not None else CheckCounts()
        self.recorder = recorder
        self.sequential = is_exact(checker) if sequential is None else bool(sequential)
        self._check = checker.check
        self._one = single_state_function(checker)
        self.stages = validate_stages(stages)

    @property
    def schedule(self) -> str:
        """How edges are checked, in words: "sequential", "doubling", "one call" or "batches 1,4 then the rest"."""
        if self.sequential:
            return "sequential"
        if isinstance(self.stages, str):
            return self.stages
        if not self.stages:
            return "one call"
        if set(self.stages) == {1}:
            return f"{len(self.stages)} single states then the rest"
        return "batches " + ",".join(map(str, self.stages)) + " then the rest"

    def edge_states(self, s1: Any, s2: Any) -> NDArray[np.float64]:
        """The states (n, dof) this validator checks for the motion s1 -> s2."""
        a = np.array(s1[0 : self.dof], dtype=np.float64)
        b = np.array(s2[0 : self.dof], dtype=np.float64)
        return interpolate_edge(a, b, self.space.validSegmentCount(s1, s2))

    def checkMotion(self, s1: Any, s2: Any) -> bool:
        q = self.edge_states(s1, s2)
        self.counts.motions += 1
        if self.sequential:
            row, checked = first_collision(self._one, q)
            self.counts.motion_states += checked
            valid = row is None
            if self.recorder is not None:  # the states walked: all free, but the last when it collides
                walked = np.asarray(bisection_order(len(q))[:checked], dtype=np.intp) - 1
                hits = np.zeros(checked, dtype=bool)
                hits[-1] = not valid
                self.recorder.add(q[walked], hits)
        elif self.stages and len(q) > 1:
            valid = True
            for rows in staged_rows(self.stages, len(q)):
                if len(rows) == 1:  # one state: the checker's lean one-state path
                    chunk = q[rows[0]]
                    hit = bool(self._one(chunk))
                    hits: Any = hit
                else:
                    chunk = q[rows]
                    hits = np.asarray(self._check(chunk), dtype=bool)
                    hit = bool(hits.any())
                self.counts.motion_states += len(rows)
                if self.recorder is not None:
                    self.recorder.add(chunk, hits)
                if hit:
                    valid = False
                    break
        else:
            hits = np.asarray(self._check(q), dtype=bool)
            self.counts.motion_states += len(q)
            if self.recorder is not None:
                self.recorder.add(q, hits)
            valid = not bool(hits.any())
        if not valid:
            self.counts.invalid_motions += 1
        return valid


@dataclass
class Installed:
    """The validity checker and motion validator installed on a JointSpace, and their counters."""

    validity: CheckerValidity
    motion: BatchedMotionValidator
    counts: CheckCounts
    recorder: Recorder | None = field(default=None)


def install(
    js: JointSpace,
    checker: Any,
    record: bool = False,
    sequential: bool | None = None,
    stages: tuple[int, ...] | str = DEFAULT_STAGES,
) -> Installed:
    """Install a validity checker and a batched motion validator backed by ``checker`` on ``js.si``.

    ``stages``: the motion validator's batch schedule (default :data:`DEFAULT_STAGES`; ``()``:
    every edge in one batched call); ground truth is walked state by state unless ``sequential``
    is False.

    Both objects are kept referenced by ``js`` (OMPL holds them only through the binding).
    """
    counts = CheckCounts()
    recorder = Recorder(js.dof) if record else None
    validity = js.keep(CheckerValidity(js, checker, counts, recorder))
    motion = js.keep(BatchedMotionValidator(js, checker, counts, recorder, sequential, stages))
    js.si.setStateValidityChecker(validity)
    js.si.setMotionValidator(motion)
    js.si.setup()
    return Installed(validity, motion, counts, recorder)
