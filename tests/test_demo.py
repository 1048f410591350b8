"""The main job end to end: label, train (then reuse the cache), plan, verify, write path and replay."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.demo import run_demo
from dcplan.groundtruth import GroundTruth
from dcplan.pathfile import load_path
from dcplan.planning.certify import Certifier
from independent_recheck import recheck
from test_certify import AlwaysFree


@pytest.mark.slow
def test_demo_end_to_end_and_model_cache(demo_scene, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    r = run_demo(demo_scene, out=tmp_path / "out", n_train=2500, n_test=500, time_limit=5.0, log=lambda *a: None)
    s = r.summary
    assert s["model_trained_now"] and s["found"] and s["verified"]
    assert s["exact_verdict"] == "certified"  # the certified loop verifies exactly: between the states too
    # beats the majority class of the held-out samples by a clear margin (measured: 85.4 % against 68.8 %)
    assert s["accuracy"] >= max(s["test_occupancy"], 1 - s["test_occupancy"]) + 0.05, s
    assert 0 <= s["setup_s"] < s["total_s"] and s["planning_s"] < s["total_s"]  # one-time set-up reported apart
    data = json.loads(r.path_file.read_text())
    assert data["fingerprint"] == demo_scene.fingerprint and data["verification"]["valid"] is True
    assert data["certified"]["strategy"] == "roadmap" and data["certified"]["found"]
    assert data["certified"]["source"] == "learned"  # not the ground-truth fallback
    w = load_path(r.path_file, demo_scene)
    np.testing.assert_allclose(w[0], data["start"])
    np.testing.assert_allclose(w[-1], data["goal"])
    gt = GroundTruth(demo_scene)
    fine = recheck(w, gt, data["verification"]["resolution_rad"])  # every segment, 4x finer than certified
    assert fine.consistent, fine
    # negative control: the same query certified with a prior that calls everything free; the demo's
    # model keeps ground truth from checking colliding candidates (measured: 2 edges rejected by ground
    # truth and 20 by the model, against 9 and 0 for the control). Total ground-truth checks are not
    # compared: on one query they are dominated by certifying the final path's edges (942 of 1006 vs
    # 775 of 952), which depends on the path the search picks, not on the prior's quality.
    control = Certifier(demo_scene, gt, AlwaysFree(), strategy="roadmap", seed=0).query(
        np.array(data["start"]), np.array(data["goal"]), time=5.0, seed=0)
    ours, theirs = (x["detail"]["roadmap"]["edges_rejected_by_ground_truth"] for x in (data["certified"], control.as_dict()))
    assert theirs > 0 and ours <= 0.5 * theirs, (ours, theirs)
    assert data["certified"]["detail"]["roadmap"]["edges_rejected_by_prior"] > 0
    # the replay page: the scene, the path's waypoints and the collision frames, not just bytes
    assert r.html_file is not None and r.html_file.stat().st_size > 100_000
    page = r.html_file.read_text()
    assert demo_scene.fingerprint in page and "collision-free under ground truth" in page  # per frame, by ground truth
    again = run_demo(demo_scene, out=tmp_path / "out2", n_train=2500, n_test=500, html=False, log=lambda *a: None)
    assert not again.summary["model_trained_now"]
    assert again.summary["accuracy"] == s["accuracy"]
    # the command line: same cached model, exit status 0 for a certified, re-checked path
    from dcplan.cli import main

    assert main(["demo", "-n", "2500", "--no-html", "-o", str(tmp_path / "out3")]) == 0
    printed = capsys.readouterr().out
    assert "re-checked collision-free by ground truth" in printed and "one-time set-up" in printed
    assert json.loads((tmp_path / "out3" / "path.json").read_text())["certified"]["found"] is True


@pytest.mark.slow
def test_plan_checker_name_uses_the_demo_cache(demo_scene, tmp_path, monkeypatch):
    """`dcplan plan --checker deepcollide` without a file trains the demo's model once, then reuses it."""
    from dcplan.cache import model_path
    from dcplan.cli import main

    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("dcplan.demo.DEMO_TRAIN", 2000)
    out = tmp_path / "p.json"
    args = ["plan", "--scene", "demo", "--checker", "fastron", "--start", "random", "--goal", "random", "--repair", "-o", str(out)]
    assert main(args) == 0
    assert json.loads(out.read_text())["verification"]["valid"] is True
    cached = model_path(demo_scene, "fastron", 2000, 0, {})
    assert cached.exists()
    stamp = cached.stat().st_mtime_ns
    assert main(args) == 0
    assert cached.stat().st_mtime_ns == stamp  # reused, not retrained


@pytest.mark.slow
def test_plan_with_the_fast_deepcollide_by_name(demo_scene, tmp_path, monkeypatch):
    """`--checker deepcollide-fast` trains (then reuses) the fast setting, cached apart from the paper's."""
    from dcplan.cli import main
    from dcplan.demo import default_model_path, default_spec
    from dcplan.models.deepcollide import FAST_SETTING

    assert default_spec("deepcollide-fast") == ("deepcollide", FAST_SETTING)
    assert default_spec("deepcollide") == ("deepcollide", {})
    with pytest.raises(ValueError, match="expected one of deepcollide, deepcollide-fast, deepcollide-plus, deepcollide-fast-plus, fastron"):
        default_spec("deepcollid")
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr("dcplan.demo.DEMO_TRAIN", 2000)
    out = tmp_path / "p.json"
    args = ["plan", "--scene", "demo", "--checker", "deepcollide-fast", "--start", "random", "--goal", "random",
            "--repair", "-o", str(out)]
    assert main(args) == 0
    data = json.loads(out.read_text())
    assert data["checker"].startswith("deepcollide-fast") and data["verification"]["valid"] is True
    fast = default_model_path(demo_scene, "deepcollide-fast", 2000)
    assert fast.exists() and fast != default_model_path(demo_scene, "deepcollide", 2000)
    from dcplan.models import read_header

    assert read_header(fast)["hyperparameters"]["width"] == FAST_SETTING["width"]
