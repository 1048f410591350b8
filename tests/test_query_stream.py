"""The query-stream benchmark's arithmetic and its shipped streams (no planning here)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmark_module import load_benchmark
from dcplan.problems import load_problems
from dcplan.scene import load_scene

qs = load_benchmark("query_stream")


def total(a: float, n: float, c: float) -> float:
    return a + c * n


@pytest.mark.parametrize("ratio", [1.0, 1 / 3])
def test_ratio_cost_is_where_the_totals_meet_that_ratio(ratio):
    a_r, n_r, a_g, n_g = 0.166, 1160.0, 0.016, 4650.0  # the roadmap: more overhead, fewer checks
    c = qs.ratio_cost(a_r, n_r, a_g, n_g, ratio)
    assert math.isclose(total(a_r, n_r, c), ratio * total(a_g, n_g, c), rel_tol=1e-9)
    assert total(a_r, n_r, 2 * c) < ratio * total(a_g, n_g, 2 * c)  # dearer checks: the roadmap wins
    assert total(a_r, n_r, c / 2) > ratio * total(a_g, n_g, c / 2)


def test_ratio_cost_edge_cases():
    assert qs.ratio_cost(0.01, 100, 0.02, 1000, 1.0) == 0.0  # ahead at any cost
    assert math.isinf(qs.ratio_cost(0.2, 5000, 0.02, 1000, 1.0))  # more checks and more overhead: never
    assert math.isinf(qs.ratio_cost(0.2, 400, 0.02, 1000, 1 / 3))  # not 3x fewer checks: never 1/3


@pytest.mark.parametrize("k", [0, 1, 2])
def test_shipped_streams_fit_their_scenes(k):
    scene = load_scene(f"paper/pareto-{k}")
    problems = load_problems(qs.stream_file(scene.name), scene)  # checks fingerprint, lengths, limits
    assert len(problems) == 50 and problems.solve_time == 20.0
    assert np.all(np.linalg.norm(problems.starts - problems.goals, axis=1) > 0)
