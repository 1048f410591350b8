"""Planning with a learned checker (a small DeepCollide on the demo scene): the batched validator
calls the model once per edge, ``--repair`` returns a ground-truth-valid path, and a harvested file
trains a model.

Repair makes any path valid, so validity says nothing about the learned checker: every repaired-path
test also plans the same query with a negative control (the same model with a threshold no score
reaches: "free" everywhere) and asserts that the learned raw path collides in a clearly smaller share
of its states and costs repair clearly fewer ground-truth checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.dataset import Dataset, concatenate
from dcplan.models import DeepCollide, load_model
from dcplan.planning import JointSpace, harvest, install, plan, random_query, repair, verify_path
from independent_recheck import recheck

SMALL = {"L": 4, "width": 32, "epochs": 15, "patience": 0, "threads": 1, "seed": 0}


class CountingChecker:
    """Wraps a checker and counts its batched calls (to see one call per edge)."""

    def __init__(self, inner):
        self.inner, self.calls = inner, 0

    def check(self, q):
        self.calls += 1
        return self.inner.check(q)



@pytest.fixture(scope="module")
def model_file(demo_scene, tmp_path_factory):
    from dcplan.dataset import sample_uniform

    ds = sample_uniform(demo_scene, 3000, seed=11, workers=1)
    model = DeepCollide(demo_scene, **SMALL).fit(ds)
    path = tmp_path_factory.mktemp("models") / "demo-dc.safetensors"
    model.save(path)
    return path


@pytest.fixture(scope="module")
def model(demo_scene, model_file):
    return load_model(model_file, demo_scene)


#: A threshold no score reaches: the trained model then says "free" everywhere (the negative control).
USELESS_THRESHOLD = 1e6


@pytest.fixture(scope="module")
def useless(demo_scene, model_file):
    """The negative control: the same trained model with a threshold that makes it call every state free."""
    m = load_model(model_file, demo_scene)
    m.threshold = USELESS_THRESHOLD
    return m


def raw_collision_share(waypoints, gt, resolution: float) -> float:
    """Share of a path's dense verification states (spacing ``resolution`` rad) that collide under ground truth."""
    from dcplan.planning.verify import densify

    return float(np.mean(gt.check(densify(waypoints, resolution)[0])))


def assert_beats_control(share: float, control_share: float, gt_checks: int, control_checks: int) -> None:
    """What the learned checker contributes before ground-truth repair: its raw path collides in under 3/4 of
    the share of states the useless checker's does, and repair spends under 3/4 of the ground-truth checks.
    (Measured on the demo scene: shares 0-0.16 against the control's 0.29-0.70, checks 0.04-0.55 of its.)"""
    assert control_share > 0.1, f"the control's raw path should collide; share {control_share:.3f}"
    assert share < 0.75 * control_share, f"raw colliding share {share:.3f} vs the control's {control_share:.3f}"
    assert gt_checks < 0.75 * control_checks, f"repair ground-truth checks {gt_checks} vs the control's {control_checks}"


def test_one_model_call_per_edge(demo_scene, model):
    counting = CountingChecker(model)
    js = JointSpace(demo_scene)
    inst = install(js, counting, stages=())
    assert not inst.motion.sequential
    rng = np.random.default_rng(0)
    for _ in range(10):
        a, b = rng.uniform(demo_scene.lower, demo_scene.upper, (2, demo_scene.dof))
        js.si.checkMotion(js.state(a), js.state(b))
    assert counting.calls == 10 and inst.counts.motions == 10
    assert inst.counts.motion_states > 10 * 20  # long random edges: many states each


def test_doubling_schedule_calls_log2_times_and_stops_early(demo_scene, model):
    counting = CountingChecker(model)
    js = JointSpace(demo_scene)
    inst = install(js, counting, stages="doubling")  # batches of 1, 2, 4, ...
    assert inst.motion.stages == "doubling"
    rng = np.random.default_rng(0)
    for _ in range(10):
        a, b = rng.uniform(demo_scene.lower, demo_scene.upper, (2, demo_scene.dof))
        n = len(inst.motion.edge_states(js.state(a), js.state(b)))
        before = counting.calls
        valid = js.si.checkMotion(js.state(a), js.state(b))
        calls = counting.calls - before
        assert 1 <= calls <= int(np.ceil(np.log2(n + 1)))
        assert valid == (calls == int(np.ceil(np.log2(n + 1))) and not model.check(inst.motion.edge_states(js.state(a), js.state(b))).any())
    assert inst.counts.invalid_motions >= 5 and inst.counts.motion_states < 10 * 20


