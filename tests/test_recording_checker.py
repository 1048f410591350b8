"""RecordingChecker: ground truth's verdicts on the states a planner visits, recorded as labels."""

from __future__ import annotations

import numpy as np

from dcplan.groundtruth import GroundTruth
from dcplan.planning import plan, random_query
from dcplan.planning.checkers import RecordingChecker, is_exact
from dcplan.scene import load_scene


def test_records_every_state_with_ground_truths_answer():
    scene = load_scene("demo")
    gt = GroundTruth(scene)
    rec = RecordingChecker(gt, scene.dof)
    q = np.random.default_rng(0).uniform(scene.lower, scene.upper, (40, scene.dof))
    batch = rec.check(q[:30])
    ones = [rec.collides_one(x) for x in q[30:]]
    assert np.array_equal(rec.recorder.q, q)
    assert np.array_equal(rec.recorder.collides, np.r_[batch, ones])
    assert np.array_equal(rec.recorder.collides, GroundTruth(scene).check(q))
    assert rec.n_checked == gt.n_checked == 40  # the wrapped checker's counters show through
    assert is_exact(rec)  # a planner treats it as ground truth (sequential motion checks)


def test_a_plan_through_the_wrapper_is_the_plan_of_ground_truth():
    scene = load_scene("demo")
    gt = GroundTruth(scene)
    s, g = random_query(scene, np.random.default_rng(3), gt)
    plain = plan(scene, GroundTruth(scene), s, g, time=2.0, seed=5, simplify=False)
    rec = RecordingChecker(GroundTruth(scene), scene.dof)
    wrapped = plan(scene, rec, s, g, time=2.0, seed=5, simplify=False)
    assert plain.exact and wrapped.exact
    assert rec.recorder.n == rec.n_checked > 0  # every ground-truth check was recorded
    assert wrapped.counts.as_dict() == plain.counts.as_dict()  # same checks, in the same order
