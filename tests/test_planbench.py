"""Problem sets and the planning benchmark: outputs, OMPL's statistics script, verified paths re-checked."""

from __future__ import annotations

import csv
import json
import sqlite3
import subprocess

import numpy as np
import pytest

from dcplan.cli import main
from dcplan.dataset import sample_uniform
from dcplan.groundtruth import GroundTruth
from dcplan.planbench import CheckerEntry, run_plan_benchmark
from dcplan.planning import JointSpace, straight_line_collides
from dcplan.problems import ProblemError, load_problems, make_problems
from independent_recheck import recheck


@pytest.fixture(scope="module")
def demo_problems(demo_scene, tmp_path_factory):
    ps = make_problems(demo_scene, 3, seed=5, solve_time=10.0)
    path = tmp_path_factory.mktemp("problems") / "p.json"
    ps.save(path)
    return path


def test_problem_set_properties(demo_scene, demo_problems):
    ps = load_problems(demo_problems, demo_scene)
    assert len(ps) == 3 and ps.starts.shape == (3, demo_scene.dof)
    gt = GroundTruth(demo_scene)
    assert not gt.check(ps.starts).any() and not gt.check(ps.goals).any()
    res = JointSpace(demo_scene).resolution
    assert all(straight_line_collides(demo_scene, gt, a, b, res) for a, b in zip(ps.starts, ps.goals))
    assert all(t < 10.0 for t in ps.gt_plan_seconds)


def test_problem_file_errors(demo_problems, pareto0, tmp_path):
    with pytest.raises(ProblemError, match="not for scene 'paper/pareto-0'"):
        load_problems(demo_problems, pareto0)
    with pytest.raises(ProblemError, match="no such problem file"):
        load_problems(tmp_path / "none.json")
    (tmp_path / "x.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ProblemError, match="not a dcplan problem file"):
        load_problems(tmp_path / "x.json")


def _independent_recheck(scene, waypoints: np.ndarray, resolution: float) -> bool:
    """Consistent with a verification at ``resolution``: re-checked 4x finer on its own grid
    (:mod:`independent_recheck`), every colliding stretch found is narrower than the verification spacing."""
    gt = GroundTruth(scene)
    try:
        return recheck(waypoints, gt, resolution).consistent
    finally:
        gt.close()


@pytest.mark.slow
def test_benchmark_outputs_and_verified_paths(demo_scene, demo_problems, tmp_path):
    from dcplan.models import train_model

    model = train_model("deepcollide", demo_scene, sample_uniform(demo_scene, 3000, seed=1, workers=2),
                        {"epochs": 8, "width": 64, "L": 4, "seed": 0})
    ps = load_problems(demo_problems, demo_scene)
    entries = [CheckerEntry("groundtruth", GroundTruth(demo_scene)), CheckerEntry("dc", model),
               CheckerEntry("dc@0.5", model, 0.5)]
    out = tmp_path / "bench"
    rows = run_plan_benchmark(demo_scene, ps, entries, ["RRTConnect", "PRM"], runs=1, time=5.0, out_dir=out,
                              progress=False)
    assert len(rows) == 3 * 2 * 3
    for name in ("runs.csv", "paths.jsonl", "summary.md", "summary.json", "success.png", "times.png"):
        assert (out / name).stat().st_size > 0, name
    with open(out / "runs.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 18
    summary = json.loads((out / "summary.json").read_text())["summary"]
    assert {(s["checker"], s["preset"]) for s in summary} == {(c, p) for c in ("groundtruth", "dc", "dc@0.5") for p in ("RRTConnect", "PRM")}
    gt_rows = [r for r in rows if r["checker"] == "groundtruth"]
    assert all(r["found"] and r["success"] for r in gt_rows)
    # Every path reported as verified is collision-free under an independent dense re-check.
    verified = [json.loads(line) for line in (out / "paths.jsonl").read_text().splitlines()]
    verified = [p for p in verified if p["verified"]]
    assert len(verified) >= 6
    for p in verified:
        assert _independent_recheck(demo_scene, np.array(p["waypoints"]), p["resolution_rad"]), (p["checker"], p["problem"])
    # OMPL's own statistics script reads our logs into Planner Arena's database.
    db = tmp_path / "bench.db"
    logs = sorted(str(p) for p in (out / "ompl").glob("*.log"))
    assert len(logs) == 3
    subprocess.run(["ompl_benchmark_statistics", *logs, "-d", str(db)], check=True, capture_output=True)
    con = sqlite3.connect(db)
    got = dict(con.execute("SELECT p.name, count(*) FROM runs r JOIN plannerConfigs p ON r.plannerid = p.id GROUP BY p.name"))
    assert got == {f"{c}/{p}": 3 for c in ("groundtruth", "dc", "dc@0.5") for p in ("RRTConnect", "PRM")}
    assert con.execute("SELECT count(*) FROM experiments").fetchone()[0] == 3


def test_cli_problems_and_bench(demo_problems, tmp_path, capsys):
    assert main(["bench", "plan", "--scene", "demo", "--problems", str(demo_problems), "--checkers", "groundtruth",
                 "--presets", "RRTConnect", "--time", "5", "-o", str(tmp_path / "b")]) == 0
    assert "| groundtruth | RRTConnect | 3 | 100 |" in capsys.readouterr().out
    assert main(["bench", "plan", "--scene", "paper/pareto-0", "--problems", str(demo_problems), "-o", str(tmp_path / "c")]) == 2
    assert "not for scene 'paper/pareto-0'" in capsys.readouterr().err
