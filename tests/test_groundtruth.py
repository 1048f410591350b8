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
    """Configurations whose answer follows from the geometry: two upright arms 3 m apart (iiwa reach
    1.26 m) are free however they bend; a sphere at a link frame collides until the arm bends away;
    arms 0.3 m apart are free upright and collide bent towards each other; a forearm below z = 0
    collides only under the floor rule."""
    from dcplan.kinematics import Kinematics
    from dcplan.scene import Arm, Obstacle

    upright = np.zeros(demo_scene.dof)
    towards = upright.copy()
    towards[[1, 8]] = 1.5  # both shoulders bend 1.5 rad, arm 1 is turned to face arm 0
    down = upright.copy()
    down[[1, 3]] = 2.0, -2.0  # shoulder forward, elbow back: the flange goes below the floor
    apart = dataclasses.replace(demo_scene, arms=(Arm((-1.5, 0.0, 0.0), 0.0), Arm((1.5, 0.0, 0.0), np.pi)), obstacles=())
    assert Kinematics(apart).link_poses(down[None])[0, 0, -1, 2, 3] < 0
    q = np.stack([upright, towards, down])
    np.testing.assert_array_equal(GroundTruth(apart).check(q), [False, False, False])
    floor = dataclasses.replace(apart, collision=CollisionRules(floor=True))
    np.testing.assert_array_equal(GroundTruth(floor).check(q), [False, False, True])
    link4 = Kinematics(apart).link_poses(upright[None])[0, 0, 4, :3, 3]
    sphere = dataclasses.replace(apart, obstacles=(Obstacle("sphere", tuple(link4), radius=0.05),))
    np.testing.assert_array_equal(GroundTruth(sphere).check(q[:2]), [True, False])
    close = dataclasses.replace(apart, arms=(Arm((-0.15, 0.0, 0.0), 0.0), Arm((0.15, 0.0, 0.0), np.pi)))
    np.testing.assert_array_equal(GroundTruth(close).check(q[:2]), [False, True])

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


def test_warm_pool_is_reused_across_calls(demo_scene):
    """A LabelPool keeps its processes between calls (no new worker starts) and labels as one process does."""
    from dcplan.groundtruth import LabelPool

    q1, q2 = uniform_samples(demo_scene, 300, 5), uniform_samples(demo_scene, 200, 6)
    gt = GroundTruth(demo_scene)
    with LabelPool(demo_scene, 2) as pool:
        workers = {w.pid for w in pool._pool._pool}
        first = pool.label(q1, chunk=50)
        second = pool.label(q2, chunk=50)
        assert {w.pid for w in pool._pool._pool} == workers and len(workers) == 2
    np.testing.assert_array_equal(first, gt.check(q1))
    np.testing.assert_array_equal(second, gt.check(q2))
    gt.close()


#: Two neighbouring states of a certified path on paper/pareto-2 (the learned roadmap, query 16
#: of the shipped stream): GRAZE passes 0.25 mm from an obstacle; PyBullet reported it colliding
#: (-0.09 mm) when PREV was checked just before, from a contact point kept from PREV.
PREV = [-2.108099196557254, -0.6177721394531979, 1.7451473433862577, -0.9737308244946541, 0.04176803206329971,
        -0.5422692823250356, -0.10566391252239726, 0.7923747182463148, -0.8828311170172221, -1.157921980729547,
        -0.8391116921824725, 1.9530148424592608, -1.1347252352508028, 1.3380850666852093, 0.3237873381041195,
        0.15508557236284903, 1.3770772923913701, -0.1371347262176842, -1.3091773552175958, 0.5897179265287649,
        0.5587800039853679]
GRAZE = [-2.110607409217977, -0.6114319562924416, 1.7460273550231542, -0.9726760358026911, 0.04787893077959349,
         -0.5418216486745957, -0.09821844487104947, 0.7926240811132812, -0.8800941190184022, -1.1458730053588622,
         -0.8388646253130437, 1.947148420691063, -1.1324628975303517, 1.3453149456800226, 0.3185723605978681,
         0.14920915478515806, 1.3677311111521957, -0.12862445807204648, -1.2998769488399498, 0.5788803823891051,
         0.5690486921791711]


def test_a_grazing_verdict_does_not_depend_on_the_state_checked_before():
    from dcplan.groundtruth import GroundTruth
    from dcplan.scene import load_scene

    scene = load_scene("paper/pareto-2")
    fresh = GroundTruth(scene)
    assert not fresh.collides_one(np.array(GRAZE))
    after = GroundTruth(scene)
    assert list(after.check(np.array([PREV, GRAZE]))) == [False, False]
    assert 0.0 < float(after.clearances(np.array(GRAZE)[None], 0.01)[0]) < 1e-3  # truly grazing, truly free
    assert not after.colliding_pairs(np.array(GRAZE))
