"""Calibrated scores (dcplan.models.calibration): the isotonic fit, thresholds that bound
P(collides | says free) on held-out data, monotone in EPS, stored in model files, old files told
how to recalibrate, and the knob on the command line (dcplan calibrate, plan --max-false-free)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.dataset import sample_uniform
from dcplan.errors import ModelError
from dcplan.models import Calibration, DeepCollide, calibrate, load_model, train_model
from dcplan.models.calibration import check_eps, from_json, isotonic

from badinput import Case, refused

LOGISTIC = {"L": 4, "width": 64, "epochs": 15, "threads": 1, "seed": 0, "loss": "logistic",
            "validation_fraction": 0.2}


@pytest.fixture(scope="module")
def data(demo_scene):
    """Training, calibration and test sets: three disjoint uniform draws."""
    return tuple(sample_uniform(demo_scene, n, seed=s, workers=1) for n, s in ((3000, 31), (2500, 32), (2500, 33)))


@pytest.fixture(scope="module")
def model(demo_scene, data):
    return train_model("deepcollide", demo_scene, data[0], LOGISTIC)


def false_free(model, ds, threshold):
    free = model.score(ds.q) <= threshold
    return float(ds.collides[free].mean()), int(free.sum())


# ----------------------------------------------------------------------------- the fit itself


def test_isotonic_is_the_pool_adjacent_violators_fit():
    y = np.array([0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0])
    p = isotonic(y)
    assert np.all(np.diff(p) >= 0)
    assert p.sum() == pytest.approx(y.sum())  # PAV keeps block sums
    assert p.tolist() == pytest.approx([0, 1 / 3, 1 / 3, 1 / 3, 2 / 3, 2 / 3, 2 / 3, 1])


def test_threshold_bounds_the_false_free_rate_and_is_monotone_in_eps():
    rng = np.random.default_rng(0)
    s = rng.normal(size=4000)
    y = rng.uniform(size=4000) < 1 / (1 + np.exp(-3 * s))  # P(collides) rises with the score
    cal = Calibration(s, y, "synthetic")
    eps = np.linspace(0.03, 0.6, 120)
    ts = [cal.threshold_for(e) for e in eps]
    assert np.all(np.diff(ts) >= 0)  # a smaller EPS never gives a less conservative threshold
    for e, t in zip(eps, ts):  # the isotonic rate is <= e; the raw one differs by noise within a block
        n_free = int((cal.scores <= t).sum())
        assert cal.false_free_rate(t) <= e + 3 * np.sqrt(e * (1 - e) / n_free)
    p = cal.probability(np.linspace(-4, 4, 50))
    assert np.all(np.diff(p) >= 0) and p.min() >= 0 and p.max() <= 1
    # Negative control: labels that do not depend on the score give no threshold for a small EPS.
    flat = Calibration(s, rng.permutation(y), "shuffled")
    with pytest.raises(ModelError, match=r"max-false-free 0.05: no threshold reaches it; the lowest"):
        flat.threshold_for(0.05)


def test_eps_must_be_a_probability():
    for bad in (0, 1, -0.1, 1.5, float("nan"), "x", True):
        with pytest.raises(ModelError, match=r"--max-false-free: expected a probability in \(0, 1\)"):
            check_eps(bad)
    assert check_eps("0.05") == 0.05


def test_header_form_round_trips_and_bad_fields_are_named():
    rng = np.random.default_rng(1)
    cal = Calibration(rng.normal(size=50), rng.uniform(size=50) < 0.4, "x")
    back = from_json(json.loads(json.dumps(cal.to_json())), "m.safetensors")
    assert back is not None and back.collides.tolist() == cal.collides.tolist()
    assert np.allclose(back.scores, cal.scores, rtol=1e-6)
    bad = cal.to_json() | {"collides": "01x"}
    with pytest.raises(ModelError, match=r"m.safetensors: model header field calibration.collides: expected a string of 50"):
        from_json(bad, "m.safetensors")
    with pytest.raises(ModelError, match=r"calibration.scores: expected a list of finite numbers"):
        from_json(cal.to_json() | {"scores": [float("nan")] * 50}, "m.safetensors")
    with pytest.raises(ModelError, match=r"calibration.method: expected 'isotonic'"):
        from_json(cal.to_json() | {"method": "platt"}, "m.safetensors")


# ----------------------------------------------------------------------------- a real model


def test_training_calibrates_on_the_validation_split(model, data):
    cal = model.calibration_
    val = model.validation_index(len(data[0]))
    assert len(cal) == len(val) == model.training_summary_["n_validation"]
    assert "validation split" in cal.source
    # the rows it names are the split training validated on: its accuracy there is the recorded one
    acc = float(((model.score(data[0].q[val]) > 0) == data[0].collides[val]).mean())
    assert acc == pytest.approx(model.training_summary_["best_validation_accuracy"], abs=2 / len(val))


@pytest.mark.parametrize("eps", [0.02, 0.05, 0.1])
def test_threshold_holds_on_a_held_out_set(demo_scene, model, data, eps):
    """Calibrated on one draw, checked on another it never saw."""
    calibrate(model, data[1])
    t = model.threshold_for(eps)
    rate, n_free = false_free(model, data[2], t)
    assert n_free > 100
    assert abs(rate - eps) <= max(0.025, 2.5 * np.sqrt(eps * (1 - eps) / n_free))
    # negative control: the untouched threshold 0 misses small bounds
    if eps <= 0.05:
        assert false_free(model, data[2], 0.0)[0] > eps + 0.01


def test_fastron_holds_out_rows_for_its_calibration(demo_scene, data):
    small = data[0].subset(slice(0, 800))
    m = train_model("fastron", demo_scene, small, {"gamma": 10, "beta": 1, "max_support_points": 400,
                                                   "max_updates": 800})
    assert m.training_summary_["n_train"] == 800 - len(m.calibration_)
    assert "held out of the fit" in m.calibration_.source


def test_calibration_is_saved_and_old_files_say_how_to_recalibrate(demo_scene, model, data, tmp_path):
    calibrate(model, data[1])
    path = tmp_path / "cal.safetensors"
    model.save(path)
    back = load_model(path, demo_scene)
    assert back.threshold_for(0.05) == pytest.approx(model.threshold_for(0.05), abs=1e-5)
    model.calibration_ = None  # as a file written before calibration existed
    old = tmp_path / "old.safetensors"
    model.save(old)
    m_old = load_model(old, demo_scene)
    with pytest.raises(ModelError, match=r"old.safetensors has no calibration .*dcplan calibrate MODEL --data FILE"):
        m_old.threshold_for(0.05)
    model.calibration_ = back.calibration_


# ----------------------------------------------------------------------------- command line


def test_cli_calibrate_then_plan_with_the_knob(demo_scene, model, data, tmp_path, capsys):
    keep = model.calibration_
    model.calibration_ = None
    old = tmp_path / "old.safetensors"
    model.save(old)
    model.calibration_ = keep
    held = tmp_path / "held.npz"
    data[1].save(held)
    out = tmp_path / "p.json"
    argv = ["plan", "--scene", "demo", "--checker", str(old), "--start", "random", "--goal", "random",
            "--time", "2", "--max-false-free", "0.05", "-o", str(out)]
    assert main(argv) == 2
    assert "has no calibration" in capsys.readouterr().err and not out.exists()
    assert main(["calibrate", str(old), "--data", str(held)]) == 0
    line = capsys.readouterr().out
    assert "calibrated on 2500 configurations" in line and "EPS 0.05 -> threshold" in line
    t = load_model(old, demo_scene).threshold_for(0.05)
    assert main(argv) in (0, 1)  # planned (found or not): the knob was accepted
    assert json.loads(out.read_text())["checker"].startswith("deepcollide")
    assert f"threshold {t:.3f} from the calibration" in capsys.readouterr().out


@pytest.mark.parametrize("value", ["0", "1", "nan", "-0.5", "x"])
def test_cli_refuses_bad_eps(tmp_path, value):
    line = refused(Case(f"eps-{value}", ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random",
                                         "--goal", "random", f"--max-false-free={value}", "-o", "{tmp}/p.json"],
                        ["--max-false-free", "probability in (0, 1)"], outputs=["{tmp}/p.json"]), tmp_path)
    assert value in line


def test_cli_refuses_the_knob_with_threshold_or_groundtruth(tmp_path):
    refused(Case("gt", ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
                        "--max-false-free", "0.05", "-o", "{tmp}/p.json"],
                 ["--max-false-free", "learned checker"], outputs=["{tmp}/p.json"]), tmp_path)


def test_logistic_loss_is_a_setting(demo_scene):
    assert DeepCollide(demo_scene).hp.loss == "l1"  # the paper's recipe stays the default
    with pytest.raises(ModelError, match=r"deepcollide hyperparameter loss: expected one of l1, logistic, got 'bce'"):
        DeepCollide(demo_scene, loss="bce")


def test_cli_bench_plan_refuses_bad_eps_lists(tmp_path):
    for value in ("0.05,1", "nan", ","):
        refused(Case(f"b{value}", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/p.json",
                                   f"--max-false-free={value}", "-o", "{tmp}/out"],
                     ["--max-false-free", "probabilit"], outputs=["{tmp}/out"]), tmp_path)


def test_cli_calibrate_refuses_data_of_another_scene(demo_scene, model, tmp_path):
    path = tmp_path / "m.safetensors"
    model.save(path)
    other = sample_uniform(__import__("dcplan.scene", fromlist=["load_scene"]).load_scene("paper/pareto-0"), 30,
                           seed=1, workers=1)
    other.save(tmp_path / "o.npz")
    refused(Case("scene", ["calibrate", str(path), "--data", "{tmp}/o.npz", "--scene", "demo"],
                 ["o.npz", "not for scene 'demo'"], outputs=[str(path)]), tmp_path)


def test_cli_bench_plan_with_the_knob(demo_scene, model, data, tmp_path, capsys):
    from dcplan.groundtruth import GroundTruth
    from dcplan.problems import ProblemSet

    calibrate(model, data[1])
    path = tmp_path / "m.safetensors"
    model.save(path)
    q = data[2].q[~data[2].collides][:4]
    assert not GroundTruth(demo_scene).check(q).any()
    ProblemSet(demo_scene.name, demo_scene.fingerprint, q[:2], q[2:]).save(tmp_path / "p.json")
    out = tmp_path / "b"
    assert main(["bench", "plan", "--scene", "demo", "--problems", str(tmp_path / "p.json"), "--checkers", str(path),
                 "--max-false-free", "0.05,0.1", "--trust-endpoints", "0.2", "--no-repair", "--time", "0.5",
                 "-o", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())["summary"]
    names = [s["checker"] for s in summary]
    assert names == ["deepcollide-m@ff0.05+trust0.2", "deepcollide-m@ff0.1+trust0.2"]
    assert summary[0]["threshold"] == pytest.approx(model.threshold_for(0.05))
    assert summary[0]["threshold"] <= summary[1]["threshold"]  # the smaller EPS is the more conservative
    assert all(s["endpoint_refusal_rate"] == 0.0 for s in summary)  # trusted endpoints are never refused
