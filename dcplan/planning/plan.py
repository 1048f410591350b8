"""``plan()``: one OMPL query in a scene, with any checker, a preset, a seed and a time budget."""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from ..errors import CollidingEndpointError, ConfigurationError, PlanningError
from ..scene import Scene
from .checkers import DEFAULT_STAGES, CheckCounts, Recorder, install, is_exact, single_state_function
from .presets import DEFAULT_PRESET, Preset, load_preset
from .space import JointSpace, check_seconds, path_length


def set_ompl_log_level(level: str = "warn") -> None:
    """OMPL's console logging: "debug", "info", "warn", "error" or "none"."""
    ou.setLogLevel(getattr(ou.LogLevel, f"LOG_{level.upper()}"))


set_ompl_log_level("warn")


def seed_ompl(seed: int) -> None:
    """Seed OMPL's global seed generator (planners created afterwards draw from it).

    OMPL ignores seed 0 and logs an error when reseeded after first use; both are handled here.
    """
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % 2_147_483_646 + 1)
    finally:
        ou.setLogLevel(level)


def checker_name(checker: Any) -> str:
    """A short description of a checker for reports: "groundtruth" or the model's kind."""
    if is_exact(checker):
        return "groundtruth"
    return str(getattr(checker, "kind", "") or type(checker).__name__)


