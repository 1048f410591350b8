"""Planning in OMPL with ground truth: presets, plan(), the batched motion validator, verification,
repair, harvesting and the ``dcplan plan`` command (the demo scene, short time limits)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.dataset import Dataset, sample_uniform
from dcplan.errors import ConfigurationError, DatasetError, PlanningError
from dcplan.planning import (
    PLANNERS,
    CheckCounts,
    CheckerValidity,
    JointSpace,
    available_presets,
    harvest,
    install,
    load_preset,
    plan,
    random_free_configuration,
    random_query,
    repair,
    straight_line_collides,
    verify_path,
)
from dcplan.planning.presets import preset_from_dict
from dcplan.scene import load_scene

PRESETS = ["RRTConnect", "RRT", "PRM", "PRMstar", "RRTstar", "BITstar", "KPIECE1"]



@pytest.fixture(scope="module")
def query(demo_scene, gt):
    """Start and goal free under ground truth whose straight line collides."""
    return random_query(demo_scene, np.random.default_rng(1), gt)


def assert_valid_path(scene, gt, result, start, goal):
    w = result.waypoints
    assert result.found and result.exact
    assert w.ndim == 2 and w.shape[1] == scene.dof and len(w) >= 2
    np.testing.assert_array_equal(w[0], start)
    np.testing.assert_array_equal(w[-1], goal)
    assert np.all(w >= scene.lower) and np.all(w <= scene.upper)
    v = verify_path(w, gt, result.resolution / 4)
    assert v.valid, f"collides under ground truth from segment {v.first_colliding_segment}"
    assert v.states_checked >= len(w)


# --------------------------------------------------------------------------- presets


def test_shipped_presets():
    presets = available_presets()
    assert set(PRESETS) <= set(presets)
    assert load_preset().name == "RRTConnect"
    for name in PRESETS:
        p = presets[name]
        assert p.planner in PLANNERS and 0 < p.segment_fraction <= 0.05
        assert set(p.parameters) <= set(PLANNERS[p.planner])
    assert presets["RRTstar"].parameters["delay_collision_checking"] is True
    assert presets["PRM"].parameters["max_nearest_neighbors"] == 10


def test_preset_applies_typed_setters(demo_scene):
    js = JointSpace(demo_scene)
    p = preset_from_dict("X", {"type": "geometric::RRT", "range": 1.25, "goal_bias": 0.2})
    planner = p.make(js.si)
    assert planner.getRange() == 1.25 and planner.getGoalBias() == 0.2
    k = preset_from_dict("K", {"type": "geometric::KPIECE", "border_fraction": 0.7})  # MoveIt's name
    assert k.planner == "KPIECE1" and k.make(js.si).getBorderFraction() == 0.7


def test_preset_errors(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("planner_configs:\n  Fast:\n    type: geometric::RRTConnect\n    rnage: 0.5\n")
    with pytest.raises(PlanningError, match=r"mine.yaml: planner_configs.Fast.rnage: unknown parameter for geometric::RRTConnect; known: range"):
        load_preset(f)
    f.write_text("planner_configs:\n  Lazy:\n    type: geometric::LazyPRM\n")
    with pytest.raises(PlanningError, match=r"planner_configs.Lazy.type: 'geometric::LazyPRM' is a MoveIt planner type that this OMPL wheel does not provide"):
        load_preset(f)
    f.write_text("planner_configs:\n  E:\n    type: geometric::EST\n")
    with pytest.raises(PlanningError, match="EST' is a MoveIt planner type that this OMPL wheel does not provide"):
        load_preset(f)
    f.write_text("planner_configs:\n  Z:\n    type: geometric::Zzz\n")
    with pytest.raises(PlanningError, match=r"mine.yaml: planner_configs.Z.type: unknown planner type 'geometric::Zzz'"):
        load_preset(f)
    f.write_text("planner_configs:\n  P:\n    type: geometric::PRM\n    max_nearest_neighbors: 2.5\n")
    with pytest.raises(PlanningError, match=r"planner_configs.P.max_nearest_neighbors: expected an integer"):
        load_preset(f)
    f.write_text("planner_configs:\n  P:\n    type: geometric::PRM\n    longest_valid_segment_fraction: 0\n")
    with pytest.raises(PlanningError, match=r"P.longest_valid_segment_fraction: expected a number in \[0.0001, 1\)"):
        load_preset(f)
    with pytest.raises(PlanningError, match="unknown preset 'Nope'; shipped presets: .*RRTConnect"):
        load_preset("Nope")


# --------------------------------------------------------------------------- motion validator


def test_motion_validator_matches_discrete(demo_scene, gt):
    """Same answer as OMPL's DiscreteMotionValidator at the same resolution, on random edges."""
    batched, sequential, discrete = JointSpace(demo_scene), JointSpace(demo_scene), JointSpace(demo_scene)
    staged, doubling = JointSpace(demo_scene), JointSpace(demo_scene)
    b = install(batched, gt, sequential=False, stages=())
    s = install(sequential, gt, sequential=True)
    st = install(staged, gt, sequential=False, stages=(1, 4))
    d = install(doubling, gt, sequential=False, stages="doubling")
    counts = CheckCounts()
    discrete.si.setStateValidityChecker(discrete.keep(CheckerValidity(discrete, gt, counts)))
    discrete.si.setup()  # default motion validator: OMPL's discrete one
    rng = np.random.default_rng(5)
    answers = []
    for _ in range(40):
        a = random_free_configuration(demo_scene, rng, gt)
        e = np.clip(a + rng.normal(0.0, 0.4, demo_scene.dof), demo_scene.lower, demo_scene.upper)
        r = [js.si.checkMotion(js.state(a), js.state(e)) for js in (batched, sequential, discrete, staged, doubling)]
        assert r[0] == r[1] == r[2] == r[3] == r[4]
        answers.append(r[2])
    assert 5 <= sum(answers) <= 35  # both kinds of edge were tried
    # the sequential walk visits exactly the states the discrete validator visits
    assert s.counts.motion_states == counts.states
    assert b.counts.motion_states >= counts.states and b.counts.motions == 40
    assert b.counts.invalid_motions == st.counts.invalid_motions == 40 - sum(answers)
    # staged batches stop early on invalid edges: between the sequential walk and the full batches
    assert s.counts.motion_states <= st.counts.motion_states < b.counts.motion_states
    assert s.counts.motion_states <= d.counts.motion_states <= st.counts.motion_states


