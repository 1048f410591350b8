"""Re-checking a learned planner's path with the model itself, finer, before it is returned.

OMPL checks an edge at the planning resolution; a thin obstacle can sit between two checked
states. :func:`plan_rechecked` plans, then asks the same checker about every state of the path at
``resolution / factor`` in one batched call (:func:`dcplan.planning.verify.densify`); a path the
model itself finds colliding there is not returned: it plans again (a new seed, the time left)
until a path passes or the time is spent. No ground truth is involved: the answer is still the
model's, never "collision-free".
"""

from __future__ import annotations

import time as _time
from typing import Any

import numpy as np

from ..errors import PlanningError
from .plan import PlanResult, plan
from .verify import densify


def recheck_path(checker: Any, waypoints: Any, resolution: float) -> bool:
    """Whether ``checker`` calls every state of the path (n, dof) free at ``resolution`` radians."""
    states, _ = densify(np.asarray(waypoints, dtype=np.float64), resolution)
    return not bool(np.asarray(checker.check(states)).any())


def plan_rechecked(scene: Any, checker: Any, start: Any, goal: Any, factor: float = 4.0, time: float = 1.0,
                   seed: int = 0, tries: int = 20, **plan_options: Any) -> PlanResult:
    """:func:`~dcplan.planning.plan.plan`, returning only a path ``checker`` passes at the planning
    resolution / ``factor``; replans (seed + 1, ...) within ``time`` seconds in all, at most
    ``tries`` times. The result's ``status`` says "rechecked" or why nothing passed;
    ``planning_seconds`` covers every attempt and its recheck."""
    if not (np.isfinite(factor) and factor >= 1):
        raise PlanningError(f"recheck factor: expected a number >= 1, got {factor!r}")
    t0 = _time.perf_counter()
    result: PlanResult | None = None
    for k in range(max(1, int(tries))):
        left = time - (_time.perf_counter() - t0)
        if result is not None and left <= 1e-3:
            break
        left = max(left, 1e-3)
        result = plan(scene, checker, start, goal, time=left, seed=seed + k, **plan_options)
        if not result.exact:
            break  # the planner found nothing in the time left: another try would not either
        if recheck_path(checker, result.waypoints, result.resolution / factor):
            result.status = f"rechecked at 1/{factor:g} of the resolution (try {k + 1})"
            break
        result.found = result.exact = False
        result.waypoints = result.waypoints[:0]
        result.status = f"every path failed the recheck at 1/{factor:g} of the resolution ({k + 1} tries)"
    assert result is not None
    result.planning_seconds = _time.perf_counter() - t0
    return result
