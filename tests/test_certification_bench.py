"""benchmarks/certification.py --quick writes its outputs and they agree with each other (not timings)."""

from __future__ import annotations

import json

from benchmark_module import load_benchmark


def test_quick_run_outputs_are_consistent(tmp_path):
    out = tmp_path / "out"
    result = load_benchmark("certification").main(["--quick", "--out", str(out)])
    data = json.loads((out / "certification.json").read_text())
    md = (out / "certification.md").read_text()
    assert data["summary"] == json.loads(json.dumps(result["summary"]))
    rows, summary = data["rows"], data["summary"]
    assert data["meta"]["quick"] and summary["paths"] == len(rows) >= 1
    for m in ("exact", "discrete 1/4", "discrete 1/16"):
        valid = [r for r in rows if r[m]["valid"]]
        assert summary[m]["valid"] == len(valid)
        assert summary[m]["valid_but_rejected_at_1_64"] == sum(not r["reference 1/64"]["valid"] for r in valid)
        assert all(r[m]["states"] > 0 and r[m]["seconds"] > 0 for r in rows)
        assert f"| all | {m} | {len(valid)}/{len(rows)} |" in md
    for r in rows:
        # a finer discrete check visits more states; the reference the most
        assert r["discrete 1/4"]["states"] < r["discrete 1/16"]["states"] < r["reference 1/64"]["states"]
        assert r["exact"]["verdict"] in ("certified", "colliding", "uncertifiable")
        assert r["exact"]["valid"] == (r["exact"]["verdict"] == "certified")
        if r["exact"]["valid"]:  # the target: a certified path survives the 1/64 check
            assert r["reference 1/64"]["valid"]
    assert sum(summary["exact"]["verdicts"].values()) == len(rows)
    assert "Median per-path cost ratio exact / discrete 1/4" in md
