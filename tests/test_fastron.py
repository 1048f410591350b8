"""Fastron on a 2-D toy problem with a known disc obstacle, and Fastron FK on the demo scene."""

from __future__ import annotations

import numpy as np
import pytest

from dcplan.dataset import Dataset
from dcplan.errors import ModelError
from dcplan.metrics import confusion, majority_accuracy
from dcplan.models import FastronFK, load_model
from dcplan.models.fastron import FastronKernelModel, rq_kernel

CENTRE, RADIUS = np.array([0.2, -0.1]), 0.5
LO, HI = np.array([-1.0, -1.0]), np.array([1.0, 1.0])


def disc(p: np.ndarray) -> np.ndarray:
    """Toy ground truth: True inside the disc."""
    return np.linalg.norm(np.asarray(p) - CENTRE, axis=1) < RADIUS


@pytest.fixture(scope="module")
def toy():
    rng = np.random.default_rng(0)
    x, xt = rng.uniform(LO, HI, (2000, 2)), rng.uniform(LO, HI, (5000, 2))
    return x, disc(x), xt, disc(xt)


def test_kernel_is_the_rational_quadratic():
    a = np.array([[0.0, 0.0], [1.0, 2.0]])
    b = np.array([[0.0, 0.0], [3.0, 0.0]])
    k = rq_kernel(a, b, gamma=2.0)
    d2 = ((a[:, None] - b[None]) ** 2).sum(-1)
    np.testing.assert_allclose(k, (1 + d2) ** -2.0)
    assert k[0, 0] == 1.0


@pytest.mark.parametrize("gamma,beta", [(10.0, 1.0), (10.0, 100.0), (50.0, 1.0)])
def test_toy_disc_accuracy_and_own_stopping_rule(toy, gamma, beta):
    x, y, xt, yt = toy
    m = FastronKernelModel(gamma=gamma, beta=beta, max_updates=20000, max_support_points=2000).fit(x, y)
    acc = confusion(m.score(xt) > 0, yt).accuracy
    assert acc >= 0.97
    assert m.stop_reason_ == "converged" and m.n_iterations_ < 20000
    # Converged means every training margin is positive.
    assert np.all(np.where(y, 1, -1) * m.score(x) > 0)
    assert 0 < len(m.alpha_) < len(x) and np.all(m.alpha_ != 0)
    # Support points' alphas have the sign of their labels' targets.
    assert np.all((m.alpha_ > 0) == m.support_labels_)


def test_redundant_support_points_are_removed(toy):
    x, y, _, _ = toy
    m = FastronKernelModel(gamma=10.0, beta=1.0, max_updates=20000, max_support_points=2000).fit(x, y)
    # More corrections happened than support points remain: some were removed as redundant.
    assert m.n_iterations_ > len(m.alpha_)
    rest = np.where(m.support_labels_, 1, -1) * (
        rq_kernel(m.support_features_, m.support_features_, 10.0) @ m.alpha_ - m.alpha_
    )
    assert np.all(rest <= 0)  # no support point left that the others classify on their own


def test_max_updates_and_max_support_points(toy):
    x, y, _, _ = toy
    m = FastronKernelModel(gamma=10.0, beta=1.0, max_updates=7, max_support_points=2000).fit(x, y)
    assert m.stop_reason_ == "max_updates" and m.n_iterations_ == 7 and len(m.alpha_) <= 7
    m = FastronKernelModel(gamma=10.0, beta=1.0, max_updates=5000, max_support_points=5).fit(x, y)
    assert len(m.alpha_) <= 5 and m.stop_reason_ == "support_full"


def test_beta_biases_towards_collision(toy):
    x, y, xt, yt = toy
    # 300 points leave the boundary uncertain, so the bias shows (on 2000 both TPRs are 0.993: a
    # model that ignored beta would pass a >= test there). Measured: TPR 0.951 -> 0.995, TNR 0.976 -> 0.960.
    lo = FastronKernelModel(gamma=10.0, beta=1.0, max_updates=20000).fit(x[:300], y[:300])
    hi = FastronKernelModel(gamma=10.0, beta=100.0, max_updates=20000).fit(x[:300], y[:300])
    c_lo, c_hi = confusion(lo.score(xt) > 0, yt), confusion(hi.score(xt) > 0, yt)
    assert c_hi.tpr >= c_lo.tpr + 0.02 and c_hi.tnr < c_lo.tnr, (c_lo, c_hi)


