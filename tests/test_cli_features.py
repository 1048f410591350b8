"""Features the README promises on the command line, each run once: scene list, problems, plan's
--preset/--first/--threshold/--html/--verify-resolution, bench plan's --thresholds/--no-repair/--runs,
the shipped problem files' properties."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from dcplan.cli import main
from dcplan.groundtruth import GroundTruth
from dcplan.planning import JointSpace, straight_line_collides
from dcplan.problems import load_problems
from dcplan.scene import list_scenes, load_scene

ROOT = Path(__file__).resolve().parents[1]


def test_scene_list_names_every_shipped_scene(capsys):
    assert main(["scene", "list"]) == 0
    names = capsys.readouterr().out.split()
    assert names == list_scenes() and names == sorted(names)
    # the README's table: demo, 3 pareto, 6 x 3 DoF, 2 x 6 x 3 density scenes
    assert "demo" in names and {f"paper/pareto-{i}" for i in range(3)} <= set(names)
    assert sum(n.startswith("paper/dof-") for n in names) == 18 and sum(n.startswith("paper/density-") for n in names) == 36
    for n in ("demo", "paper/dof-6arms-2", "paper/density-far-60obs-0"):
        assert load_scene(n).name == n


def test_problems_command_writes_valid_pairs(demo_scene, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["problems", "--scene", "demo", "-k", "2", "--seed", "3", "--time", "10", "-o", str(out)]) == 0
    assert f"wrote {out}: 2 start/goal pairs for demo" in capsys.readouterr().out
    ps = load_problems(out, demo_scene)
    gt = GroundTruth(demo_scene)
    assert len(ps) == 2 and not gt.check(ps.starts).any() and not gt.check(ps.goals).any()
    res = JointSpace(demo_scene).resolution
    assert all(straight_line_collides(demo_scene, gt, a, b, res) for a, b in zip(ps.starts, ps.goals))


@pytest.mark.parametrize("name", ["pareto-0-test", "pareto-1-train", "dof-2arms-0-test"])
def test_shipped_problem_files(name):
    """Free endpoints and a colliding straight line under ground truth, at the RRTConnect resolution."""
    path = ROOT / "benchmarks" / "problems" / f"{name}.json"
    ps = load_problems(path)
    scene = load_scene(ps.scene)
    gt = GroundTruth(scene)
    assert len(ps) >= 5 and not gt.check(ps.starts).any() and not gt.check(ps.goals).any()
    res = JointSpace(scene).resolution
    assert all(straight_line_collides(scene, gt, a, b, res) for a, b in zip(ps.starts, ps.goals))


def test_plan_preset_first_verify_resolution_and_html(demo_scene, tmp_path, capsys):
    out, page = tmp_path / "p.json", tmp_path / "p.html"
    code = main(["plan", "--scene", "demo", "--checker", "groundtruth", "--preset", "PRM", "--first",
                 "--start", "random", "--goal", "random", "--seed", "2", "--time", "10", "--verify",
                 "--verify-resolution", "0.01", "--html", str(page), "-o", str(out)])
    printed = capsys.readouterr().out
    data = json.loads(out.read_text())
    assert code == 0 and data["exact"], printed
    assert data["preset"]["name"] == "PRM" and printed.startswith("PRM with groundtruth in demo:")
    # --first: PRM stops at its first solution, long before its 10 s
    assert data["planning_seconds"] < 5.0
    v = data["verification"]
    assert v["resolution_rad"] == 0.01 and v["valid"] and "ground truth at 0.0100 rad" in printed
    assert f"wrote {page}" in printed and demo_scene.fingerprint in page.read_text()


def test_plan_threshold_changes_the_learned_answer(demo_scene, tmp_path, capsys):
    """--threshold reaches the model: above every score, every state is free (the straight line is the
    path, no motion invalid); below every score, no random start can be drawn free and planning is refused."""
    from dcplan.dataset import sample_uniform
    from dcplan.models import FastronFK

    model = tmp_path / "f.safetensors"
    FastronFK(demo_scene, beta=1.0).fit(sample_uniform(demo_scene, 800, seed=1, workers=1)).save(model)
    base = ["plan", "--scene", "demo", "--checker", str(model), "--start", "random", "--goal", "random",
            "--time", "2", "--seed", "1"]
    assert main([*base, "--threshold", "1e9", "-o", str(tmp_path / "a.json")]) == 0
    free = json.loads((tmp_path / "a.json").read_text())
    assert free["exact"] and free["checker_counts"]["invalid_motions"] == 0 and len(free["waypoints"]) >= 2
    code = main([*base, "-o", str(tmp_path / "c.json")])  # the saved threshold: the model's own answer
    own = json.loads((tmp_path / "c.json").read_text())
    assert own["checker_counts"]["invalid_motions"] > 0 and code == (0 if own["exact"] else 1)
    capsys.readouterr()
    assert main([*base, "--threshold=-1e9", "-o", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err
    assert "no collision-free configuration found" in err and not (tmp_path / "b.json").exists()


@pytest.mark.slow
def test_bench_plan_thresholds_no_repair_and_runs(demo_scene, tmp_path, capsys):
    from dcplan.dataset import sample_uniform
    from dcplan.models import FastronFK
    from dcplan.problems import make_problems

    problems = tmp_path / "p.json"
    make_problems(demo_scene, 2, seed=5, solve_time=10.0).save(problems)
    model = tmp_path / "f.safetensors"
    FastronFK(demo_scene, beta=1.0).fit(sample_uniform(demo_scene, 1500, seed=1, workers=1)).save(model)
    out = tmp_path / "b"
    assert main(["bench", "plan", "--scene", "demo", "--problems", str(problems), "--checkers", str(model),
                 "--thresholds=-0.5,0.5", "--no-repair", "--runs", "2", "--time", "3", "-o", str(out)]) == 0
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    names = {"fastron-f@-0.5", "fastron-f@0.5"}
    assert {r["checker"] for r in rows} == names and len(rows) == 2 * 2 * 2  # thresholds x problems x runs
    assert {(r["problem"], r["run"]) for r in rows} == {(p, k) for p in ("0", "1") for k in ("0", "1")}
    assert {float(r["threshold"]) for r in rows} == {-0.5, 0.5}
    # --no-repair: nothing repaired, so a run succeeds only when its raw path is valid under ground truth
    assert not any(r["repaired"] == "True" for r in rows)
    assert all(r["success"] == r["gt_valid"] for r in rows)
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert {s["checker"] for s in summary} == names and all(s["runs"] == 4 for s in summary)
    printed = capsys.readouterr().out
    assert "fastron-f@-0.5" in printed and "8 runs" in printed


def test_train_and_eval_fastron_from_the_cli(demo_scene, tmp_path, capsys):
    """The README's Fastron FK command line: several data files, --set gamma/beta; the model file loads
    and beats the held-out majority class."""
    from dcplan.dataset import sample_uniform
    from dcplan.metrics import majority_accuracy
    from dcplan.models import FastronFK, load_model

    a, b, test = tmp_path / "a.npz", tmp_path / "b.npz", tmp_path / "t.npz"
    sample_uniform(demo_scene, 1000, seed=1, workers=1).save(a)
    sample_uniform(demo_scene, 1000, seed=2, workers=1).save(b)
    held = sample_uniform(demo_scene, 600, seed=3, workers=1)
    held.save(test)
    out = tmp_path / "fastron.safetensors"
    assert main(["train", "--data", str(a), str(b), "--model", "fastron", "--set", "gamma=10", "--set", "beta=1",
                 "--quiet", "-o", str(out)]) == 0
    assert "fastron on demo (2000 samples)" in capsys.readouterr().out
    m = load_model(out, demo_scene)
    assert isinstance(m, FastronFK) and m.hp.gamma == 10 and m.hp.beta == 1
    assert main(["eval", "--model", str(out), "--data", str(test), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["n"] == 600 and res["accuracy"] >= majority_accuracy(held.collides) + 0.03, res
