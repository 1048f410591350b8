"""Ground-truth clearances, the motion bound and exact path certification (dcplan.planning.exact)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
import pytest

from dcplan.dataset import uniform_samples
from dcplan.errors import ConfigurationError, PlanningError
from dcplan.groundtruth import GroundTruth
from dcplan.kinematics import Kinematics
from dcplan.motionbound import MotionBound, collision_points
from dcplan.planning import plan, random_query
from dcplan.planning.exact import ExactCertifier, certify_path
from dcplan.planning.verify import planning_resolution, verify_path
from dcplan.scene import CollisionRules
from dcplan.urdf import resolve

RULES = [None, CollisionRules(self_collision=True, floor=True)]


def _scene(scene, rules):
    return scene if rules is None else dataclasses.replace(scene, collision=rules)


def _reference(gt: GroundTruth, q: np.ndarray, cap: float) -> float:
    """Smallest counted distance within ``cap`` by body-against-body queries (no AABB filter)."""
    w = gt.world
    w.set_configuration(q)
    best = cap
    statics = w.obstacles + ([w.floor] if w.floor is not None else [])
    for i, a in enumerate(w.arms):
        for b in w.arms[i:] + statics:
            for c in p.getClosestPoints(a, b, cap, physicsClientId=w.client):
                if gt._counts(c[1], c[3], c[2], c[4]):
                    best = min(best, c[8])
    return best


# --------------------------------------------------------------------------- clearances

@pytest.mark.parametrize("name", ["demo", "pareto0"])
@pytest.mark.parametrize("rules", RULES, ids=["paper-rules", "self+floor"])
def test_clearances_sign_is_check(name, rules, demo_scene, pareto0):
    scene = _scene(demo_scene if name == "demo" else pareto0, rules)
    gt = GroundTruth(scene)
    q = uniform_samples(scene, 150, 11)
    hit = gt.check(q)
    n0 = gt.n_checked
    c = gt.clearances(q, 0.05)
    assert c.shape == (150,) and gt.n_checked == n0 + 150
    assert 0.05 < hit.mean() < 0.95  # both classes present
    np.testing.assert_array_equal(c < 0, hit)
    assert np.all(c[~hit] >= 0) and np.all(c <= 0.05)
    assert np.any((c[~hit] > 0) & (c[~hit] < 0.05))  # distances measured, not only the cap
    # against the body-level reference (nothing lost to the AABB filter)
    ref = np.array([_reference(gt, row, 0.05) for row in q[:60]])
    np.testing.assert_allclose(c[:60], ref, atol=1e-4)
    # the one-state forms agree with the batch
    assert gt.clearances(q[3], 0.05) == pytest.approx(c[3])
    assert gt.pair_clearances(q[3], 0.05).clearance == pytest.approx(c[3])
    gt.close()


def test_pair_clearances_list_pairs_within_cap(pareto0):
    gt = GroundTruth(pareto0)
    q = uniform_samples(pareto0, 20, 3)
    for row in q:
        pc = gt.pair_clearances(row, 0.1)
        assert pc.a.shape == pc.b.shape == pc.distance.shape
        assert np.all(pc.distance <= 0.1) and np.all((pc.a >= 0) & (pc.a < pc.n_ends))
        assert np.all(pc.b < pc.n_ends) and np.all(pc.b >= -1)
        small = gt.pair_clearances(row, 0.02)
        assert set(zip(small.a.tolist(), small.b.tolist())) <= set(zip(pc.a.tolist(), pc.b.tolist()))
    gt.close()


@pytest.mark.parametrize("cap", [0.0, -0.1, math.nan, math.inf, "x"])
def test_bad_cap(gt, cap):
    with pytest.raises(ValueError, match="cap: expected a finite distance > 0 m"):
        gt.clearances(np.zeros(gt.scene.dof), cap)


def test_free_radii_collides_is_check_and_batches(pareto0):
    gt = GroundTruth(pareto0)
    mb = MotionBound(pareto0)
    q = uniform_samples(pareto0, 120, 5)
    rng = np.random.default_rng(0)
    hit = gt.check(q)
    for row, h in zip(q, hit):
        motion = np.stack([mb.displacement(rng.normal(size=pareto0.dof) * 0.1) for _ in range(2)])
        both = gt.free_radii(row, motion, np.array([1.0, 0.5]), 0.1)
        assert [fr.collides for fr in both] == [bool(h)] * 2
        one = gt.free_radii(row, motion[1:], np.array([0.5]), 0.1)[0]
        assert one == both[1]
        if not h:
            assert 0.0 <= both[0].radius <= 1.0 and both[1].radius <= 0.5
    gt.close()


# --------------------------------------------------------------------------- motion bound

@pytest.mark.parametrize("scale", [0.05, 0.5, 3.0])
def test_bound_covers_sampled_motions_of_every_link(pareto0, scale):
    """Every collision point of every link moves, at every sampled instant t of a straight motion,
    by at most t times the bound (positions from FK, checked against PyBullet below)."""
    mb, kin = MotionBound(pareto0), Kinematics(pareto0)
    pts = collision_points(resolve(pareto0.robot.urdf))
    rng = np.random.default_rng(int(scale * 100))
    starts = uniform_samples(pareto0, 25, 7)
    t = np.linspace(0.0, 1.0, 41)
    ratios = []
    for a in starts:
        d = rng.normal(size=pareto0.dof)
        b = np.clip(a + d * scale / np.linalg.norm(d), pareto0.lower, pareto0.upper)
        poses = kin.link_poses(a + t[:, None] * (b - a))  # (T, arms, links, 4, 4)
        bound = mb.segment(a, b).reshape(kin.n_arms, kin.n_links)
        for k in range(kin.n_links):
            world = np.einsum("taij,vj->tavi", poses[:, :, k, :3, :3], pts[k]) + poses[:, :, k, None, :3, 3]
            disp = np.linalg.norm(world - world[:1], axis=-1).max(axis=-1)  # (T, arms)
            assert np.all(disp <= t[:, None] * bound[None, :, k] + 1e-12), (k, (disp - t[:, None] * bound[:, k]).max())
            moving = bound[:, k] > 0
            ratios += list(disp[-1, moving] / bound[moving, k])
    assert np.all(mb.radii[0] == 0)  # the base never moves
    assert max(ratios) > 0.5  # negative control: the bound is not vacuous


def test_fk_link_frames_match_pybullet(pareto0):
    """The frames the bound test uses are PyBullet's link frames (so it tests the real motion)."""
    gt = GroundTruth(pareto0)
    kin = Kinematics(pareto0)
    q = uniform_samples(pareto0, 5, 1)
    poses = kin.link_poses(q)
    w = gt.world
    for i, row in enumerate(q):
        w.set_configuration(row)
        for arm, body in enumerate(w.arms):
            for link in range(w.n_links):
                pos = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=w.client)[4]
                np.testing.assert_allclose(poses[i, arm, link + 1, :3, 3], pos, atol=1e-6)
    gt.close()


