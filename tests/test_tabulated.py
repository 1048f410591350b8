"""The tabulated DeepCollide kernel (one state and small batches) against the exact GEMM path."""

from __future__ import annotations

import numpy as np
import pytest

from dcplan.dataset import sample_uniform
from dcplan.models import DeepCollide
from dcplan.models.deepcollide import TABULATED_MAX
from dcplan.models.tabulated import TabulatedNetwork, feature_ranges, quantize

# The paper's encoding (L 12) on a narrow network: the table has the paper's frequencies.
SETTING = {"L": 12, "width": 32, "epochs": 8, "patience": 0, "threads": 1, "seed": 0}


@pytest.fixture(scope="module")
def model(demo_scene):
    return DeepCollide(demo_scene, **SETTING).fit(sample_uniform(demo_scene, 2000, seed=31, workers=1))


@pytest.fixture(scope="module")
def queries(demo_scene):
    return np.random.default_rng(5).uniform(demo_scene.lower, demo_scene.upper, (3000, demo_scene.dof))


def exact_scores(model, q):
    model.exact_inference = True
    try:
        return model.score(q)
    finally:
        model.exact_inference = False


def test_feature_ranges_bound_every_reachable_feature(model, queries):
    lo, hi = feature_ranges(model.kinematics)
    x = model.kinematics.features(queries)
    assert lo.shape == hi.shape == (model.n_features,)
    assert np.all(x >= lo) and np.all(x <= hi)
    assert np.all(hi - lo < 3.0)  # an iiwa reaches ~1.3 m: the ranges are not vacuous


def test_tabulated_scores_match_the_exact_network(model, queries):
    tab = model.tabulated()
    assert isinstance(tab, TabulatedNetwork)
    exact = exact_scores(model, queries)
    approx = tab.score(queries)
    err = np.abs(approx - exact)
    assert err.max() < 5e-3 * max(1.0, np.abs(exact).max())
    assert np.mean((approx > 0) == (exact > 0)) >= 0.998
    # A coarser table is measurably worse: the grid step is what sets the error.
    coarse = TabulatedNetwork(model._folded, model.kinematics, step=0.1).score(queries)
    assert np.abs(coarse - exact).max() > 5 * err.max()


def test_small_batches_and_single_states_use_the_kernel(model, queries):
    q = queries[:TABULATED_MAX]
    tab = model.tabulated().score(q)
    np.testing.assert_array_equal(model.score(q), tab)
    one = np.array([model.score_one(row) for row in q])
    np.testing.assert_allclose(one, tab, rtol=0, atol=1e-6)
    assert [model.collides_one(row) for row in q] == list(model.collides(q))
    # Lists and strided views give the same answers as contiguous float64 rows.
    assert model.collides_one(list(q[3])) == model.collides_one(q[3])
    assert model.score_one(np.asfortranarray(q)[4]) == pytest.approx(tab[4], abs=1e-6)
    with pytest.raises(Exception, match=r"expected shape \(14,\)"):
        model.collides_one(q[:2])
    # Larger batches take the exact path.
    big = queries[: TABULATED_MAX + 1]
    np.testing.assert_array_equal(model.score(big), exact_scores(model, big))


def test_exact_inference_switch(model, queries):
    q = queries[:5]
    model.exact_inference = True
    try:
        assert model.tabulated() is None
        np.testing.assert_allclose(model.score(q), model.score_features(model.features(q)), rtol=0, atol=0)
        np.testing.assert_allclose([model.score_one(r) for r in q], model.score(q), rtol=1e-5, atol=1e-5)
    finally:
        model.exact_inference = False
    assert model.tabulated() is not None


def test_quantize_round_trip():
    t = np.random.default_rng(0).normal(size=(3, 7, 5)) * np.array([1.0, 100.0, 0.01])[:, None, None]
    q, scale = quantize(t)
    assert q.dtype == np.int16 and scale.shape == (3,)
    back = q * scale[:, None, None]
    assert np.all(np.abs(back - t) <= scale[:, None, None] / 2 + 1e-15)
    assert np.abs(q).max() == 32767


def test_threads_sharing_a_model_get_the_sequential_answers(model, queries):
    """The kernel releases the GIL: concurrent one-state calls on one model must not share buffers."""
    from concurrent.futures import ThreadPoolExecutor

    q = queries[:600]
    sequential = [model.score_one(row) for row in q]
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(model.score_one, q))
    assert threaded == sequential
