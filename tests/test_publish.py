"""benchmarks/publish.py: one command writes docs/RESULTS.md with the machine, date, commit, each part's
command and wall time, its Markdown, and its figures copied beside the page with the links rewritten."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from benchmark_module import load_benchmark

ROOT = Path(__file__).resolve().parents[1]


def test_every_benchmark_and_sweep_is_a_part(tmp_path):
    pub = load_benchmark("publish")
    names = {p.name for p in pub.discover("quick", tmp_path)}
    benchmarks = {p.stem for p in (ROOT / "benchmarks").glob("*.py")} - {"publish"}
    sweeps = {f"sweep-{p.stem}" for p in (ROOT / "benchmarks" / "sweeps").glob("*.yaml")}
    assert names == benchmarks | sweeps and {"checker_cost", "sweep-dof", "sweep-pareto"} <= names
    quick = {p.name: p for p in pub.discover("quick", tmp_path)}
    assert "--quick" in quick["checker_cost"].commands[0] and "--quick" not in pub.discover("full", tmp_path)[0].commands[0]
    assert quick["sweep-dof"].shown.startswith("python -m dcplan sweep benchmarks/sweeps/dof.yaml --profile quick")


def test_section_copies_figures_and_rewrites_links(tmp_path):
    pub = load_benchmark("publish")
    out, docs = tmp_path / "out", tmp_path / "docs"
    (out / "sub").mkdir(parents=True)
    (out / "REPORT.md").write_text("# A sweep\n\n## Table\n\n![dof.png](dof.png)\n")
    (out / "dof.png").write_bytes(b"\x89PNG one")
    (out / "sub" / "times.png").write_bytes(b"\x89PNG two")
    (docs / "figures").mkdir(parents=True)
    (docs / "figures" / "sweep-x-gone.png").write_bytes(b"old")
    part = pub.Part("sweep-x", [["python", "-m", "dcplan", "report", "out"]], out, seconds=12.0, returncode=0,
                    markdown=[out / "REPORT.md"], figures=[out / "dof.png", out / "sub" / "times.png"])
    text = "\n".join(pub._section(part, docs))
    assert "### A sweep" in text and "#### Table" in text  # headings moved under the part's
    assert "![dof.png](figures/sweep-x-dof.png)" in text and "![sub/times.png](figures/sweep-x-sub-times.png)" in text
    assert (docs / "figures" / "sweep-x-dof.png").read_bytes() == b"\x89PNG one"
    assert not (docs / "figures" / "sweep-x-gone.png").exists()  # a figure no longer drawn is removed
    assert "Regenerate: `python -m dcplan report out`" in text and "Wall time 12 s; ok." in text


def test_publish_one_part_end_to_end(tmp_path):
    docs, work = tmp_path / "docs", tmp_path / "work"
    env = {**os.environ, "DCPLAN_CACHE": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "publish.py"), "--profile", "quick", "--parts",
                        "groundtruth_kinematics", "--docs", str(docs), "--work", str(work)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    page = (docs / "RESULTS.md").read_text()
    assert "profile: **quick**" in page and "- commit: " in page and "- machine: " in page and f"{os.cpu_count()} cores" in page
    assert "## groundtruth_kinematics" in page and "python benchmarks/groundtruth_kinematics.py --quick --out" in page
    assert "### Ground truth and FK on demo" in page  # the benchmark's own table, one level down
    assert "| [groundtruth_kinematics](#groundtruth_kinematics) |" in page
    left_out = next(line for line in page.splitlines() if line.startswith("- left out of this run"))
    assert "sweep-dof" in left_out and "checker_cost" in left_out and "groundtruth_kinematics" not in left_out
    # a second --parts run keeps the first run's section (with its own date and commit) and adds its own
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "publish.py"), "--profile", "quick", "--parts",
                        "certification", "--docs", str(docs), "--work", str(work)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    merged = (docs / "RESULTS.md").read_text()
    first = page[page.index("## groundtruth_kinematics"):].split("\n## ")[0].rstrip()
    assert first in merged and "## certification" in merged and "kept from the previous page" in merged
    assert "| [groundtruth_kinematics](#groundtruth_kinematics) |" in merged and "| [certification](#certification) |" in merged
    assert merged.index("## certification") < merged.index("## groundtruth_kinematics")  # discovery order
    assert "; ran " in first and " at commit " in first
    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "publish.py"), "--parts", "nope", "--docs", str(docs)],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--parts: unknown nope" in r.stderr