def test_batched_validator_agrees_with_discrete_for_a_model(demo_scene, model):
    from dcplan.planning import CheckCounts, CheckerValidity

    batched, discrete, doubling = JointSpace(demo_scene), JointSpace(demo_scene), JointSpace(demo_scene)
    default = JointSpace(demo_scene)
    install(batched, model, stages=())
    install(doubling, model, stages="doubling")
    counting = CountingChecker(model)
    inst = install(default, counting)  # 8 single states, then the rest (CountingChecker: all via check())
    assert inst.motion.schedule == "8 single states then the rest"
    discrete.si.setStateValidityChecker(discrete.keep(CheckerValidity(discrete, model, CheckCounts())))
    discrete.si.setup()
    rng = np.random.default_rng(4)
    answers = []
    for _ in range(40):
        a = rng.uniform(demo_scene.lower, demo_scene.upper)
        e = np.clip(a + rng.normal(0.0, 0.3, demo_scene.dof), demo_scene.lower, demo_scene.upper)
        r = batched.si.checkMotion(batched.state(a), batched.state(e))
        assert r == discrete.si.checkMotion(discrete.state(a), discrete.state(e))
        assert r == doubling.si.checkMotion(doubling.state(a), doubling.state(e))
        before = counting.calls
        assert r == default.si.checkMotion(default.state(a), default.state(e))
        n = len(inst.motion.edge_states(default.state(a), default.state(e)))
        calls = counting.calls - before
        expected = min(n, 8) + (n > 8)
        assert (calls == expected) if r else (1 <= calls <= expected), (r, n, calls)
        answers.append(r)
    assert 0 < sum(answers) < 40


def _plan_and_repair(scene, checker, gt, start, goal, **kw):
    """(raw colliding share, repaired waypoints, repair report, plan result) of one learned query."""
    r = plan(scene, checker, start, goal, ground_truth=gt, **kw)
    assert r.exact
    res = r.resolution / 4
    share = raw_collision_share(r.waypoints, gt, res)
    w, report = repair(scene, r.waypoints, gt, res, time=5.0, seed=kw.get("seed", 0))
    assert report.valid and verify_path(w, gt, res).valid
    fine = recheck(w, gt, res)  # independent, 4x finer: what it finds is narrower than res
    assert fine.consistent, fine
    np.testing.assert_array_equal(w[0], start)
    np.testing.assert_array_equal(w[-1], goal)
    assert np.all(w >= scene.lower) and np.all(w <= scene.upper)
    return share, w, report, r


def test_learned_plan_repaired_is_ground_truth_valid(demo_scene, gt, model, useless):
    start, goal = random_query(demo_scene, np.random.default_rng(3), gt, model)
    share, _, report, r = _plan_and_repair(demo_scene, model, gt, start, goal, time=10.0, seed=0)
    assert r.checker == "deepcollide"
    # negative control: the same query planned with a checker that calls everything free; repair
    # makes its path valid too, so validity alone says nothing about the learned checker
    c_share, _, c_report, _ = _plan_and_repair(demo_scene, useless, gt, start, goal, time=10.0, seed=0)
    assert_beats_control(share, c_share, report.ground_truth_checks, c_report.ground_truth_checks)


