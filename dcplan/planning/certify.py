"""Certified planning: a learned checker proposes, ground truth certifies, nothing else is returned.

Strategies (``STRATEGIES``; :data:`DEFAULT_STRATEGY` is the measured best):

- ``roadmap``: the persistent lazy roadmap with the learned prior
  (:class:`~dcplan.planning.roadmap.LazyRoadmap`): ground truth checks only the edges of candidate
  paths the model calls free, every verdict is kept, and later queries in the scene reuse it.
- ``lazyprm``: the same roadmap without the learned prior (every unchecked edge presumed free,
  grown with uniform samples): the baseline that shows the prior's own contribution.
- ``repair``: one plan with the learned checker (ground truth answering near the start and goal,
  so a free endpoint is never refused), then dense verification and repair of the colliding
  stretches with ground truth.
- ``groundtruth``: plan with ground truth, then the same verification and repair (what users do
  without a learned checker; the baseline).

Every strategy ends with a path that ground truth accepts at the verification resolution (a
quarter of the planning resolution by default), or reports none. When a learned strategy finds
nothing within its share of the time, it falls back to ground-truth planning (``source`` says so)
and, for the roadmap, keeps the certified fallback path for later queries.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import PlanningError
from ..scene import Scene
from .presets import DEFAULT_PRESET, load_preset
from .roadmap import FREE, TRUST_RADIUS, CorrectedChecker, LazyRoadmap
from .space import JointSpace, check_seconds, path_length
from .verify import DEFAULT_VERIFY_FACTOR, check_method, verify_and_repair

STRATEGIES = ("roadmap", "lazyprm", "repair", "groundtruth")
DEFAULT_STRATEGY = "roadmap"
#: Share of the time limit a learned strategy gets before the ground-truth fallback.
LEARNED_SHARE = 0.5

def validate_strategy(name: str) -> str:
    """``name`` checked against :data:`STRATEGIES` (PlanningError naming the known ones)."""
    if name not in STRATEGIES:
        raise PlanningError(f"certify: unknown strategy {name!r}; expected one of {', '.join(STRATEGIES)}")
    return name


@dataclass
class Certified:
    """A certified planning query.

    Attributes:
        found: a path ground truth accepts at ``resolution`` was returned.
        waypoints: (n, dof) radians (empty when not found).
        source: "learned" (the learned pipeline produced it), "ground truth" (the groundtruth
            strategy), "ground-truth fallback" (a learned strategy gave up and ground truth
            planned it), or "none".
        ground_truth_checks: by phase: "planning" (ground truth as the planner's checker, or near
            the endpoints), "loop" (the roadmap's candidate checks), "verification", "repair",
            "fallback".
        seconds: wall time of the whole query; phase_seconds: by phase as above;
            ground_truth_seconds: wall time inside ground truth (all phases).
        rounds: searches (roadmap) or repair rounds; detail: strategy-specific numbers.
    """

    strategy: str
    found: bool
    waypoints: NDArray[np.float64]
    source: str
    resolution: float
    planning_resolution: float
    seconds: float = 0.0
    ground_truth_seconds: float = 0.0
    rounds: int = 0
    ground_truth_checks: dict[str, int] = field(default_factory=dict)
    phase_seconds: dict[str, float] = field(default_factory=dict)
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def total_ground_truth_checks(self) -> int:
        return int(sum(self.ground_truth_checks.values()))

    @property
    def length(self) -> float:
        return path_length(self.waypoints)

    def as_dict(self) -> dict[str, Any]:
        return {
            "strategy": self.strategy,
            "found": self.found,
            "source": self.source,
            "resolution_rad": self.resolution,
            "planning_resolution_rad": self.planning_resolution,
            "seconds": self.seconds,
            "ground_truth_seconds": self.ground_truth_seconds,
            "rounds": self.rounds,
            "ground_truth_checks": dict(self.ground_truth_checks),
            "ground_truth_checks_total": self.total_ground_truth_checks,
            "phase_seconds": dict(self.phase_seconds),
            "path_length_rad": self.length,
            "detail": self.detail,
        }


class Certifier:
    """Certified queries in one scene with one strategy; keeps the roadmap memory between queries.

    Args:
        scene: the scene.
        ground_truth: the exact checker (its ``n_checked`` / ``seconds`` counters are read).
        model: the learned checker (required by ``roadmap`` and ``repair``).
        strategy: one of :data:`STRATEGIES`.
        preset: planner preset of planning, repair and fallback (default RRTConnect).
        verify_factor: verification resolution as a fraction of the planning resolution.
        memory: a :class:`LazyRoadmap` to continue (``roadmap`` / ``lazyprm``); a new one otherwise.
        fallback: plan with ground truth when the learned pipeline finds nothing in its share.
        roadmap_options: keyword arguments of a new :class:`LazyRoadmap`.
        verify: ``discrete`` (every returned path passes ground truth at ``resolution``) or
            ``exact`` (also certified between its states, :func:`~dcplan.planning.exact.certify_path`;
            a path the roadmap proved discretely is certified exactly and repaired where it is not).
        tolerance: ``verify="exact"``: the grazing tolerance, metres (default: the certifier's).
    """

    def __init__(
        self,
        scene: Scene,
        ground_truth: Any,
        model: Any = None,
        strategy: str = DEFAULT_STRATEGY,
        preset: Any = DEFAULT_PRESET,
        verify_factor: float = DEFAULT_VERIFY_FACTOR,
        memory: LazyRoadmap | None = None,
        fallback: bool = True,
        roadmap_options: dict[str, Any] | None = None,
        seed: int = 0,
        verify: str = "discrete",
        tolerance: float | None = None,
    ) -> None:
        self.strategy = validate_strategy(strategy)
        self.verify = check_method(verify, "verify")
        self.tolerance = tolerance
        if strategy in ("roadmap", "repair") and model is None:
            raise PlanningError(f"certify: strategy {strategy!r} needs a learned checker (got none)")
        if not 0 < verify_factor <= 1:
            raise PlanningError(f"verify_factor: expected a number in (0, 1], got {verify_factor}")
        self.scene = scene
        self.gt = ground_truth
        self.model = model
        self.preset = load_preset(preset)
        self.planning_resolution = JointSpace(scene, self.preset.segment_fraction).resolution
        self.resolution = self.planning_resolution * verify_factor
        self.fallback = bool(fallback)
        self.memory: LazyRoadmap | None = None
        if strategy in ("roadmap", "lazyprm"):
            if memory is not None:
                if not np.isclose(memory.resolution, self.resolution, rtol=1e-9):
                    raise PlanningError(f"memory: certified at {memory.resolution} rad, this run verifies at "
                                        f"{self.resolution} rad")
                memory.prior = model if strategy == "roadmap" else None
                self.memory = memory
            else:
                opts = {"seed": seed, **(roadmap_options or {})}
                self.memory = LazyRoadmap(scene, self.resolution, prior=model if strategy == "roadmap" else None, **opts)

    @property
    def model_id(self) -> str | None:
        """The identity a saved memory is bound to: the model's for ``roadmap``, None otherwise."""
        return self.model.identity() if self.strategy == "roadmap" else None

    def load_memory(self, path: Any) -> LazyRoadmap:
        """Continue the roadmap saved in ``path`` (PlanningError naming the file if it does not fit)."""
        if self.memory is None:
            raise PlanningError(f"memory: strategy {self.strategy!r} keeps no memory (use roadmap or lazyprm)")
        prior = self.model if self.strategy == "roadmap" else None
        self.memory = LazyRoadmap.load(path, self.scene, prior=prior, model_id=self.model_id, resolution=self.resolution)
        return self.memory

    def save_memory(self, path: Any) -> None:
        """Write the roadmap to ``path`` (atomically), bound to the scene, the model and the resolution."""
        if self.memory is None:
            raise PlanningError(f"memory: strategy {self.strategy!r} keeps no memory (use roadmap or lazyprm)")
        self.memory.save(path, self.model_id)

    # ------------------------------------------------------------------ one query

    def query(self, start: Any, goal: Any, time: float = 10.0, seed: int = 0) -> Certified:
        """Certified path start -> goal within about ``time`` seconds (see the module docstring)."""
        time = check_seconds(time)
        from .plan import as_configuration

        s = as_configuration(self.scene, start, "start")
        g = as_configuration(self.scene, goal, "goal")
        t0 = _time.perf_counter()
        n0, gs0 = self.gt.n_checked, self.gt.seconds
        out = Certified(self.strategy, False, np.zeros((0, self.scene.dof)), "none", self.resolution,
                        self.planning_resolution,
                        ground_truth_checks={k: 0 for k in ("planning", "loop", "verification", "repair", "fallback")},
                        phase_seconds={})
        if self.strategy in ("roadmap", "lazyprm"):
            self._roadmap_query(s, g, time, out)
        else:
            self._plan_query(s, g, time, seed, out)
        if not out.found and self.fallback and self.strategy != "groundtruth":
            left = max(time - (_time.perf_counter() - t0), 0.25 * time)
            self._fallback(s, g, left, seed, out)
        out.seconds = _time.perf_counter() - t0
        out.ground_truth_seconds = self.gt.seconds - gs0
        counted = out.total_ground_truth_checks
        if self.gt.n_checked - n0 != counted:  # every ground-truth check belongs to a phase
            out.detail["uncounted_ground_truth_checks"] = self.gt.n_checked - n0 - counted
        return out

    def _count(self, out: Certified, phase: str, n_before: int, t_before: float) -> None:
        out.ground_truth_checks[phase] = out.ground_truth_checks.get(phase, 0) + self.gt.n_checked - n_before
        out.phase_seconds[phase] = out.phase_seconds.get(phase, 0.0) + _time.perf_counter() - t_before

    def _roadmap_query(self, s: NDArray[np.float64], g: NDArray[np.float64], time: float, out: Certified) -> None:
        assert self.memory is not None
        n, t = self.gt.n_checked, _time.perf_counter()
        budget = time * (LEARNED_SHARE if self.fallback else 1.0)
        rep = self.memory.query(self.gt, s, g, time=budget)
        self._count(out, "loop", n, t)
        # the roadmap's own split: growth (ground truth near the endpoints) is planning
        grow = rep.ground_truth_checks.get("growth", 0)
        out.ground_truth_checks["loop"] -= grow
        out.ground_truth_checks["planning"] += grow
        out.rounds = rep.rounds
        out.detail["roadmap"] = rep.as_dict()
        out.detail["memory"] = self.memory.stats()
        if rep.found and self.verify == "exact":  # proven at the resolution; now between the states too
            self._verify_repair(rep.waypoints, time, 0, out, "learned")
        elif rep.found:
            out.found, out.waypoints, out.source = True, rep.waypoints, "learned"

    def _plan_query(self, s: NDArray[np.float64], g: NDArray[np.float64], time: float, seed: int, out: Certified) -> None:
        from .plan import plan

        exact = self.strategy == "groundtruth"
        if exact:
            checker: Any = self.gt
        else:
            checker = CorrectedChecker(self.model, self.gt, np.stack([s, g]), None, TRUST_RADIUS)
        n, t = self.gt.n_checked, _time.perf_counter()
        budget = time if exact or not self.fallback else time * LEARNED_SHARE
        r = plan(self.scene, checker, s, g, preset=self.preset, time=budget, seed=seed, stop_on_first=True,
                 name="groundtruth" if exact else "learned")
        self._count(out, "planning", n, t)
        out.detail["plan"] = {"planning_seconds": r.planning_seconds, "simplify_seconds": r.simplify_seconds,
                              "counts": r.counts.as_dict(), "exact": r.exact}
        if not r.exact:
            return
        self._verify_repair(r.waypoints, time, seed, out, "ground truth" if exact else "learned")

    def _verify_repair(self, w: NDArray[np.float64], time: float, seed: int, out: Certified, source: str,
                       phase: str | None = None) -> None:
        """Verify (and repair) ``w``; checks and seconds go to "verification" and "repair", or all to ``phase``."""
        n, t = self.gt.n_checked, _time.perf_counter()
        chk = verify_and_repair(self.scene, w, self.gt, self.resolution, do_repair=True,
                                time=max(0.5, time / 4), seed=seed, method=self.verify, tolerance=self.tolerance)
        verified, v_seconds = chk.verification.states_checked, chk.verification.seconds
        split = {"verification": (verified, v_seconds),
                 "repair": (self.gt.n_checked - n - verified, _time.perf_counter() - t - v_seconds)}
        for key, (checks, seconds) in split.items():
            key = phase or key
            out.ground_truth_checks[key] += checks
            out.phase_seconds[key] = out.phase_seconds.get(key, 0.0) + seconds
        out.detail.setdefault("verification", []).append(chk.as_dict(self.planning_resolution))
        if chk.repair is not None:
            out.rounds += chk.repair.rounds
        if chk.valid:
            out.found, out.waypoints, out.source = True, chk.waypoints, source

    def _fallback(self, s: NDArray[np.float64], g: NDArray[np.float64], time: float, seed: int, out: Certified) -> None:
        """Ground-truth planning with the query's ``seed``: the planning the user would have run
        without a learned checker (in the benchmarks, the very run of the ground-truth baseline,
        so success is compared pairwise; RRTConnect's solve time on one problem spreads widely
        with the seed: 2-20 s on dof-2arms-0 test problem 8)."""
        from .plan import plan

        n, t = self.gt.n_checked, _time.perf_counter()
        r = plan(self.scene, self.gt, s, g, preset=self.preset, time=time, seed=seed, stop_on_first=True,
                 name="groundtruth", planner_data=self.memory is not None)
        self._count(out, "fallback", n, t)
        if self.memory is not None and r.graph is not None:  # ground truth's exploration stays for later queries
            self.memory.add_tree(*r.graph, (self.memory.vertex(s), self.memory.vertex(g)), vertex_state=FREE)
        if not r.exact:
            return
        self._verify_repair(r.waypoints, time, seed, out, "ground-truth fallback", phase="fallback")
        if out.found and self.memory is not None:
            self.memory.add_certified_path(out.waypoints)


def path_json(scene: Scene, r: Certified, checker: str, preset: Any, seed: int, time: float,
              start: NDArray[np.float64], goal: NDArray[np.float64]) -> dict[str, Any]:
    """The path file (``dcplan-path`` v1, what the viewer reads) of a certified query."""
    preset = load_preset(preset)
    return {
        "format": "dcplan-path", "version": 1, "scene": scene.name, "fingerprint": scene.fingerprint,
        "checker": checker, "preset": preset.as_dict(), "seed": int(seed), "time_limit_seconds": float(time),
        "start": np.asarray(start).tolist(), "goal": np.asarray(goal).tolist(),
        "found": r.found, "exact": r.found, "status": "certified" if r.found else "not certified",
        "path_length_rad": r.length, "resolution_rad": r.planning_resolution,
        "waypoints": r.waypoints.tolist(),
        "verification": {"checker": "groundtruth", "valid": r.found, "resolution_rad": r.resolution},
        "certified": r.as_dict(),
    }


def learned_share(results: list[Certified]) -> float:
    """Fraction of found paths that came from the learned pipeline (not a ground-truth fallback)."""
    found = [r for r in results if r.found]
    return float(np.mean([r.source == "learned" for r in found])) if found else 0.0
