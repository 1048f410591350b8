"""Certified planning (dcplan.planning.certify, dcplan.planning.roadmap) on the demo scene.

Every strategy returns only paths an independent ground-truth check accepts at the verification
resolution; the learned roadmap must do its work with the model (few ground-truth checks, paths
from the learned pipeline, not from the ground-truth fallback), and the same assertions fail for a
useless prior that calls everything free (the negative control), so they cannot pass on fallback
or repair alone.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.errors import PlanningError
from dcplan.groundtruth import GroundTruth
from dcplan.models import DeepCollide
from dcplan.planning import random_query, set_ompl_log_level, verify_path
from dcplan.planning.certify import STRATEGIES, Certifier
from dcplan.planning.plan import random_free_configuration
from dcplan.planning.checkers import first_collision
from dcplan.planning.corrections import Corrections
from dcplan.planning.roadmap import COLLIDES, FREE, CorrectedChecker, LazyRoadmap, _within_one, within
from dcplan.planning.space import edge_states
from dcplan.scene import load_scene

set_ompl_log_level("error")
MODEL = {"L": 6, "width": 64, "epochs": 20, "patience": 0, "threads": 1, "seed": 0}


class AlwaysFree:
    """A useless learned checker: everything is free."""

    kind = "always-free"
    answer = False

    def check(self, q):
        return np.full(len(np.atleast_2d(q)), self.answer, dtype=bool)

    def collides_one(self, q):
        return self.answer


@pytest.fixture(scope="module")
def model(demo_scene):
    from dcplan.dataset import sample_uniform

    ds = sample_uniform(demo_scene, 8000, seed=21, workers=1)
    return DeepCollide(demo_scene, **MODEL).fit(ds)


@pytest.fixture(scope="module")
def queries(demo_scene, gt):
    rng = np.random.default_rng(5)
    return [random_query(demo_scene, rng, gt) for _ in range(4)]


def _run(scene, gt, model, strategy, queries, time=4.0, memory=True, options=None):
    cert = Certifier(scene, gt, model, strategy=strategy, seed=1, roadmap_options=options)
    out = []
    for k, (s, g) in enumerate(queries):
        if not memory:
            cert = Certifier(scene, gt, model, strategy=strategy, seed=k, roadmap_options=options)
        out.append(cert.query(s, g, time=time, seed=k))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_each_strategy_returns_only_ground_truth_valid_paths(demo_scene, gt, model, queries, strategy):
    results = _run(demo_scene, gt, model if strategy in ("roadmap", "repair") else None, strategy, queries)
    fresh = GroundTruth(demo_scene)  # an independent checker object re-checks every returned path
    try:
        for r in results:
            assert r.found, f"{strategy}: no path ({r.as_dict()})"
            assert len(r.waypoints) >= 2
            assert verify_path(r.waypoints, fresh, r.resolution).valid
            assert "uncounted_ground_truth_checks" not in r.detail
            assert r.total_ground_truth_checks > 0
    finally:
        fresh.close()


@pytest.fixture(scope="module")
def cluttered():
    """paper/dof-2arms-0 (14 DoF, ~73 % of C-space in collision), a model on 10k samples, 5 queries."""
    from dcplan.dataset import sample_uniform
    from dcplan.scene import load_scene

    scene = load_scene("paper/dof-2arms-0")
    checker = GroundTruth(scene)
    model = DeepCollide(scene, **MODEL).fit(sample_uniform(scene, 10_000, seed=21, workers=1))
    rng = np.random.default_rng(6)
    queries = [random_query(scene, rng, checker) for _ in range(4)]
    yield scene, checker, model, queries
    checker.close()


class RandomPrior:
    """A useless learned checker: calls a state colliding with probability 1/2."""

    kind = "random"

    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)

    def check(self, q):
        return self.rng.random(len(np.atleast_2d(q))) < 0.5

    def collides_one(self, q):
        return bool(self.rng.random() < 0.5)


def _gt_rejections(results):
    return sum(r.detail["roadmap"]["edges_rejected_by_ground_truth"] for r in results)


def learned_did_the_work(results, reference) -> bool:
    """Every path came from the learned pipeline, and the prior kept ground truth from checking
    colliding candidates: ground truth rejected at most half as many proposed edges as with a prior
    that calls everything free (``reference``, the same queries)."""
    return all(r.found and r.source == "learned" for r in results) and \
        _gt_rejections(results) <= 0.5 * _gt_rejections(reference)


@pytest.mark.slow
def test_roadmap_does_the_work_and_useless_priors_do_not(cluttered):
    scene, gt, model, queries = cluttered
    # growth is not cut short, so what is compared is the loop's work, not the fallback policy
    opts = {"max_growths": 100}
    reference = _run(scene, gt, AlwaysFree(), "roadmap", queries, time=6.0, memory=False, options=opts)
    learned = _run(scene, gt, model, "roadmap", queries, time=6.0, memory=False, options=opts)
    assert learned_did_the_work(learned, reference), [r.as_dict() for r in learned]
    assert sum(r.detail["roadmap"]["edges_rejected_by_prior"] for r in learned) > 0
    # negative controls: the same assertion with priors that know nothing
    assert not learned_did_the_work(reference, reference)
    assert not learned_did_the_work(_run(scene, gt, RandomPrior(), "roadmap", queries, time=6.0, memory=False,
                                             options=opts), reference)


@pytest.mark.slow
def test_endpoint_the_model_calls_colliding_is_honoured(demo_scene, gt, model):
    rng = np.random.default_rng(3)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, (4000, demo_scene.dof))
    refused = q[model.check(q) & ~gt.check(q)]  # free by ground truth, colliding by the model
    assert len(refused) >= 2
    start, goal = refused[0], refused[1]
    with pytest.raises(PlanningError):  # plain learned planning refuses the endpoint ...
        from dcplan.planning import plan

        plan(demo_scene, model, start, goal, time=1.0)
    r = Certifier(demo_scene, gt, model, strategy="roadmap").query(start, goal, time=6.0)
    assert r.found and np.allclose(r.waypoints[0], start) and np.allclose(r.waypoints[-1], goal)
    assert verify_path(r.waypoints, gt, r.resolution).valid


def test_corrected_checker_routes_answers(demo_scene, gt, model):
    rng = np.random.default_rng(0)
    anchor = rng.uniform(demo_scene.lower, demo_scene.upper)
    hit = rng.uniform(demo_scene.lower, demo_scene.upper)
    corrections = Corrections(demo_scene.dof, 0.3)
    corrections.add(hit, np.zeros((0, demo_scene.dof), dtype=bool))  # no pair named: a ball over every joint
    c = CorrectedChecker(AlwaysFree(), gt, anchor[None], corrections, trust_radius=0.5)
    near_anchor = anchor + 0.01
    assert c.collides_one(near_anchor) == bool(gt.check(near_anchor[None])[0])
    assert c.ground_truth_checks == 1
    assert c.collides_one(hit + 0.01)  # near a known collision
    far = np.where(anchor > 0, anchor - 2.0, anchor + 2.0)
    assert not c.collides_one(far)  # elsewhere: the (always-free) model
    assert c.check(np.stack([near_anchor, hit, far])).tolist() == [bool(gt.check(near_anchor[None])[0]), True, False]


def test_corrections_generalise_along_the_joints_of_the_colliding_links():
    """A collision of one arm's link with an obstacle stays a collision whatever the other arms do."""
    scene = load_scene("paper/pareto-0")
    truth = GroundTruth(scene)
    rng = np.random.default_rng(3)
    q = rng.uniform(scene.lower, scene.upper, (400, scene.dof))
    masks = None
    for x in q[truth.check(q)]:
        m = truth.collision_masks(x)
        pairs = truth.colliding_pairs(x)
        if len(pairs) == 1 and next(iter(pairs))[1] is None and m.sum() <= 5:  # one link against an obstacle
            masks = m
            break
    assert masks is not None and masks.shape == (1, scene.dof)
    arm_joints = np.flatnonzero(masks[0])
    assert arm_joints.max() - arm_joints.min() < 7  # the joints of one arm, from its first joint on
    c = Corrections(scene.dof, 0.2)
    c.add(x, masks)
    others = np.repeat(x[None], 50, axis=0)
    free_joints = ~masks[0]
    others[:, free_joints] = rng.uniform(scene.lower[free_joints], scene.upper[free_joints], (50, free_joints.sum()))
    assert c.near(others).all() and all(c.near_one(o) for o in others)
    assert truth.check(others).all()  # ground truth agrees: the link is still inside the obstacle
    moved = x.copy()
    moved[arm_joints[0]] += 0.5  # the masked joints moved beyond the radius
    assert not c.near(moved[None])[0] and not c.near_one(moved)
    c.add(x, np.ones((2, scene.dof), dtype=bool))  # masks that contain a smaller one add nothing new
    assert len(c) == 2 and c.mask[1].all()
    assert not Corrections(scene.dof, 0.0).near(x[None])[0]  # radius 0: no corrections at all
    truth.close()