def test_stage_sizes():
    from dcplan.planning.checkers import stage_sizes, validate_stages

    assert stage_sizes("doubling", 1) == (1,)
    assert stage_sizes("doubling", 12) == (1, 2, 4, 5)
    assert stage_sizes("doubling", 15) == (1, 2, 4, 8)
    assert stage_sizes((1, 4), 12) == (1, 4, 12)
    from dcplan.planning.checkers import staged_rows

    rows = staged_rows((1,) * 8, 5)  # more leading stages than states: no empty batches
    assert [len(r) for r in rows] == [1] * 5
    assert sorted(np.concatenate(rows).tolist()) == [0, 1, 2, 3, 4]
    assert [len(r) for r in staged_rows((1, 4), 12)] == [1, 4, 7]
    with pytest.raises(ValueError, match="stages: expected 'doubling' or a tuple"):
        validate_stages("halving")
    with pytest.raises(ValueError, match="expected sizes >= 1"):
        validate_stages((0,))


# --------------------------------------------------------------------------- plan()


@pytest.mark.parametrize("preset", PRESETS)
def test_plan_each_preset(demo_scene, gt, query, preset):
    start, goal = query
    assert straight_line_collides(demo_scene, gt, start, goal, JointSpace(demo_scene).resolution)
    r = plan(demo_scene, gt, start, goal, preset=preset, time=10.0, seed=1, stop_on_first=True)
    assert_valid_path(demo_scene, gt, r, start, goal)
    assert r.preset.name == preset and r.checker == "groundtruth"
    assert r.counts.motions > 0 and r.counts.motion_states >= r.counts.motions
    out = r.to_json()
    assert out["scene"] == "demo" and out["fingerprint"] == demo_scene.fingerprint
    assert len(out["waypoints"]) == len(r.waypoints)


def test_plan_rejects_bad_inputs(demo_scene, gt, query):
    start, goal = query
    with pytest.raises(ConfigurationError, match=r"start: expected 14 joint values \(radians\) for scene 'demo' \(2 arms x 7 joints\), got 13"):
        plan(demo_scene, gt, start[:13], goal)
    far = goal.copy()
    far[3] = 2.5
    with pytest.raises(ConfigurationError, match=r"goal\[0\]\[3\] = 2.5 rad is outside the joint limits \[-2.0944, 2.0944\]"):
        plan(demo_scene, gt, start, far)
    rng = np.random.default_rng(0)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, (200, demo_scene.dof))
    hit = q[gt.check(q)][0]
    with pytest.raises(PlanningError, match=r"start configuration is in collision according to the checker \(groundtruth\)"):
        plan(demo_scene, gt, hit, goal)
    with pytest.raises(PlanningError, match=r"goal configuration is in collision according to the checker"):
        plan(demo_scene, gt, start, hit)
    with pytest.raises(PlanningError, match="unknown preset"):
        plan(demo_scene, gt, start, goal, preset="LazyRRT")


# --------------------------------------------------------------------------- verify, repair


def test_verify_finds_first_colliding_segment(demo_scene, gt, query):
    start, goal = query
    mid = random_free_configuration(demo_scene, np.random.default_rng(9), gt)
    path = np.stack([start, start, goal])  # segment 0 has zero length, segment 1 collides
    v = verify_path(path, gt, 0.05)
    assert not v.valid and v.first_colliding_segment == 1 and v.colliding_segments == [1]
    assert gt.check(np.array(v.first_colliding_configuration))
    expected = 1 + 1 + int(np.ceil(np.linalg.norm(goal - start) / 0.05))
    assert v.states_checked == expected
    assert verify_path(np.stack([mid]), gt, 0.05).valid
    assert v.as_dict()["resolution_rad"] == 0.05


