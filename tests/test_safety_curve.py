"""benchmarks/safety_curve.py --quick writes its outputs and they agree with each other (not
timings); the recheck replans rather than return a path the model itself rejects finer."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dcplan.planning.recheck import plan_rechecked, recheck_path
from dcplan.planning.verify import densify

from benchmark_module import load_benchmark


@pytest.mark.slow
def test_quick_run_outputs_are_consistent(tmp_path, monkeypatch):
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    summary = load_benchmark("safety_curve").main(["--quick", "--runs", "2", "--out", str(out)])
    for name in ("runs.csv", "curve.csv", "summary.json", "summary.md", "found_valid.png", "calibration.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["meta"]["quick"] is True
    runs = list(csv.DictReader((out / "runs.csv").open()))
    table = summary["curve"]
    assert table and sum(t["runs"] for t in table) == len(runs)
    for t in table:
        assert t["runs"] == 4  # 2 problems x 2 runs per knob
        mine = [r for r in runs if (r["model"], r["knob"]) == (t["model"], t["knob"])]
        assert len({(r["problem"], r["seed"]) for r in mine}) == 4  # seeds differ
        assert t["valid_pct"] <= t["found_pct"] <= 100 - t["refused_pct"] + 1e-9
        assert 100 * np.mean([r["gt_valid"] == "True" for r in mine]) == pytest.approx(t["valid_pct"])
    beta_knobs = {"thr 0 +recheck4", "thr 0 +trust0.2 +recheck4"}  # a beta model runs threshold 0 only
    assert {t["knob"] for t in table if t["model"] == "fast-plus-l1-b2"} == beta_knobs
    assert {d["raw"] for d in summary["dominance"] if d["model"] == "fast-plus-l1-b2"} == beta_knobs
    knobs = {t["knob"] for t in table}
    assert any("+trust" in k for k in knobs) and all("+recheck4" in k for k in knobs)
    assert {c["eps"] for c in summary["calibration"]} >= {0.01, 0.02, 0.05, 0.1}
    for c in summary["calibration"]:
        if c["reachable"]:
            assert 0 <= c["measured"] <= 1 and c["says_free"] > 0
    md = (out / "summary.md").read_text()
    assert "| group | model | knob |" in md and "## Calibration on held-out data" in md


def test_recheck_rejects_what_the_model_rejects_finer(demo_scene):
    from dcplan.groundtruth import GroundTruth

    gt = GroundTruth(demo_scene)
    rng = np.random.default_rng(7)
    q = rng.uniform(demo_scene.lower, demo_scene.upper, size=(400, demo_scene.dof))
    lab = gt.check(q)
    free, hit = q[~lab], q[lab]
    # a two-waypoint path through a colliding state: a coarse check sees only the ends
    path = np.array([free[0], hit[0], free[1]])
    assert not recheck_path(gt, path, 10.0) or gt.check(path).any()
    assert not recheck_path(gt, path, 0.05)
    states, seg = densify(path, 0.05)
    assert len(states) > 3 and seg[0] == -1
    r = plan_rechecked(demo_scene, gt, free[0], free[1], factor=4, time=3.0, seed=1)
    if r.exact:  # what it returns passes the finer check
        assert recheck_path(gt, r.waypoints, r.resolution / 4) and "rechecked" in r.status


def test_dominance_compares_each_raw_point_with_calibrated_points_that_find_as_often():
    bench = load_benchmark("safety_curve")

    def pt(model, knob, found, valid):
        return {"group": "21 DoF (pareto)", "model": model, "knob": knob, "runs": 30, "found_pct": found,
                "valid_pct": valid}

    table = [pt("m", "thr -1", 80, 30), pt("m", "thr 0", 95, 10), pt("m", "eps 0.02", 85, 40),
             pt("m", "eps 0.1", 90, 5), pt("other", "thr 0", 50, 50), pt("other", "eps 0.02", 60, 20)]
    dom = {(d["model"], d["raw"]): d for d in bench.dominance(table)}
    assert set(dom) == {("m", "thr -1"), ("m", "thr 0"), ("other", "thr 0")}  # per model, raw points only
    assert dom["m", "thr -1"]["dominated"] and dom["m", "thr -1"]["best_calibrated"] == "eps 0.02"
    assert not dom["m", "thr 0"]["dominated"] and dom["m", "thr 0"]["best_calibrated"] is None  # none finds 95 %
    assert not dom["other", "thr 0"]["dominated"]  # finds more often but fewer valid paths


def test_baseline_points_are_compared_with_the_recommended_models_calibrated_points():
    bench = load_benchmark("safety_curve")

    def pt(model, knob, found, valid):
        return {"group": "g", "model": model, "knob": knob, "runs": 90, "found_pct": found, "valid_pct": valid}

    base = "fast-plus-logistic"
    table = [pt(base, "eps 0.01 +trust0.3", 80, 60), pt(base, "eps 0.05 +trust0.3", 95, 20),
             pt("fast-plus-l1-b5", "thr 0 +trust0.3", 78, 55), pt("fast-plus-l1-b2", "thr 0 +trust0.3", 90, 30),
             pt("fast-plus-l1", "thr 1 +trust0.3", 60, 61),
             pt("fast-plus-logistic-c2cm", "eps 0.01 +trust0.3", 99, 99)]  # another model's point: never used
    dom = {d["model"]: d for d in bench.dominance(table)}
    assert set(dom) == {"fast-plus-l1-b5", "fast-plus-l1-b2", "fast-plus-l1"}
    assert dom["fast-plus-l1-b5"]["dominated"] and dom["fast-plus-l1-b5"]["best_calibrated"].startswith("eps 0.01")
    assert not dom["fast-plus-l1-b2"]["dominated"]  # only eps 0.05 finds 90 %, with 20 % valid
    assert not dom["fast-plus-l1"]["dominated"]  # eps 0.01 finds more often, with 1 point fewer valid
    assert bench.base_model("fast-plus-l1-b5") == base and bench.base_model("fast-logistic") == "fast-logistic"
    assert bench.is_baseline("fast-plus-l1") and not bench.is_baseline("fast-plus-logistic-c2cm")


def test_points_that_skipped_a_scene_are_not_compared():
    bench = load_benchmark("safety_curve")
    table = [{"group": "g", "model": "m", "knob": "thr 0", "runs": 30, "found_pct": 80, "valid_pct": 30},
             {"group": "g", "model": "m", "knob": "eps 0.005", "runs": 20, "found_pct": 90, "valid_pct": 85},
             {"group": "g", "model": "m", "knob": "eps 0.01", "runs": 30, "found_pct": 80, "valid_pct": 20}]
    (d,) = bench.dominance(table)
    assert d["best_calibrated"] == "eps 0.01" and not d["dominated"]  # eps 0.005 skipped a scene
    assert bench.best_points(table)["g"]["best_valid"]["knob"] == "thr 0"


def test_a_clearance_model_name_without_a_number_is_refused_naming_models():
    bench = load_benchmark("safety_curve")
    for name in ("fast-plus-logistic-cXcm", "fast-logistic-c-1cm", "fast-plus-logistic-cnancm"):
        with pytest.raises(bench.DcplanError, match="--models"):
            bench.get_model(name, None, 10, 0, quick=True)


def test_bad_model_names_exit_2_before_any_work(tmp_path, capsys):
    bench = load_benchmark("safety_curve")
    for models in ("fast-plus-logistic-cXcm", "fast-logistic-c-1cm", "svm", ",", "fast-plus-l1-b0",
                   "fast-plus-l1-bnan", "fast-plus-l1-b", "fast-plus-b2", "fast-plus"):
        with pytest.raises(SystemExit) as exc:
            bench.main(["--models", models, "--out", str(tmp_path / "out")])
        assert exc.value.code == 2 and "--models" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    for flag, value in (("--runs", "0"), ("--runs", "1000000"), ("--baseline-thresholds", "0,nan"),
                        ("--thresholds", "inf"), ("--eps", "0.1,x")):
        with pytest.raises(SystemExit) as exc:
            bench.main([flag, value, "--out", str(tmp_path / "out")])
        assert exc.value.code == 2 and flag in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert bench.check_model_names("paper,fast-plus-logistic-c2cm,fast-logistic-c0.5cm,fast-plus-l1-b5,fast-plus-l1") == [
        "paper", "fast-plus-logistic-c2cm", "fast-logistic-c0.5cm", "fast-plus-l1-b5", "fast-plus-l1"]
