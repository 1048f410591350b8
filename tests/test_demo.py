"""The main job end to end: label, train (then reuse the cache), plan, verify, write path and replay."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcplan.demo import run_demo
from dcplan.groundtruth import GroundTruth
from dcplan.pathfile import load_path


@pytest.mark.slow
def test_demo_end_to_end_and_model_cache(demo_scene, tmp_path, monkeypatch):
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    r = run_demo(demo_scene, out=tmp_path / "out", n_train=2500, n_test=500, time_limit=5.0, log=lambda *a: None)
    s = r.summary
    assert s["model_trained_now"] and s["found"] and s["verified"]
    assert s["accuracy"] > max(s["occupancy"], 1 - s["occupancy"])  # beats the majority class
    data = json.loads(r.path_file.read_text())
    assert data["fingerprint"] == demo_scene.fingerprint and data["verification"]["valid"] is True
    assert data["certified"]["strategy"] == "roadmap" and data["certified"]["found"]
    w = load_path(r.path_file, demo_scene)
    np.testing.assert_allclose(w[0], data["start"])
    np.testing.assert_allclose(w[-1], data["goal"])
    assert not GroundTruth(demo_scene).check(w).any()
    assert r.html_file is not None and r.html_file.stat().st_size > 100_000
    again = run_demo(demo_scene, out=tmp_path / "out2", n_train=2500, n_test=500, html=False, log=lambda *a: None)
    assert not again.summary["model_trained_now"]
    assert again.summary["accuracy"] == s["accuracy"]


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
    with pytest.raises(ValueError, match="expected one of deepcollide, deepcollide-fast, fastron"):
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