def test_repair_makes_a_colliding_path_valid(demo_scene, gt, query):
    start, goal = query
    res = JointSpace(demo_scene).resolution / 4
    w, report = repair(demo_scene, np.stack([start, goal]), gt, res, time=5.0, seed=2)
    assert report.attempted and report.valid and report.ground_truth_checks > 0
    np.testing.assert_array_equal(w[0], start)
    np.testing.assert_array_equal(w[-1], goal)
    assert verify_path(w, gt, res).valid
    # an already valid path is returned unchanged
    w2, r2 = repair(demo_scene, w, gt, res)
    assert not r2.attempted and r2.valid and np.array_equal(w2, w)


# --------------------------------------------------------------------------- harvest


def test_harvest_saves_and_appends(demo_scene, gt, query, tmp_path):
    start, goal = query
    r = plan(demo_scene, gt, start, goal, time=5.0, seed=3, record=True, stop_on_first=True)
    assert r.recorder is not None
    assert r.recorder.n == r.counts.states + r.counts.motion_states
    f = tmp_path / "h.npz"
    h = harvest(demo_scene, r.recorder, f, exact=True)
    ds = Dataset.load(f, demo_scene)
    assert ds.source == "harvest" and len(ds) == h.distinct == h.total > 10
    assert h.labelled_by_ground_truth == 0  # ground-truth answers are the labels
    np.testing.assert_array_equal(ds.collides, gt.check(ds.q))
    assert ds.collides.any() and not ds.collides.all()
    h2 = harvest(demo_scene, r.recorder, f, exact=True)
    assert h2.appended_to == len(ds) and len(Dataset.load(f, demo_scene)) == 2 * len(ds)
    other = tmp_path / "other.npz"
    sample_uniform(load_scene("paper/dof-1arms-0"), 20, workers=1).save(other)
    with pytest.raises(DatasetError, match="other.npz: labelled for scene fingerprint"):
        harvest(demo_scene, r.recorder, other, exact=True)


# --------------------------------------------------------------------------- CLI


def test_cli_plan_writes_path_file(tmp_path, capsys, demo_scene):
    out = tmp_path / "p.json"
    harvest_file = tmp_path / "h.npz"
    code = main(["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
                 "--seed", "4", "--time", "5", "--verify", "--harvest", str(harvest_file), "-o", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["scene"] == "demo" and data["fingerprint"] == demo_scene.fingerprint
    assert data["checker"] == "groundtruth" and data["preset"]["name"] == "RRTConnect"
    assert data["found"] and data["exact"] and data["planning_seconds"] > 0
    assert data["checker_counts"]["motions"] > 0 and data["motion_check"] == "sequential"
    v = data["verification"]
    assert v["valid"] and v["resolution_rad"] == pytest.approx(data["resolution_rad"] / 4)
    assert f"ground truth at {v['resolution_rad']:.4f} rad" in printed
    w = np.array(data["waypoints"])
    np.testing.assert_array_equal(w[0], data["start"])
    np.testing.assert_array_equal(w[-1], data["goal"])
    assert len(Dataset.load(harvest_file, demo_scene)) > 0
    q = ",".join(["0.1"] * 14)
    again = tmp_path / "q.json"
    code = main(["plan", "--scene", "demo", "--checker", "groundtruth", "--start", q, "--goal", "random",
                 "--time", "2", "-o", str(again)])
    written = json.loads(again.read_text())
    assert written["start"] == [0.1] * 14
    assert code == (0 if written["exact"] else 1)  # the exit status says whether a path reached the goal


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--start", "0.1,0.2", "--goal", "random"], "dcplan: error: start: expected 14 joint values"),
        (["--start", "random", "--goal", "a,b"], "dcplan: error: --goal: expected 'random' or comma-separated"),
        (["--start", "random", "--goal", "random", "--preset", "Nope"], "dcplan: error: unknown preset 'Nope'"),
        (["--start", "random", "--goal", "random", "--checker", "missing.safetensors"],
         "dcplan: error: --checker: 'missing.safetensors' is neither 'groundtruth', 'deepcollide', 'deepcollide-fast', 'deepcollide-plus', 'deepcollide-fast-plus', 'fastron' nor an existing model file"),
    ],
)
def test_cli_plan_errors(tmp_path, extra, message):
    args = ["plan", "--scene", "demo", "--checker", "groundtruth", *extra, "-o", str(tmp_path / "p.json")]
    r = subprocess.run([sys.executable, "-m", "dcplan.cli", *args], capture_output=True, text=True, check=False)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith(message), r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "p.json").exists()
