"""The dcplan command: scene generate/show, data; bad input is one clear line and exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys


from dcplan.cli import main
from dcplan.dataset import Dataset
from dcplan.scene import load_scene


def test_generate_show_data(tmp_path, capsys):
    out = tmp_path / "s.yaml"
    assert main(["scene", "generate", "--arms", "2", "--obstacles", "6", "--arrangement", "close",
                 "--seed", "4", "-o", str(out)]) == 0
    scene = load_scene(out)
    assert scene.dof == 14 and len(scene.obstacles) == 6 and scene.provenance["arrangement"] == "close"
    assert main(["scene", "show", str(out), "--occupancy", "300", "--workers", "1", "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["fingerprint"] == scene.fingerprint and info["occupancy_samples"] == 300
    # the share of those 300 uniform samples (seed 0) that ground truth calls colliding, exactly
    from dcplan.dataset import uniform_samples
    from dcplan.groundtruth import GroundTruth

    assert info["occupancy"] == GroundTruth(scene).check(uniform_samples(scene, 300, 0)).mean()
    data = tmp_path / "d.npz"
    assert main(["data", "--scene", str(out), "-n", "200", "--seed", "1", "--workers", "2", "-o", str(data)]) == 0
    printed = capsys.readouterr().out
    ds = Dataset.load(data, scene)
    assert len(ds) == 200 and f"occupancy {100 * ds.occupancy:.1f} %" in printed


def test_show_shipped_name(capsys):
    assert main(["scene", "show", "paper/pareto-1"]) == 0
    out = capsys.readouterr().out
    assert "paper/pareto-1" in out and "3 (21 DoF)" in out and "13 boxes, 12 spheres" in out


def test_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\narms: []\n")
    r = subprocess.run([sys.executable, "-m", "dcplan.cli", "scene", "show", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == f"dcplan: error: {bad}: arms: expected at least one arm, got 0"
    assert "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "dcplan.cli", "data", "--scene", "nowhere", "-n", "5", "-o",
                        str(tmp_path / "x.npz")], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown scene name" in r.stderr
    assert not (tmp_path / "x.npz").exists()
    r = subprocess.run([sys.executable, "-m", "dcplan.cli", "data", "--scene", "demo", "-n", "-5", "-o",
                        str(tmp_path / "x.npz")], capture_output=True, text=True)
    assert r.returncode == 2 and "expected a positive integer" in r.stderr
