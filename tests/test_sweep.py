"""Sweeps: spec validation, identical rows on the local pool and on Ray, resume after a kill, report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from dcplan.sweep import load_spec, run_sweep
from dcplan.sweep.report import make_report
from dcplan.sweep.runner import read_rows
from dcplan.sweep.spec import SpecError
from dcplan.sweep.task import TIMING_FIELDS

TINY = {
    "name": "tiny",
    "description": "two DeepCollide settings and one Fastron FK setting on the demo scene",
    "axis": "train_size",
    "threads": 1,
    "workers": 2,
    "profiles": {
        "quick": {
            "scenes": ["demo"],
            "train_sizes": [300, 600],
            "test_size": 200,
            "models": {
                "deepcollide": {"L": [2], "width": [16], "epochs": [2], "sigma": [1, 2]},
                "fastron": {"gamma": [10], "beta": [100], "max_support_points": [200], "max_updates": [300]},
            },
        },
        "full": {},
    },
}


@pytest.fixture()
def tiny_spec(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("DCPLAN_CACHE", str(tmp_path / "cache"))
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def _stable(rows: list[dict]) -> dict[str, dict]:
    return {r["task"]: {k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows}


def test_shipped_specs_expand():
    root = Path(__file__).resolve().parent.parent / "benchmarks" / "sweeps"
    # dof and density quick: DeepCollide, Fastron FK (3 and 1 settings) and deepcollide-plus per scene
    expected = {"dof": 6 * 5, "density": 12 * 3, "sample_size": 4 + 3, "pareto": 8}
    for name, n in expected.items():
        spec = load_spec(root / f"{name}.yaml", "quick")
        assert len(spec.tasks()) == n, name
        assert len({t.id for t in spec.tasks()}) == n
    full = load_spec(root / "pareto.yaml", "full")
    assert len(full.tasks()) == 3 * (27 + 54)
    assert len(load_spec(root / "dof.yaml", "full").scenes) == 18


def test_bad_specs(tmp_path, tiny_spec):
    def bad(mutate, match):
        data = json.loads(json.dumps(TINY))
        mutate(data)
        p = tmp_path / "bad.yaml"
        p.write_text(yaml.safe_dump(data))
        with pytest.raises(SpecError, match=match):
            load_spec(p, "quick")

    bad(lambda d: d.update(colour=1), r"bad.yaml: colour: unknown key")
    bad(lambda d: d["profiles"]["quick"].update(scenes=["paper/nothing-*"]), r"scenes\[0\]: pattern 'paper/nothing-\*' matches no")
    bad(lambda d: d["profiles"]["quick"]["models"].update(svm={}), r"models.svm: unknown model kind")
    bad(lambda d: d["profiles"]["quick"]["models"]["deepcollide"].update(depth=[3]), r"models.deepcollide.depth")
    bad(lambda d: d["profiles"]["quick"].update(train_sizes=[-5]), r"train_sizes\[0\]: expected an integer in \[10, ")
    with pytest.raises(SpecError, match="no profile 'huge'"):
        load_spec(tiny_spec, "huge")


@pytest.mark.slow
def test_local_and_ray_give_the_same_rows(tiny_spec, tmp_path):
    spec = load_spec(tiny_spec, "quick")
    local = run_sweep(spec, tmp_path / "local", executor="local", progress=False)
    ray_rows = run_sweep(spec, tmp_path / "ray", executor="ray", progress=False)
    assert len(local) == len(spec.tasks()) == 2 * 3
    assert {r["executor"] for r in local} == {"local"} and {r["executor"] for r in ray_rows} == {"ray"}
    assert _stable(local) == _stable(ray_rows)
    report = make_report(tmp_path / "local")
    text = report.read_text()
    assert "| deepcollide | 300 |" in text and "| fastron | 600 |" in text
    assert all(0 <= r["validation_accuracy"] <= 1 and 0 <= r["heldout_accuracy"] <= 1 for r in local)
    assert "highest accuracy on the first half of each test set (validation)" in text
    from dcplan.cli import main

    (tmp_path / "local" / "REPORT.md").unlink()
    assert main(["report", str(tmp_path / "local")]) == 0  # the command line writes the same report
    assert (tmp_path / "local" / "REPORT.md").read_text() == text
    assert (tmp_path / "local" / "train_size.png").stat().st_size > 1000


@pytest.mark.slow
def test_killed_sweep_resumes_without_redoing(tiny_spec, tmp_path):
    data = yaml.safe_load(tiny_spec.read_text())
    data["workers"] = 1
    data["profiles"]["quick"]["models"]["deepcollide"]["epochs"] = [6]
    tiny_spec.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "dcplan.cli", "sweep", str(tiny_spec), "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True, env=os.environ.copy())
    deadline = time.time() + 240
    while time.time() < deadline and len(read_rows(out)) < 1:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = read_rows(out)
    assert 1 <= len(first) < 6, len(first)  # killed halfway
    r = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy(), timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"resuming: {len(first)} of 6 tasks already finished" in r.stderr
    final = read_rows(out)
    assert len(final) == 6 and len({row["task"] for row in final}) == 6
    assert final[: len(first)] == first  # finished rows kept as they were, not redone


@pytest.mark.slow
def test_sweep_on_a_running_ray_cluster_by_address(tiny_spec, tmp_path):
    """``dcplan sweep --executor ray --address HOST:PORT`` connects to an existing cluster (started here for
    the test, stopped after it) and runs every task there. (That it does not start an instance of its own
    is not observable here without Ray's dashboard; an address nothing listens on makes Ray wait for
    minutes rather than fail, so that is not tested either.)"""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="ERROR")
    try:
        address = ray.get_runtime_context().gcs_address
        out = tmp_path / "by-address"
        r = subprocess.run([sys.executable, "-m", "dcplan", "sweep", str(tiny_spec), "--profile", "quick", "--executor",
                            "ray", "--address", address, "-o", str(out)], capture_output=True, text=True, timeout=900,
                           env={**os.environ})
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        rows = read_rows(out)
        assert len(rows) == len(load_spec(tiny_spec, "quick").tasks()) and {x["executor"] for x in rows} == {"ray"}
        assert {x["task"] for x in rows} == {t.id for t in load_spec(tiny_spec, "quick").tasks()}
    finally:
        ray.shutdown()