def test_cli_learned_repair_and_harvest_trains(demo_scene, gt, model_file, tmp_path, capsys):
    out, harvested = tmp_path / "p.json", tmp_path / "h.npz"
    code = main(["plan", "--scene", "demo", "--checker", str(model_file), "--start", "random", "--goal", "random",
                 "--seed", "5", "--time", "10", "--repair", "--harvest", str(harvested), "--workers", "1",
                 "-o", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    data = json.loads(out.read_text())
    assert data["checker"].startswith("deepcollide") and data["exact"] and data["motion_check"] == "8 single states then the rest"
    v = data["verification"]
    assert v["valid"] and v["ground_truth_checks"] >= v["initial"]["states_checked"]
    w = np.array(data["waypoints"])
    assert verify_path(w, gt, v["resolution_rad"]).valid and recheck(w, gt, v["resolution_rad"]).consistent
    np.testing.assert_array_equal(w[0], data["start"])
    np.testing.assert_array_equal(w[-1], data["goal"])
    # negative control: the same query with --threshold set so high that the model calls everything free
    ctl = tmp_path / "control.json"
    ends = [",".join(map(repr, data[k])) for k in ("start", "goal")]
    assert main(["plan", "--scene", "demo", "--checker", str(model_file), "--threshold", str(USELESS_THRESHOLD),
                 f"--start={ends[0]}", f"--goal={ends[1]}", "--seed", "5", "--time", "10", "--repair",
                 "-o", str(ctl)]) == 0
    c = json.loads(ctl.read_text())
    assert c["checker"] == data["checker"] and c["start"] == data["start"] and c["goal"] == data["goal"]
    cv = c["verification"]
    share, c_share = (len(x["initial"]["colliding_segments"]) / x["initial"]["segments"] for x in (v, cv))
    assert_beats_control(share, c_share, v["ground_truth_checks"], cv["ground_truth_checks"])
    ds = Dataset.load(harvested, demo_scene)
    assert ds.source == "harvest" and len(ds) > 50
    np.testing.assert_array_equal(ds.collides, gt.check(ds.q))  # labelled by ground truth
    # a harvested file (mixed with uniform samples or alone) trains a model
    from dcplan.dataset import sample_uniform

    from dcplan.metrics import confusion
    from dcplan.models import FastronFK

    uniform_only = sample_uniform(demo_scene, 300, seed=2, workers=1)
    mixed = concatenate([uniform_only, ds])
    m = DeepCollide(demo_scene, **{**SMALL, "epochs": 3}).fit(mixed)
    assert m.fitted and m.training_summary_["n_fit"] + m.training_summary_["n_validation"] == len(mixed)
    # what the harvest teaches: the collisions the planner met. Fastron FK (deterministic, fitted until
    # every training margin is positive) learns them from the mixture; the control, the same fit on the
    # uniform samples alone, calls them free (measured: TPR 1.0 against 0.01). (A 3-epoch DeepCollide's
    # best validation epoch is sometimes the all-free one on this 4 %-colliding mixture, so it is not used.)
    f, control = FastronFK(demo_scene, beta=1.0).fit(mixed), FastronFK(demo_scene, beta=1.0).fit(uniform_only)
    tpr, control_tpr = (confusion(x.collides(ds.q), ds.collides).tpr for x in (f, control))
    assert ds.collides.sum() >= 10 and tpr >= control_tpr + 0.5, (tpr, control_tpr)
    assert DeepCollide(demo_scene, **{**SMALL, "epochs": 2}).fit(ds).fitted
    uniform = tmp_path / "u.npz"
    sample_uniform(demo_scene, 300, seed=2, workers=1).save(uniform)
    trained = tmp_path / "mixed.safetensors"
    assert main(["train", "--data", str(uniform), str(harvested), "--model", "deepcollide", "--set", "epochs=2",
                 "--set", "width=16", "--set", "L=2", "--quiet", "-o", str(trained)]) == 0
    assert f"({300 + len(ds)} samples)" in capsys.readouterr().out
    assert load_model(trained, demo_scene).fitted


def test_harvest_with_learned_checker_labels_afterwards(demo_scene, gt, model, tmp_path):
    start, goal = random_query(demo_scene, np.random.default_rng(8), gt, model)
    r = plan(demo_scene, model, start, goal, time=5.0, seed=1, record=True)
    h = harvest(demo_scene, r.recorder, tmp_path / "h.npz", exact=False, workers=1)
    assert h.labelled_by_ground_truth == h.distinct > 0


@pytest.fixture(scope="module")
def fastron(demo_scene):
    from dcplan.dataset import sample_uniform
    from dcplan.models import FastronFK

    ds = sample_uniform(demo_scene, 3000, seed=11, workers=1)
    return FastronFK(demo_scene, gamma=1.0, beta=1.0).fit(ds)


PRESETS = ["RRTConnect", "RRT", "PRM", "PRMstar", "RRTstar", "BITstar", "KPIECE1"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["deepcollide", "fastron"])
@pytest.mark.parametrize("preset", PRESETS)
def test_each_learned_checker_and_preset_repaired(demo_scene, gt, model, fastron, useless, kind, preset):
    checker = model if kind == "deepcollide" else fastron
    start, goal = random_query(demo_scene, np.random.default_rng(1), gt, checker)
    kw = {"preset": preset, "time": 10.0, "seed": 1, "stop_on_first": True}
    share, _, report, r = _plan_and_repair(demo_scene, checker, gt, start, goal, **kw)
    assert r.checker == kind
    c_share, _, c_report, _ = _plan_and_repair(demo_scene, useless, gt, start, goal, **kw)  # negative control
    assert_beats_control(share, c_share, report.ground_truth_checks, c_report.ground_truth_checks)


def test_cli_motion_batches_option(model_file, tmp_path, capsys):
    out = tmp_path / "one.json"
    code = main(["plan", "--scene", "demo", "--checker", str(model_file), "--start", "random", "--goal", "random",
                 "--seed", "5", "--time", "10", "--motion-batches", "one", "-o", str(out)])
    assert code == 0, capsys.readouterr().out
    assert json.loads(out.read_text())["motion_check"] == "one call"
    with pytest.raises(SystemExit):
        main(["plan", "--scene", "demo", "--checker", str(model_file), "--start", "random", "--goal", "random",
              "--motion-batches", "0,2", "-o", str(out)])
    assert "--motion-batches: expected 'doubling', 'one' or comma-separated batch sizes >= 1" in capsys.readouterr().err
