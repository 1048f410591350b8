"""Safety parts for planning with a learned checker alone: clearance labels (a superset of the
exact collisions), trusted endpoints, endpoint refusals that give the model's score, and the
planning benchmark counting refusals apart from planning failures."""

from __future__ import annotations

import numpy as np
import pytest

from dcplan.dataset import Dataset, concatenate, sample_uniform, scene_extent
from dcplan.errors import CollidingEndpointError, DatasetError
from dcplan.groundtruth import GroundTruth, label
from dcplan.models import train_model
from dcplan.planbench import CheckerEntry, run_plan_benchmark, summarize
from dcplan.planning import plan
from dcplan.planning.endpoints import TrustedEndpoints, samples_around
from dcplan.problems import ProblemSet

from badinput import Case, refused


@pytest.fixture(scope="module")
def margin_data(demo_scene):
    return sample_uniform(demo_scene, 240, seed=41, workers=1, clearance=0.03)


def test_clearance_labels_are_a_superset_of_exact_collisions(demo_scene, margin_data):
    d = margin_data
    exact = GroundTruth(demo_scene).check(d.q)
    assert d.clearance == 0.03 and np.array_equal(d.exact, exact)  # the exact labels are kept
    assert not (exact & ~d.collides).any()  # every exact collision stays a collision
    assert d.collides.sum() > exact.sum()  # and the margin adds some: the labels are not just copied
    near = GroundTruth(demo_scene).clearances(d.q[d.collides & ~exact], cap=0.03)
    assert np.all((near >= 0) & (near < 0.03))  # the added ones are free but closer than the margin


def test_clearance_labels_in_parallel_equal_one_process(demo_scene, margin_data):
    y = label(demo_scene, margin_data.q, workers=2, chunk=40, clearance=0.03)
    assert y.shape == (2, len(margin_data))
    assert np.array_equal(y[0], margin_data.exact) and np.array_equal(y[1], margin_data.collides)


def test_clearance_is_stored_and_not_mixed(demo_scene, margin_data, tmp_path):
    margin_data.save(tmp_path / "m.npz")
    back = Dataset.load(tmp_path / "m.npz", demo_scene)
    assert back.clearance == 0.03 and np.array_equal(back.exact, margin_data.exact)
    assert np.array_equal(back.subset(slice(0, 10)).exact, margin_data.exact[:10])
    plain = sample_uniform(demo_scene, 30, seed=42, workers=1)
    assert plain.clearance == 0.0 and plain.exact is plain.collides
    with pytest.raises(DatasetError, match="different clearances"):
        concatenate([margin_data, plain])


@pytest.mark.parametrize("value,words", [("-0.1", ["--clearance", "metres >= 0"]),
                                         ("1e3", ["--clearance", "extent of scene 'demo'"]),
                                         ("nan", ["--clearance", "metres >= 0"])])
def test_cli_refuses_bad_clearance(tmp_path, value, words):
    refused(Case(f"c{value}", ["data", "--scene", "demo", "-n", "10", f"--clearance={value}", "-o", "{tmp}/d.npz"],
                 words, outputs=["{tmp}/d.npz"]), tmp_path)


def test_cli_refuses_radius_without_around(tmp_path):
    refused(Case("r", ["data", "--scene", "demo", "-n", "10", "--radius", "0.2", "-o", "{tmp}/d.npz"],
                 ["--radius", "--around"], outputs=["{tmp}/d.npz"]), tmp_path)


def test_scene_extent_bounds_every_pair(demo_scene):
    assert 2.7 < scene_extent(demo_scene) < 20


def test_samples_around_stay_in_the_ball_and_the_limits(demo_scene):
    q = np.zeros(demo_scene.dof)
    s = samples_around(demo_scene, q, 0.25, 500, seed=1)
    assert s.shape == (500, demo_scene.dof)
    assert np.linalg.norm(s - q, axis=1).max() <= 0.25 + 1e-12
    assert np.all(s >= demo_scene.lower) and np.all(s <= demo_scene.upper)


