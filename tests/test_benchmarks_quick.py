"""Every benchmark program's ``--quick`` mode runs (so none can rot unseen) and writes outputs that are
internally consistent. Timings are not checked: a quick run's sizes are too small to mean anything.

The benchmarks are found by listing ``benchmarks/*.py`` (``publish.py``, which runs them, aside), so a
new benchmark is run here as soon as it exists; one without ``--quick`` fails, named. Each runs as
its own process, as a user would, with an empty model and dataset cache (``$DCPLAN_CACHE``), so it
labels and trains its own tiny models, as on CI.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if p.name != "publish.py")


def output_flag(script: Path) -> str:
    """The benchmark's output-folder option: ``--out`` or ``-o``/``--output``."""
    text = script.read_text(encoding="utf-8")
    return "--out" if '"--out"' in text else "--output"


def run_quick(script: Path, out: Path, cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "DCPLAN_CACHE": str(cache), "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, str(script), "--quick", output_flag(script), str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)


def _json(out: Path, name: str) -> Any:
    return json.loads((out / name).read_text())


def check_groundtruth_kinematics(out: Path) -> None:
    r = _json(out, "result.json")
    assert r["settings"]["quick"] and r["scene"] == "demo"
    assert r["fk_max_error_m"] < 1e-9  # our FK agrees with PyBullet's
    assert math.isclose(r["fk_speedup"], r["fk_pybullet_loop_us"] / r["fk_batched_us"], rel_tol=1e-9)
    assert f"**{r['fk_speedup']:.0f}x**" in (out / "result.md").read_text()


def check_exploration_reuse(out: Path) -> None:
    r = _json(out, "result.json")
    (scene,) = r["results"]
    budget = r["settings"]["budget"]
    arms = scene["arms"]
    assert set(arms) == {"a_uniform", "b_harvest_plus_uniform", "c_harvest_only"}
    assert arms["a_uniform"]["train_size"] == arms["b_harvest_plus_uniform"]["train_size"] == budget
    assert arms["c_harvest_only"]["train_size"] <= budget and scene["harvest_in_b"] <= budget // 2
    for a in arms.values():
        p = a["planning"]
        assert p["problems"] == r["settings"]["problems"]
        assert p["success_no_repair"] <= p["found"] and p["success_no_repair"] <= p["success_after_repair"]
        assert 0 <= a["uniform_test"]["accuracy"] <= 1
    md = (out / "result.md").read_text()
    assert all(f"| {scene['scene']} | {k} | {a['train_size']} |" in md for k, a in arms.items())


def check_planning_success(out: Path) -> None:
    r = _json(out, "summary.json")
    s, n = r["summary"], r["settings"]["problems"]
    assert r["settings"]["quick"] and set(s) == {f"{c}/RRTConnect" for c in ("groundtruth", "deepcollide", "fastron")}
    for a in s.values():
        assert a["runs"] == n and a["success_no_repair"] <= a["found_rate"] and a["success_no_repair"] <= a["success_rate"]
    assert set(r["safety_knob"]) == {"deepcollide@0", "deepcollide@1"}
    md = (out / "summary.md").read_text()
    assert "beta 100" in md and "| groundtruth/RRTConnect |" in md and "1.00x |" in md


def check_checker_cost(out: Path) -> None:
    r = _json(out, "checker_cost.json")
    rows = r["rows"]
    assert r["meta"]["quick"] and {"groundtruth", "deepcollide", "deepcollide-fast", "fastron"} <= set(rows)
    g = rows["groundtruth"]
    assert g["rrtconnect_speedup_vs_gt"] == g["certified_speedup_vs_gt"] == 1.0
    for name, row in rows.items():
        rc = row["rrtconnect"]
        assert rc["valid_under_ground_truth"] <= rc["solved"] <= rc["pairs"] and rc["certified"] <= rc["solved"], name
        assert math.isclose(row["certified_speedup_vs_gt"],
                            g["rrtconnect"]["certified_median_s"] / rc["certified_median_s"], rel_tol=1e-9)
    md = (out / "checker_cost.md").read_text()
    assert "speed-up vs GT, planning only" in md and "speed-up vs GT, certified" in md and "beta 1 here" in md


def check_query_stream(out: Path) -> None:
    r = _json(out, "summary.json")
    assert r["meta"]["quick"] and (out / "queries.csv").stat().st_size > 0
    assert {"groundtruth", "roadmap", "lazyprm"} <= set(r["overall"])
    m = r["meta"]
    if m["break_even_gt_us_per_check"] is not None and m["third_gt_us_per_check"] is not None:
        assert m["third_gt_us_per_check"] >= m["break_even_gt_us_per_check"]  # 1/3 of the time needs a dearer check


def check_stream_finetune(out: Path) -> None:
    r = _json(out, "summary.json")
    assert r["meta"]["quick"] and r["scenes"]
    for row in r["scenes"]:
        assert 0 < row["harvest_used"] <= row["recorded_first_half"]
        assert row["second_half_original"]["queries"] == row["second_half_finetuned"]["queries"] == row["queries"] // 2
        for which in ("original", "finetuned"):
            v = row["visited_second_half"][which]
            assert v["of"] == row["visited_second_half"]["states"] and 0 <= v["says_free"] <= v["of"]
            p = v["p_collides_given_free"]
            assert math.isnan(p) or 0.0 <= p <= 1.0


#: Consistency checks by benchmark; a benchmark without one is checked for written Markdown and JSON.
CHECKS: dict[str, Callable[[Path], None]] = {
    "groundtruth_kinematics": check_groundtruth_kinematics,
    "exploration_reuse": check_exploration_reuse,
    "planning_success": check_planning_success,
    "checker_cost": check_checker_cost,
    "query_stream": check_query_stream,
    "stream_finetune": check_stream_finetune,
}


@pytest.mark.slow
@pytest.mark.parametrize("script", BENCHMARKS, ids=[p.stem for p in BENCHMARKS])
def test_quick_mode_runs_and_writes_consistent_outputs(script, tmp_path):
    assert "--quick" in script.read_text(encoding="utf-8"), f"benchmarks/{script.name} has no --quick mode"
    out = tmp_path / "out"
    r = run_quick(script, out, tmp_path / "cache")
    assert r.returncode == 0, f"benchmarks/{script.name} --quick exited {r.returncode}:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    written = [p for p in out.rglob("*") if p.is_file()]
    mds, jsons = [p for p in written if p.suffix == ".md"], [p for p in written if p.suffix == ".json"]
    assert mds and jsons, f"benchmarks/{script.name} --quick wrote {sorted(p.name for p in written)}"
    for p in jsons:
        json.loads(p.read_text())  # every JSON output parses
    assert all(p.stat().st_size > 0 for p in mds)
    CHECKS.get(script.stem, lambda _: None)(out)


def test_planning_success_refuses_bad_train_and_model_before_any_work(tmp_path, capsys):
    from benchmark_module import load_benchmark

    bench = load_benchmark("planning_success")
    out = tmp_path / "out"
    for argv, flag in ((["--train", "0"], "--train"), (["--train", "99999999999"], "--train"),
                       (["--model", "deepcollide-plus"], "--model"), (["--model", "svm", "--certify", "roadmap"], "--model")):
        with pytest.raises(SystemExit) as exc:
            bench.main([*argv, "--out", str(out)])
        assert exc.value.code == 2 and flag in capsys.readouterr().err
    assert not out.exists()