def as_configuration(scene: Scene, q: Any, what: str) -> NDArray[np.float64]:
    """``q`` as (dof,) float64 radians within the limits; ConfigurationError naming ``what``."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] != scene.dof:
        raise ConfigurationError(
            f"{what}: expected {scene.dof} joint values (radians) for scene {scene.name!r} "
            f"({len(scene.arms)} arms x {scene.robot.dof} joints), got {arr.size}"
        )
    return scene.validate_configurations(arr, what)[0]


def random_free_configuration(
    scene: Scene,
    rng: np.random.Generator,
    *checkers: Any,
    attempts: int = 10_000,
) -> NDArray[np.float64]:
    """A uniform configuration (dof,) free under every checker given (e.g. ground truth)."""
    fns = [single_state_function(c) for c in checkers]
    for _ in range(attempts):
        q = rng.uniform(scene.lower, scene.upper)
        if not any(f(q) for f in fns):
            return q
    raise PlanningError(f"no collision-free configuration found in {attempts} uniform draws in scene {scene.name!r}")


@dataclass
class PlanResult:
    """The outcome of one query.

    Attributes:
        waypoints: (n, dof) radians, simplified and interpolated at the planning resolution; empty
            (0, dof) when nothing was found. Starts at ``start``; ends at ``goal`` when ``exact``.
        found / exact: a path (possibly approximate) / a path reaching the goal.
        planning_seconds / simplify_seconds: wall time of solve() / of simplification.
        counts: states, motions and motion states the checker was asked about (planning and
            simplification together).
        resolution: motion-check resolution, radians (Euclidean in joint space).
        motion_check: how edges were checked: "sequential" (ground truth, state by state),
            "8 single states then the rest" (the default), "doubling", "one call", ...
        recorder: every state checked, with the checker's answer (when asked to record).
        graph: with ``planner_data``, the planner's graph: vertex states (n, dof), edges (m, 2)
            as vertex indices, and the indices of the start and goal vertices (-1 if absent).
    """

    scene: str
    fingerprint: str
    checker: str
    preset: Preset
    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    waypoints: NDArray[np.float64]
    found: bool
    exact: bool
    status: str
    planning_seconds: float
    simplify_seconds: float
    time_limit: float
    seed: int
    counts: CheckCounts
    resolution: float
    raw_waypoints: int
    checker_is_exact: bool = False
    motion_check: str = ""
    recorder: Recorder | None = field(default=None, repr=False)
    graph: tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]] | None = field(default=None, repr=False)
    verification: dict[str, Any] | None = None

    @property
    def length(self) -> float:
        """Path length, radians (sum of Euclidean segment lengths)."""
        return path_length(self.waypoints)

    def to_json(self) -> dict[str, Any]:
        """A JSON-friendly dict (what ``dcplan plan -o PATH.json`` writes)."""
        return {
            "format": "dcplan-path",
            "version": 1,
            "scene": self.scene,
            "fingerprint": self.fingerprint,
            "checker": self.checker,
            "preset": self.preset.as_dict(),
            "seed": self.seed,
            "time_limit_seconds": self.time_limit,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "found": self.found,
            "exact": self.exact,
            "status": self.status,
            "planning_seconds": self.planning_seconds,
            "simplify_seconds": self.simplify_seconds,
            "resolution_rad": self.resolution,
            "raw_waypoints": self.raw_waypoints,
            "path_length_rad": self.length,
            "checker_counts": self.counts.as_dict(),
            "motion_check": self.motion_check,
            "waypoints": self.waypoints.tolist(),
            "verification": self.verification,
        }


def plan(
    scene: Scene,
    checker: Any,
    start: Any,
    goal: Any,
    preset: str | Preset = DEFAULT_PRESET,
    time: float = 1.0,
    seed: int = 0,
    simplify: bool = True,
    simplify_time: float | None = None,
    interpolate: bool = True,
    record: bool = False,
    ground_truth: Any = None,
    name: str | None = None,
    segment_fraction: float | None = None,
    stop_on_first: bool = False,
    stages: tuple[int, ...] | str = DEFAULT_STAGES,
    planner_data: bool = False,
) -> PlanResult:
    """Plan from ``start`` to ``goal`` (each (dof,) radians) with ``checker`` inside OMPL.

    Args:
        checker: ``check(Q) -> bool[N]`` (ground truth or a learned model), used for every state
            and motion OMPL asks about (motions through the batched validator).
        preset: a preset name in ``planners/``, a YAML file, or a :class:`Preset`.
        time: planning time limit, seconds (optimising planners use all of it).
        seed: seeds OMPL's sampling (runs are repeatable up to timing effects).
        simplify_time: seconds for path simplification (default min(1, time / 2)).
        ground_truth: when given, start and goal must also be free under it.
        segment_fraction: overrides the preset's ``longest_valid_segment_fraction``.
        stop_on_first: stop as soon as an exact solution exists (optimising planners included);
            ``time`` stays the upper limit.
        stages: the motion validator's batch schedule (see
            :class:`~dcplan.planning.checkers.BatchedMotionValidator`): leading batch sizes
            (default :data:`~dcplan.planning.checkers.DEFAULT_STAGES`, 8 single states, then the
            rest), ``"doubling"``, or ``()`` for one call per edge.
        planner_data: also return the planner's graph (trees or roadmap) in ``result.graph``.

    Raises:
        ConfigurationError: start or goal has the wrong length or lies outside the limits.
        PlanningError: start or goal is in collision (per the checker, or per ground truth).
    """
    preset = load_preset(preset)
    time = check_seconds(time)
    q0 = as_configuration(scene, start, "start")
    q1 = as_configuration(scene, goal, "goal")
    who = name or checker_name(checker)
    one = single_state_function(checker)
    for what, q in (("start", q0), ("goal", q1)):
        if one(q):
            from .endpoints import refusal

            raise CollidingEndpointError(refusal(what, checker, q, who))
    if ground_truth is not None and ground_truth is not checker:
        gt_one = single_state_function(ground_truth)
        for what, q in (("start", q0), ("goal", q1)):
            if gt_one(q):
                raise CollidingEndpointError(f"{what} configuration is in collision according to ground truth")

    seed_ompl(seed)
    js = JointSpace(scene, segment_fraction or preset.segment_fraction)
    inst = install(js, checker, record=record, stages=stages)
    pdef = js.keep(ob.ProblemDefinition(js.si))
    s0, s1 = js.keep(js.state(q0)), js.keep(js.state(q1))
    pdef.setStartAndGoalStates(s0, s1)
    objective = js.keep(ob.PathLengthOptimizationObjective(js.si))
    if stop_on_first:  # any path satisfies the objective: optimising planners stop at the first
        objective.setCostThreshold(ob.Cost(float("inf")))
    pdef.setOptimizationObjective(objective)
    planner = js.keep(preset.make(js.si))
    planner.setProblemDefinition(pdef)
    planner.setup()

    t0 = _time.perf_counter()
    if stop_on_first:
        ptc = ob.plannerOrTerminationCondition(
            ob.timedPlannerTerminationCondition(float(time)), ob.exactSolnPlannerTerminationCondition(pdef)
        )
        status = planner.solve(ptc)
    else:
        status = planner.solve(float(time))
    planning_seconds = _time.perf_counter() - t0
    found = bool(pdef.hasSolution())
    exact = bool(pdef.hasExactSolution())
    graph = _planner_graph(js, planner) if planner_data else None
    waypoints = np.zeros((0, scene.dof))
    raw = 0
    simplify_seconds = 0.0
    if found:
        path = og.PathGeometric(pdef.getSolutionPath())
        raw = path.getStateCount()
        if simplify:
            budget = min(1.0, time / 2) if simplify_time is None else float(simplify_time)
            t1 = _time.perf_counter()
            simplifier = og.PathSimplifier(js.si, pdef.getGoal())
            if budget > 0:
                simplifier.simplify(path, budget)
            simplify_seconds = _time.perf_counter() - t1
        if interpolate:
            path.interpolate()
        waypoints = js.path_array(path)
    return PlanResult(
        scene=scene.name,
        fingerprint=scene.fingerprint,
        checker=who,
        preset=preset,
        start=q0,
        goal=q1,
        waypoints=waypoints,
        found=found,
        exact=exact,
        status=status.asString(),
        planning_seconds=planning_seconds,
        simplify_seconds=simplify_seconds,
        time_limit=float(time),
        seed=int(seed),
        counts=inst.counts,
        resolution=js.resolution,
        raw_waypoints=raw,
        checker_is_exact=is_exact(checker),
        motion_check=inst.motion.schedule,
        recorder=inst.recorder,
        graph=graph,
    )


def _planner_graph(js: JointSpace, planner: Any) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """The planner's graph: vertex states (n, dof), undirected edges (m, 2), [start, goal] indices."""
    pd = ob.PlannerData(js.si)
    planner.getPlannerData(pd)
    n = pd.numVertices()
    states = np.empty((n, js.dof))
    edges: list[tuple[int, int]] = []
    ends = np.array([-1, -1], dtype=np.int64)
    for i in range(n):
        states[i] = pd.getVertex(i).getState()[0 : js.dof]
        edges.extend((i, j) for j in pd.getEdges(i) if i < j or i not in pd.getEdges(j))
        if pd.isStartVertex(i) and ends[0] < 0:
            ends[0] = i
        if pd.isGoalVertex(i) and ends[1] < 0:
            ends[1] = i
    return states, np.asarray(edges, dtype=np.int64).reshape(-1, 2), ends


def straight_line_collides(scene: Scene, checker: Any, a: Any, b: Any, resolution: float) -> bool:
    """Whether the straight segment a -> b has a colliding state at ``resolution`` radians."""
    from .space import edge_states

    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return bool(np.asarray(checker.check(edge_states(a, b, resolution))).any())


def random_query(
    scene: Scene,
    rng: np.random.Generator,
    ground_truth: Any,
    *checkers: Any,
    line_collides: bool = True,
    resolution: float | None = None,
    attempts: int = 1000,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A start and goal (dof,) free under ground truth (and ``checkers``), drawn with ``rng``.

    With ``line_collides`` the straight line between them collides under ground truth (checked at
    ``resolution``, default the RRTConnect preset's), so the query needs a real plan.
    """
    res = resolution or JointSpace(scene).resolution
    for _ in range(attempts):
        a = random_free_configuration(scene, rng, ground_truth, *checkers)
        b = random_free_configuration(scene, rng, ground_truth, *checkers)
        if not line_collides or straight_line_collides(scene, ground_truth, a, b, res):
            return a, b
    raise PlanningError(f"no start/goal pair with a colliding straight line in {attempts} draws")