def test_first_collision_walks_coarse_to_fine(demo_scene, gt):
    rng = np.random.default_rng(1)
    a, b = (rng.uniform(demo_scene.lower, demo_scene.upper) for _ in range(2))
    q = edge_states(a, b, 0.05)
    labels = gt.check(q)
    row, checked = first_collision(lambda x: bool(gt.check(x[None])[0]), q)
    assert (row is None) == (not labels.any())
    if row is not None:
        assert labels[row] and checked <= len(q)
    else:
        assert checked == len(q)


@pytest.mark.slow
def test_memory_persists_and_is_bound_to_scene_model_and_resolution(demo_scene, gt, model, queries, tmp_path):
    cert = Certifier(demo_scene, gt, model, strategy="roadmap", seed=0)
    first = [cert.query(s, g, time=4.0) for s, g in queries[:3]]
    assert all(r.found for r in first)
    rm = cert.memory
    path = tmp_path / "memory.safetensors"
    rm.save(path, model.identity())
    back = LazyRoadmap.load(path, demo_scene, prior=model, model_id=model.identity(), resolution=rm.resolution)
    assert back.stats() == rm.stats()
    assert np.array_equal(back.e_gt, rm.e_gt) and np.array_equal(back.q, rm.q)
    # the same query again: every edge of the answer was proven before, so ground truth only checks endpoints
    again = Certifier(demo_scene, gt, model, strategy="roadmap", memory=back).query(*queries[0], time=4.0)
    assert again.found and again.ground_truth_checks["loop"] == 2 and again.rounds == 1
    assert (back.e_gt == FREE).sum() >= (rm.e_gt == FREE).sum()
    with pytest.raises(PlanningError, match="another learned prior"):
        LazyRoadmap.load(path, demo_scene, prior=model, model_id="0" * 16)
    with pytest.raises(PlanningError, match="scene"):
        from dcplan.scene import load_scene

        LazyRoadmap.load(path, load_scene("paper/pareto-0"), model_id=model.identity())
    with pytest.raises(PlanningError, match="rad"):
        LazyRoadmap.load(path, demo_scene, prior=model, model_id=model.identity(), resolution=rm.resolution * 2)
    bad = tmp_path / "corrupt.safetensors"
    bad.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(PlanningError, match="corrupt.safetensors"):
        LazyRoadmap.load(bad, demo_scene, model_id=model.identity())
    assert (rm.e_gt == COLLIDES).sum() + (rm.e_gt == FREE).sum() > 0
    _bad_fields_are_refused(path, tmp_path, demo_scene, model.identity())


