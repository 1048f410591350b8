"""Ground truth against a slow, obviously-correct reference: per link pair closest points."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
import pytest

from dcplan.dataset import uniform_samples
from dcplan.groundtruth import GroundTruth, label
from dcplan.scene import CollisionRules, Scene


def reference_min_distance(gt: GroundTruth, q: np.ndarray) -> float:
    """Smallest signed distance over every pair the rules check (inf when none is within 5 cm)."""
    w = gt.world
    w.set_configuration(q)
    links = [-1] + list(range(w.n_links))
    pairs = []
    for i, a in enumerate(w.arms):
        for b in w.arms[i + 1 :]:
            pairs += [(a, la, b, lb) for la in links for lb in links]
        pairs += [(a, la, o, -1) for o in w.obstacles for la in links]
        if gt.scene.collision.self_collision:
            pairs += [(a, la, a, lb) for la in links for lb in links if lb - la > 1]
        if gt.scene.collision.floor:
            pairs += [(a, la, w.floor, -1) for la in links if la != -1]
    best = np.inf
    for a, la, b, lb in pairs:
        for c in p.getClosestPoints(a, b, 0.05, la, lb, physicsClientId=w.client):
            best = min(best, c[8])
    return best


def _agreement(scene: Scene, n: int, seed: int) -> tuple[float, np.ndarray, np.ndarray]:
    gt = GroundTruth(scene)
    q = uniform_samples(scene, n, seed)
    fast = gt.check(q)
    dist = np.array([reference_min_distance(gt, row) for row in q])
    gt.close()
    slow = dist < 0
    return float((fast == slow).mean()), dist[fast != slow], slow


def test_matches_reference_on_paper_rules(demo_scene):
    agree, off, slow = _agreement(demo_scene, 800, seed=1)
    assert 0.05 < slow.mean() < 0.95  # both classes present
    assert agree >= 0.995, agree
    assert np.all(np.abs(off) < 1e-3), off


@pytest.mark.parametrize("rules", [CollisionRules(self_collision=True), CollisionRules(floor=True)])
def test_matches_reference_with_self_and_floor_rules(demo_scene, rules):
    scene = dataclasses.replace(demo_scene, collision=rules)
    base_rate = GroundTruth(demo_scene).check(uniform_samples(scene, 300, 2)).mean()
    agree, off, slow = _agreement(scene, 300, seed=2)
    assert agree >= 0.995, agree
    assert np.all(np.abs(off) < 1e-3), off
    assert slow.mean() > base_rate  # the extra rule adds collisions


def test_known_configurations(demo_scene):
    gt = GroundTruth(demo_scene)
    q = uniform_samples(demo_scene, 200, 3)
    labels = gt.check(q)
    assert labels.dtype == bool and labels.shape == (200,)
    # single configuration gives a scalar; same answer as in the batch
    assert bool(gt.check(q[5])) == labels[5]
    assert gt.n_checked == 201


def test_pool_equals_single_process(demo_scene):
    q = uniform_samples(demo_scene, 600, 4)
    single = label(demo_scene, q, workers=1)
    pooled = label(demo_scene, q, workers=2, chunk=64)
    np.testing.assert_array_equal(single, pooled)
    assert label(demo_scene, q[:0], workers=2).shape == (0,)
    with pytest.raises(ValueError, match="workers"):
        label(demo_scene, q, workers=0)