def test_active_learning_labels_allowance_points_within_bounds(toy):
    x, y, xt, yt = toy
    m = FastronKernelModel(gamma=10.0, beta=1.0, max_updates=20000).fit(x[:300], y[:300])
    seen = []

    def labeller(p):
        seen.append(p.copy())
        return disc(p)

    before = confusion(m.score(xt) > 0, yt).accuracy
    n = m.active_learning(labeller, LO, HI, allowance=400, kns=4, sigma=0.1, rng=np.random.default_rng(1))
    assert n == 400 and len(seen) == 1 and seen[0].shape == (400, 2)
    assert np.all(seen[0] >= LO) and np.all(seen[0] <= HI)
    assert m.history_[-1]["n_points"] == 400 + m.history_[0]["n_support"]
    # the 400 labels near the boundary help (measured: 97.1 % -> 98.9 %), not merely do no harm
    assert confusion(m.score(xt) > 0, yt).accuracy >= before + 0.01, before


def test_single_state_equals_batched(toy):
    x, y, xt, _ = toy
    m = FastronKernelModel(gamma=10.0, beta=1.0).fit(x, y)
    batched = m.score(xt[:50])
    one = np.array([m.score_one_features(row) for row in xt[:50]])
    np.testing.assert_allclose(one, batched, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- Fastron FK on a scene


@pytest.fixture(scope="module")
def demo_data(demo_scene):
    from dcplan.dataset import sample_uniform

    return sample_uniform(demo_scene, 2000, seed=3, workers=1), sample_uniform(demo_scene, 600, seed=4, workers=1)


def test_fastron_fk_beats_majority_and_round_trips(demo_scene, demo_data, tmp_path):
    train, test = demo_data
    m = FastronFK(demo_scene, beta=1.0).fit(train)
    acc = confusion(m.collides(test.q), test.collides).accuracy
    assert acc >= majority_accuracy(test.collides) + 0.03
    assert m.training_summary_["stop_reason"] in ("converged", "support_full", "max_updates")
    path = tmp_path / "f.safetensors"
    m.save(path)
    m2 = load_model(path, demo_scene)
    assert isinstance(m2, FastronFK) and m2.n_support == m.n_support
    np.testing.assert_array_equal(m2.score(test.q), m.score(test.q))
    np.testing.assert_allclose([m2.score_one(q) for q in test.q[:20]], m.score(test.q[:20]), rtol=1e-9, atol=1e-9)


def test_fastron_fk_active_learning_uses_the_labeller(demo_scene, demo_data):
    from dcplan.groundtruth import GroundTruth

    train, _ = demo_data
    gt = GroundTruth(demo_scene)
    try:
        m = FastronFK(demo_scene, beta=1.0, active_rounds=1, allowance=100).fit(train.subset(slice(0, 500)), labeller=gt.check)
    finally:
        gt.close()
    assert gt.n_checked == 100
    assert m.training_summary_["active_labelled"] == 100 and len(m.training_summary_["rounds"]) == 2


def test_fastron_hyperparameter_errors(demo_scene):
    with pytest.raises(ModelError, match="unknown hyperparameter gama; valid: gamma, beta"):
        FastronFK(demo_scene, gama=3)
    with pytest.raises(ModelError, match="gamma: expected a number > 0"):
        FastronFK(demo_scene, gamma=0)


def test_fit_rejects_another_scenes_dataset(demo_scene, pareto0):
    ds = Dataset(np.zeros((4, pareto0.dof)), np.array([True, False, True, False]), pareto0.fingerprint)
    with pytest.raises(Exception, match="fingerprint"):
        FastronFK(demo_scene).fit(ds)