def _bad_fields_are_refused(path, tmp_path, scene, model_id):
    """A memory file with a NaN, infinite, wrongly typed or huge field, or duplicated edges, is refused."""
    from safetensors import safe_open
    from safetensors.numpy import save

    with safe_open(str(path), framework="numpy") as fh:
        header = json.loads(fh.metadata()["dcplan"])
        arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118
    cases = [("settings", "resolution", float("nan"), "resolution"), ("settings", "hit_radius", float("inf"), "hit_radius"),
             ("settings", "neighbors", 10**9, "neighbors"), ("settings", "grow_time", "fast", "grow_time"),
             ("settings", "grow_escalation", 0.5, "grow_escalation"),
             (None, "queries", "many", "queries")]
    for section, key, value, message in cases:
        h = json.loads(json.dumps(header))
        (h[section] if section else h)[key] = value
        bad = tmp_path / f"bad-{key}.safetensors"
        bad.write_bytes(save(arrays, metadata={"dcplan": json.dumps(h)}))
        with pytest.raises(PlanningError, match=message):
            LazyRoadmap.load(bad, scene, model_id=model_id)
    dup = dict(arrays, ea=np.r_[arrays["ea"], arrays["ea"][:1]], eb=np.r_[arrays["eb"], arrays["eb"][:1]],
               e_prior=np.r_[arrays["e_prior"], arrays["e_prior"][:1]], e_gt=np.r_[arrays["e_gt"], arrays["e_gt"][:1]])
    bad = tmp_path / "bad-dup.safetensors"
    bad.write_bytes(save(dup, metadata={"dcplan": json.dumps(header)}))
    with pytest.raises(PlanningError, match="inconsistent"):
        LazyRoadmap.load(bad, scene, model_id=model_id)


def test_bad_strategy_and_budgets_are_one_line_errors(demo_scene, gt, model):
    with pytest.raises(PlanningError, match="unknown strategy 'fastest'"):
        Certifier(demo_scene, gt, model, strategy="fastest")
    with pytest.raises(PlanningError, match="needs a learned checker"):
        Certifier(demo_scene, gt, None, strategy="roadmap")
    cert = Certifier(demo_scene, gt, model, strategy="roadmap")
    q = np.zeros(demo_scene.dof)
    for bad in (-1.0, 0.0, float("nan"), float("inf")):
        with pytest.raises(PlanningError, match="time"):
            cert.query(q, q, time=bad)


