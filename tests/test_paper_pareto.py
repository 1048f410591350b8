"""benchmarks/paper_pareto.py --quick: its outputs are written and agree with each other, and a
rerun loads the cached models and says so (issue 13 item 5; timings are not checked)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    sys.path.insert(0, str(BENCH))
    import paper_pareto

    out = tmp_path_factory.mktemp("pp")
    mp = pytest.MonkeyPatch()
    mp.setenv("DCPLAN_CACHE", str(out / "cache"))
    try:
        assert paper_pareto.main(["--quick", "-o", str(out)]) == 0
        yield paper_pareto, out
    finally:
        mp.undo()


def test_quick_writes_consistent_outputs(quick):
    pp, out = quick
    for name in ("rows.csv", "rows.json", "summary.md", "summary.json", "pareto.png"):
        assert (out / name).stat().st_size > 0, name
    rows = json.loads((out / "rows.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    seeds = pp.QUICK["seeds"]
    # the paper's recipe once per seed, then plus, fast and Fastron once each, on the one scene
    assert [r["name"] for r in rows] == ["deepcollide"] * len(seeds) + ["deepcollide-plus", "deepcollide-fast",
                                                                       "deepcollide-fast-plus", "fastron"]
    assert [r["seed"] for r in rows[: len(seeds)]] == seeds
    ratio = pp.NAMED_SETTINGS["deepcollide-plus"][1] // 30000
    sizes = {r["name"]: r["n_train"] for r in rows}
    assert sizes["deepcollide-plus"] == sizes["deepcollide-fast-plus"] == ratio * pp.QUICK["n_train"]
    assert sizes["deepcollide"] == sizes["deepcollide-fast"] == sizes["fastron"] == pp.QUICK["n_train"]
    for r in rows:
        assert r["trained_now"] and Path(r["model_file"]).is_file()
        assert 0 <= r["accuracy"] <= 1 and r["n_test"] == pp.QUICK["n_test"]
        assert r["per_config_us"] > 0 and r["ompl_single_us"] > 0 and r["label_s"] > 0
    means = {m["name"]: m for m in summary["mean"]}
    recipe = [r["accuracy"] for r in rows if r["name"] == "deepcollide"]
    assert means["deepcollide"]["runs"] == len(seeds)
    assert means["deepcollide"]["accuracy"] == pytest.approx(np.mean(recipe))
    assert means["deepcollide"]["accuracy_std"] == pytest.approx(np.std(recipe))
    assert means["deepcollide-plus"]["budget_s"] == pytest.approx(
        means["deepcollide-plus"]["label_s"] + means["deepcollide-plus"]["train_s"])
    md = (out / "summary.md").read_text()
    assert f"{100 * means['deepcollide']['accuracy']:.2f} +- " in md and "*paper*" in md
    assert len(summary["targets"]) == sum(len(v) for v in pp.TARGETS.values())
    for line in summary["targets"]:
        assert line in md and ("NOT met (missed by" in line) != line.endswith(": met")
    assert md.count("trained now: `") == len(rows)


def test_quick_rerun_loads_the_cached_models_and_says_from_where(quick, monkeypatch):
    pp, out = quick
    monkeypatch.setenv("DCPLAN_CACHE", str(out / "cache"))
    again = out / "again"
    assert pp.main(["--quick", "--models", "deepcollide-fast", "-o", str(again)]) == 0
    (row,) = json.loads((again / "rows.json").read_text())
    first = next(r for r in json.loads((out / "rows.json").read_text()) if r["name"] == "deepcollide-fast")
    assert not row["trained_now"] and row["model_file"] == first["model_file"]
    assert row["accuracy"] == first["accuracy"] and row["train_s"] == first["train_s"]
    assert "loaded: `" in (again / "summary.md").read_text()