# ----------------------------------------------------------------------------- endpoints


def colliding_configurations(scene, n, seed=0):
    gt = GroundTruth(scene)
    q = np.random.default_rng(seed).uniform(scene.lower, scene.upper, size=(400, scene.dof))
    return q[gt.check(q)][:n]


def test_trusted_endpoints_free_only_the_ball(demo_scene):
    gt = GroundTruth(demo_scene)
    hit = colliding_configurations(demo_scene, 6)
    t = TrustedEndpoints(gt, hit[:1], radius=1e-3)
    assert not t.collides_one(hit[0]) and not t.check(hit[:1]).any()
    assert t.check(hit[1:]).all()  # colliding states away from the endpoint still collide
    near = hit[0] + 5e-4 / np.sqrt(demo_scene.dof)
    assert t.check(np.vstack([near, hit[1]])).tolist() == [False, True]
    assert [t.collides_one(q) for q in hit] == t.check(hit).tolist()  # batched = one at a time
    assert t.trusted > 0


@pytest.fixture(scope="module")
def model(demo_scene):
    d = sample_uniform(demo_scene, 1500, seed=43, workers=1)
    return train_model("deepcollide", demo_scene, d, {"L": 4, "width": 32, "epochs": 5, "threads": 1,
                                                       "loss": "logistic", "validation_fraction": 0.2})


def test_refusal_gives_the_score_and_what_helps(demo_scene, model):
    gt = GroundTruth(demo_scene)
    rng = np.random.default_rng(3)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, size=(300, demo_scene.dof))
    free = q[~gt.check(q)][:2]
    model.threshold = float(model.score(free).min()) - 1.0  # the model now calls both endpoints colliding
    with pytest.raises(CollidingEndpointError, match=r"start configuration is in collision according to the checker "
                                                       r"\(m\): score -?\d+\.\d{3} > threshold .*--trust-endpoints RADIUS"):
        plan(demo_scene, model, free[0], free[1], time=0.2, name="m")
    r = plan(demo_scene, TrustedEndpoints(model, free, 0.05), free[0], free[1], time=0.2, name="m")
    assert r.status  # planned (found or not): the endpoints were not refused
    model.threshold = 0.0


def test_benchmark_counts_endpoint_refusals_apart(demo_scene, model):
    gt = GroundTruth(demo_scene)
    rng = np.random.default_rng(4)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, size=(300, demo_scene.dof))
    free = q[~gt.check(q)][:4]
    ps = ProblemSet(demo_scene.name, demo_scene.fingerprint, free[:2], free[2:4])
    low = float(model.score(free).min()) - 1.0
    entries = [CheckerEntry("low", model, low), CheckerEntry("low+trust", model, low, trust_endpoints=0.05)]
    rows = run_plan_benchmark(demo_scene, ps, entries, ["RRTConnect"], time=0.3, repair=False, progress=False)
    by = {s["checker"]: s for s in summarize(rows)}
    assert by["low"]["endpoint_refusal_rate"] == 1.0 and by["low"]["found_rate"] == 0.0
    assert by["low+trust"]["endpoint_refusal_rate"] == 0.0
    assert all(r["trust_endpoints_rad"] == 0.05 for r in rows if r["checker"] == "low+trust")
    model.threshold = 0.0


def test_cli_data_around_an_endpoint(demo_scene, tmp_path, capsys):
    from dcplan.cli import main

    q = np.zeros(demo_scene.dof)
    q[1] = 0.4
    out = tmp_path / "around.npz"
    assert main(["data", "--scene", "demo", "-n", "20", "--workers", "1", "--around", ",".join(map(str, q)),
                 "--radius", "0.1", "-o", str(out)]) == 0
    d = Dataset.load(out, demo_scene)
    assert d.source == "around" and len(d) == 20
    assert np.linalg.norm(d.q - q, axis=1).max() <= 0.1 + 1e-12
    assert np.array_equal(d.collides, GroundTruth(demo_scene).check(d.q))
    assert "20 around configurations" in capsys.readouterr().out