@pytest.mark.slow
def test_cli_plan_certify_with_memory(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    out, mem = tmp_path / "p.json", tmp_path / "mem.safetensors"
    args = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
            "--certify", "lazyprm", "--memory", str(mem), "--time", "5", "-o", str(out)]
    assert main(args) == 0
    data = json.loads(out.read_text())
    assert data["certified"]["strategy"] == "lazyprm" and data["certified"]["found"]
    assert data["verification"]["valid"] and len(data["waypoints"]) >= 2
    assert mem.exists()
    assert main([*args[:-2], "--seed", "1", "-o", str(out)]) == 0
    assert "earlier queries" in capsys.readouterr().out
    base = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
            "-o", str(tmp_path / "x.json")]
    for extra, message in ((["--certify", "fastest"], "unknown strategy"),
                           (["--memory", str(mem)], "--memory applies to --certify"),
                           (["--certify", "roadmap"], "must be a learned model")):
        assert _rc(base + extra) == 2
        assert message in capsys.readouterr().err
    mem.write_bytes(b"not a memory file")
    assert main(args) == 2
    assert "not a readable dcplan memory file" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def _rc(argv):
    """The CLI's exit status, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["roadmap", "groundtruth"])
def test_exact_verification_certifies_between_the_states(demo_scene, gt, model, queries, strategy):
    """``verify="exact"``: every returned path is certified collision-free along its whole length by
    an independent exact certifier and stays free under a check 16x finer than the certified resolution."""
    from dcplan.planning.exact import certify_path

    cert = Certifier(demo_scene, gt, model if strategy == "roadmap" else None, strategy=strategy, seed=1,
                     verify="exact")
    fresh = GroundTruth(demo_scene)
    try:
        for k, (s, g) in enumerate(queries[:2]):
            r = cert.query(s, g, time=4.0, seed=k)
            assert r.found, r.as_dict()
            assert certify_path(r.waypoints, fresh).verdict == "certified"
            assert verify_path(r.waypoints, fresh, r.resolution / 16).valid
            assert r.detail["verification"][0]["initial"]["method"] == "exact", r.detail["verification"]
            assert "uncounted_ground_truth_checks" not in r.detail
    finally:
        fresh.close()


def test_unknown_verification_method_is_refused(demo_scene, gt):
    with pytest.raises(PlanningError, match="verify"):
        Certifier(demo_scene, gt, None, strategy="groundtruth", verify="dense")


def test_cli_plan_certify_verify_exact(tmp_path, capsys):
    out = tmp_path / "p.json"
    code = main(["plan", "--scene", "demo", "--checker", "groundtruth", "--certify", "groundtruth", "--verify", "exact",
                 "--start", "random", "--goal", "random", "--time", "5", "-o", str(out)])
    assert code == 0 and "along the whole path (exact)" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["certified"]["detail"]["verification"][0]["initial"]["verdict"] == "certified"


def test_a_ground_truth_fallback_tree_joins_the_memory(demo_scene, gt, queries):
    """What ground truth's planner explored stays: its states as free vertices, its edges with a free
    prior (still certified before a path uses them), its start and goal as the query's vertices."""
    s, g = queries[0]
    rm = LazyRoadmap(demo_scene, 0.02, prior=None, tree_neighbors=3)
    ids = (rm.vertex(s), rm.vertex(g))
    assert rm.vertex(s) == ids[0]  # an endpoint asked again is the same vertex
    rng = np.random.default_rng(0)
    inner = rng.uniform(demo_scene.lower, demo_scene.upper, (4, demo_scene.dof))
    states = np.vstack([s, inner, g])  # the planner's graph: its start 0, goal 5
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    n0 = rm.n_vertices
    rm.add_tree(states, edges, np.array([0, 5]), ids, vertex_state=FREE)
    assert rm.n_vertices == n0 + 4 and np.all(rm.v_gt[n0:] == FREE)
    for a, b in [(ids[0], n0), (n0 + 3, ids[1])]:  # the tree's ends are the query's vertices
        e = rm.edge_id(a, b)
        assert rm.e_prior[e] == FREE and rm.e_gt[e] == 0  # presumed free, not yet certified
    assert rm.shortest_path(ids[0], ids[1], use_prior=True) is not None


