"""The paper's generator: deterministic, follows the distance rules, reproduces the paper's scenes."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from dcplan.dataset import sample_uniform
from dcplan.errors import DcplanError
from dcplan.generator import ARRANGEMENTS, generate
from dcplan.scene import load_scene
from dcplan.transforms import quat_from_euler


def test_deterministic_and_leaves_global_rng_alone():
    np.random.seed(123)
    before = np.random.rand()
    np.random.seed(123)
    a = generate(3, 25, "default", 7)
    assert np.random.rand() == before
    assert generate(3, 25, "default", 7).fingerprint == a.fingerprint
    assert generate(3, 25, "default", 8).fingerprint != a.fingerprint


@pytest.mark.parametrize("arrangement", list(ARRANGEMENTS))
def test_distance_rules(arrangement):
    d_min, d_max = ARRANGEMENTS[arrangement]
    s = generate(3, 30, arrangement, 1)
    bases = np.array([a.base for a in s.arms])
    for i in range(1, len(bases)):
        d = np.linalg.norm(bases[:i] - bases[i], axis=1)
        assert (d >= d_min).all() and (d <= d_max).any()
    assert np.all(np.abs(bases[:, :2]) <= 1.5) and np.all(bases[:, 2] == 0)
    centres = np.array([o.position for o in s.obstacles])
    dist = np.linalg.norm(centres[:, None] - bases[None], axis=2)
    assert (dist >= 0.5).all() and (dist <= 1.25).any(axis=1).all()
    assert np.all((centres[:, 2] >= 0.1) & (centres[:, 2] <= 1.75))
    pair = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(len(centres)) * 9
    assert pair.min() >= 0.1
    assert [o.shape for o in s.obstacles[:4]] == ["box", "sphere", "box", "sphere"]


def test_quaternion_matches_pybullet():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(0, 2 * np.pi, size=(20, 3)):
        np.testing.assert_allclose(quat_from_euler(rpy), p.getQuaternionFromEuler(rpy), atol=1e-7)


def test_bad_arguments():
    with pytest.raises(DcplanError, match="arms: expected an integer >= 1"):
        generate(0, 5)
    with pytest.raises(DcplanError, match="arrangement: expected one of"):
        generate(2, 5, "diagonal")


@pytest.mark.slow
@pytest.mark.parametrize("seed, paper", [(0, 0.713), (1, 0.476), (2, 0.663)])
def test_pareto_occupancy_matches_paper(seed, paper):
    """Loose pin: 3,000 samples, within 3 points of the paper's occupancy (closing note: 5,000)."""
    scene = load_scene(f"paper/pareto-{seed}")
    occ = sample_uniform(scene, 3000, seed=100 + seed, workers=2).occupancy
    assert abs(occ - paper) < 0.03, (seed, occ, paper)
