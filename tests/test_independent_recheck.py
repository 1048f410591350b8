"""The tests' independent re-check (tests/independent_recheck.py) catches a verifier that checked less
than it claims: its own negative control."""

from __future__ import annotations

import numpy as np

from dcplan.planning import JointSpace, random_query, repair
from independent_recheck import recheck


def test_recheck_rejects_a_path_checked_at_its_waypoints_only(demo_scene, gt):
    start, goal = random_query(demo_scene, np.random.default_rng(2), gt)
    res = JointSpace(demo_scene).resolution / 4
    line = np.stack([start, goal])  # both waypoints free: a waypoints-only verifier would call it valid
    assert not gt.check(line).any()
    bad = recheck(line, gt, res)
    assert bad.colliding > 0 and not bad.consistent, bad
    w, report = repair(demo_scene, line, gt, res, time=5.0, seed=0)  # verified at res: consistent
    assert report.valid and recheck(w, gt, res).consistent