# --------------------------------------------------------------------------- certification

def _through_obstacle(scene, gt, rng):
    """Free a, b whose straight segment passes through a colliding state c: from a colliding c,
    walk both ways along a random direction to the first free states."""
    steps = np.linspace(0.02, 1.0, 50)
    for _ in range(200):
        c = uniform_samples(scene, 1, int(rng.integers(1 << 30)))[0]
        if not gt.check(c):
            continue
        v = rng.normal(size=scene.dof)
        v /= np.linalg.norm(v)
        ends = []
        for sign in (-1.0, 1.0):
            q = c + sign * steps[:, None] * v
            ok = np.all((q >= scene.lower) & (q <= scene.upper), axis=1) & ~gt.check(q)
            if ok.any():
                ends.append(q[int(np.argmax(ok))])
        if len(ends) == 2:
            return ends[0], ends[1], c
    raise AssertionError("no segment through an obstacle found")


def test_segment_through_obstacle_between_free_samples_is_caught(demo_scene, gt):
    a, b, c = _through_obstacle(demo_scene, gt, np.random.default_rng(2))
    # a discrete check that only sees the two free ends calls it valid ...
    assert verify_path(np.stack([a, b]), gt, resolution=1.01 * float(np.linalg.norm(b - a))).valid
    # ... the exact one finds the collision between them
    cert = certify_path(np.stack([a, b]), gt)
    assert cert.verdict == "colliding" and not cert.valid
    assert cert.colliding_segments == [0]
    assert gt.check(np.array(cert.first_colliding_configuration))
    assert cert.collisions[0].distance < 0  # how deep, measured
    assert cert.as_dict()["verdict"] == "colliding"
    import json

    json.loads(json.dumps(cert.as_dict()), parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))


def test_certified_paths_stay_free_under_a_fine_check(demo_scene, gt):
    res = planning_resolution(demo_scene, 0.005)
    rng = np.random.default_rng(4)
    certified = 0
    for seed in range(4):
        start, goal = random_query(demo_scene, rng, gt)
        r = plan(demo_scene, gt, start, goal, time=5.0, seed=seed, stop_on_first=True)
        assert r.exact
        cert = certify_path(r.waypoints, gt)
        assert cert.verdict in ("certified", "uncertifiable", "colliding")
        assert cert.states_checked > 0 and cert.seconds > 0
        if cert.valid:
            certified += 1
            assert verify_path(r.waypoints, gt, res / 64).valid
            assert not cert.waypoint_collides.any() and cert.min_clearance >= 0
    assert certified >= 1