def test_the_compiled_one_state_trust_test_agrees_with_the_batched_one():
    """CorrectedChecker.collides_one decides "ground truth answers here" with a compiled loop; it
    must give within()'s answer, including no anchors and a radius of 0 (never)."""
    rng = np.random.default_rng(5)
    for k in (0, 1, 2, 5):
        points = rng.uniform(-1, 1, (k, 7))
        q = rng.uniform(-1, 1, (300, 7))
        for radius in (0.0, 0.5, 1.5, 3.0):
            r2 = radius**2 if k and radius > 0 else -1.0
            one = [_within_one(row, points, r2) for row in q]
            assert one == within(q, points, radius).tolist()


def test_the_roadmap_search_finds_a_cheapest_usable_path(demo_scene):
    """The compiled A* returns paths as cheap as a full Dijkstra over the usable edges (scipy's),
    never through an edge or vertex known to collide, and None exactly when the goal is cut off."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    rng = np.random.default_rng(11)
    rm = LazyRoadmap(demo_scene, 0.05, prior=AlwaysFree())
    rm.connect(rm.add_vertices(rng.uniform(demo_scene.lower, demo_scene.upper, (300, demo_scene.dof))), k=6)
    rm.e_gt[:] = rng.choice([0, FREE, COLLIDES], size=rm.n_edges, p=[0.6, 0.3, 0.1])
    rm.e_prior[:] = rng.choice([0, FREE, COLLIDES], size=rm.n_edges, p=[0.5, 0.3, 0.2])
    rm.v_gt[rng.choice(rm.n_vertices, 20, replace=False)] = COLLIDES
    free = np.flatnonzero(rm.v_gt != COLLIDES)
    island = free[0]  # every edge of one free vertex collides: no path reaches it
    rm.e_gt[(rm.ea == island) | (rm.eb == island)] = COLLIDES
    checked = cut_off = 0
    for use_prior in (True, False):
        ok = (rm.e_gt != COLLIDES) & (rm.v_gt[rm.ea] != COLLIDES) & (rm.v_gt[rm.eb] != COLLIDES)
        if use_prior:
            ok &= rm.e_prior != COLLIDES
        w = np.where(rm.e_gt == FREE, rm.certified_discount, 1.0) * rm.elen + 1e-9
        a, b, w = rm.ea[ok], rm.eb[ok], w[ok]
        graph = csr_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(rm.n_vertices,) * 2)
        for s, g in [*rng.choice(free, size=(60, 2)), (free[1], island), (island, free[2])]:
            best = dijkstra(graph, directed=True, indices=s)[g]
            path = rm.shortest_path(int(s), int(g), use_prior)
            if path is None:
                assert not np.isfinite(best)
                cut_off += 1
                continue
            eids = [rm.edge_id(u, v) for u, v in zip(path[:-1], path[1:])]
            assert path[0] == s and path[-1] == g
            assert all(ok[e] for e in eids)
            cost = sum((rm.certified_discount if rm.e_gt[e] == FREE else 1.0) * rm.elen[e] + 1e-9 for e in eids)
            assert cost == pytest.approx(best, rel=1e-9, abs=1e-9)
            checked += 1
    assert checked > 50 and cut_off > 0  # both kinds of answer were exercised


class AlwaysColliding(AlwaysFree):
    """A learned checker that calls everything colliding: its growths never find a path."""

    kind = "always-colliding"
    answer = True


@pytest.mark.parametrize("escalation", [1.0, 2.0])
def test_a_growth_after_a_failed_one_gets_more_time(demo_scene, gt, monkeypatch, escalation):
    """grow_escalation multiplies a growth's time by itself for each earlier growth of the query that
    found no path; then the query gives up (max_failed_growths)."""
    import importlib

    plan_module = importlib.import_module("dcplan.planning.plan")  # the package exports a function of that name
    budgets = []
    real_plan = plan_module.plan

    def recording_plan(*args, **kwargs):
        budgets.append(kwargs["time"])
        return real_plan(*args, **kwargs)

    monkeypatch.setattr(plan_module, "plan", recording_plan)
    rng = np.random.default_rng(2)
    s, g = (random_free_configuration(demo_scene, rng, gt) for _ in range(2))
    rm = LazyRoadmap(demo_scene, 0.05, prior=AlwaysColliding(), trust_radius=0.0, grow_time=0.02,
                     grow_escalation=escalation, max_failed_growths=3)
    rep = rm.query(gt, s, g, time=5.0)
    assert not rep.found and rep.grown == 3 and rep.grown_found == 0
    assert budgets == pytest.approx([0.02, 0.02 * escalation, 0.02 * escalation**2])