def test_grazes_are_reported_where_and_how_close(demo_scene, gt):
    """With a tolerance wider than the path's clearance, the path is not certifiable, and the
    report says where (a configuration on the path) and how close (below the tolerance)."""
    rng = np.random.default_rng(6)
    start, goal = random_query(demo_scene, rng, gt)
    r = plan(demo_scene, gt, start, goal, time=5.0, seed=0, stop_on_first=True)
    cert = certify_path(r.waypoints, gt, tolerance=0.5)
    assert cert.verdict == "uncertifiable", cert.verdict
    assert cert.uncertifiable_segments and cert.grazes
    for g in cert.grazes:
        assert 0 <= g.distance < 0.5 and g.pair is not None
        k = g.segment
        expect = r.waypoints[k] + g.t * (r.waypoints[k + 1] - r.waypoints[k])
        np.testing.assert_allclose(g.configuration, expect, atol=1e-9)
    assert cert.colliding_segments == cert.uncertifiable_segments  # what repair replans


def test_a_waypoint_alone(demo_scene, gt):
    q = uniform_samples(demo_scene, 40, 9)
    hit = gt.check(q)
    free, bad = q[~hit][0], q[hit][0]
    assert certify_path(free[None], gt).verdict == "certified"
    assert certify_path(bad[None], gt).verdict == "colliding"


@pytest.mark.parametrize("tol", [0.0, -1e-3, math.nan, math.inf, True])
def test_bad_tolerance(gt, tol):
    with pytest.raises(PlanningError, match="tolerance: expected a finite distance > 0 metres"):
        ExactCertifier(gt, tolerance=tol)


def test_bad_waypoints(demo_scene, gt):
    w = uniform_samples(demo_scene, 3, 1)
    w[1, 2] = np.nan
    with pytest.raises(ConfigurationError, match="waypoints: contains NaN"):
        certify_path(w, gt)
    with pytest.raises(ConfigurationError, match=r"waypoints: expected shape \(N, 14\)"):
        certify_path(np.zeros((3, 21)), gt)  # a path of a 21-DoF scene
    with pytest.raises(PlanningError, match="ground-truth checker"):
        ExactCertifier(object())  # type: ignore[arg-type]


# --------------------------------------------------------------------------- the CLI

def test_cli_plan_verify_exact_writes_the_verdict(tmp_path, capsys):
    import json

    from dcplan.cli import main

    out = tmp_path / "p.json"
    assert main(["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
                 "--first", "--seed", "3", "--verify", "exact", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    v = json.loads(out.read_text())["verification"]
    assert v["initial"]["method"] == "exact" and v["resolution_rad"] is None
    assert v["initial"]["verdict"] in ("certified", "colliding", "uncertifiable")
    assert v["valid"] == (v["initial"]["verdict"] == "certified")
    assert "ground truth, exact" in text


PLAN = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random"]


@pytest.mark.parametrize("case", [
    ("tolerance-zero", [*PLAN, "--verify", "exact", "--tolerance", "0"], ["--tolerance", "> 0 metres"]),
    ("tolerance-nan", [*PLAN, "--verify", "exact", "--tolerance", "nan"], ["--tolerance", "> 0 metres"]),
    ("tolerance-negative", [*PLAN, "--verify", "exact", "--tolerance=-1e-3"], ["--tolerance", "> 0 metres"]),
    ("tolerance-without-exact", [*PLAN, "--verify", "--tolerance", "0.01"], ["--tolerance", "--verify exact"]),
    ("resolution-with-exact", [*PLAN, "--verify", "exact", "--verify-resolution", "0.01"],
     ["--verify-resolution", "exact"]),
    ("verify-unknown", [*PLAN, "--verify", "exactly"], ["--verify", "exact"]),
], ids=lambda c: c[0])
def test_cli_bad_verify_input(tmp_path, case):
    from badinput import Case, refused

    name, argv, words = case
    refused(Case(name, [*argv, "-o", "{tmp}/p.json"], words, outputs=["{tmp}/p.json"]), tmp_path)


def test_viewer_marks_the_places_not_certifiable(demo_scene, gt, tmp_path):
    from dcplan.viz import draw, html

    rng = np.random.default_rng(6)
    start, goal = random_query(demo_scene, rng, gt)
    r = plan(demo_scene, gt, start, goal, time=5.0, seed=0, stop_on_first=True)
    cert = certify_path(r.waypoints, gt, tolerance=0.5)
    marks = [(s.configuration, s.pair[0]) for s in cert.grazes]
    assert marks
    plain = draw(demo_scene, r.waypoints, collisions=False)
    marked = draw(demo_scene, r.waypoints, collisions=False, grazes=marks)
    assert plain.grazes == 0 and marked.grazes == marked.info()["grazes"] == len(marks)
    assert len(marked.commands) == len(plain.commands) + 2 * len(marks)  # a sphere and its pose each
    assert f"{len(marks)} places not certifiable" in html(marked)
    assert "not certifiable" not in html(plain)
