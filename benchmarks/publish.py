"""Run every benchmark and sweep, and publish their tables and figures as ``docs/RESULTS.md``.

One command regenerates the results page::

    python benchmarks/publish.py --profile quick     # every benchmark's --quick mode, the sweeps' quick profiles
    python benchmarks/publish.py --profile full      # the full runs (hours on 2 cores)
    python benchmarks/publish.py --profile quick --parts checker_cost,sweep-dof   # only these parts; the
                                                  # page keeps the other parts' sections from its last run

The parts are found, not listed: every ``benchmarks/*.py`` (this file aside), run as its own process
with ``--quick`` under the quick profile, and every sweep spec ``benchmarks/sweeps/*.yaml``, run with
``dcplan sweep SPEC --profile PROFILE`` and drawn with ``dcplan report``. Raw outputs go to
``--work`` (default ``results/publish/PROFILE``, git-ignored); each part's Markdown (its top-level
``*.md`` files) is copied into ``docs/RESULTS.md`` under its own heading, with the command that
regenerates it, its wall time and exit status, and its PNG figures are copied to
``docs/figures/PART-NAME.png`` (links rewritten). The page starts with the machine, the date, the
commit and the total wall time. A part that fails is reported as failed (with the end of its
output) and the page is still written; the exit status is 1 when any part failed. Every file is
written atomically (``dcplan.files``).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from dcplan.files import atomic_write_bytes, atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"
SWEEPS = BENCHMARKS / "sweeps"

#: The paper's own figures, quoted beside ours (facts: the paper tabulates only the Pareto point).
PAPER_NOTE = (
    "The paper (DeepCollide, recommended L=12, beta=1, sigma=1, 3 arms / 25 obstacles, 30k/5k samples) reports "
    "accuracy 88.0 %, TPR 90.1 %, TNR 82.5 %, 81 us per inference (CPU, batch 5,000, FK excluded) and 18.8 s "
    "training on an RTX 2080 Ti; its DoF, density and sample-size results are plots without tabulated values. "
    "Each sweep report below prints the paper's numbers beside ours; the Pareto figure marks the paper's point."
)


@dataclass
class Part:
    """One section of the page: a benchmark program or a sweep."""

    name: str
    commands: list[list[str]]
    out: Path
    seconds: float = 0.0
    returncode: int | None = None
    tail: str = ""
    markdown: list[Path] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)

    @property
    def shown(self) -> str:
        """The command a user types to regenerate this part (paths relative to the repository)."""
        return " && ".join(" ".join(_rel(a) for a in cmd) for cmd in self.commands)


def _rel(arg: str) -> str:
    if arg == sys.executable:
        return "python"
    try:
        return str(Path(arg).relative_to(ROOT))
    except ValueError:
        return arg


def output_flag(script: Path) -> str:
    """A benchmark's output-folder option: ``--out`` or ``-o``/``--output``."""
    return "--out" if '"--out"' in script.read_text(encoding="utf-8") else "--output"


def discover(profile: str, work: Path) -> list[Part]:
    """Every benchmark program and every sweep spec, as parts to run."""
    parts = []
    for script in sorted(BENCHMARKS.glob("*.py")):
        if script.name == Path(__file__).name:
            continue
        out = work / script.stem
        cmd = [sys.executable, str(script), *(["--quick"] if profile == "quick" else []), output_flag(script), str(out)]
        parts.append(Part(script.stem, [cmd], out))
    for spec in sorted(SWEEPS.glob("*.yaml")):
        out = work / f"sweep-{spec.stem}"
        parts.append(Part(f"sweep-{spec.stem}", [
            [sys.executable, "-m", "dcplan", "sweep", str(spec), "--profile", profile, "-o", str(out)],
            [sys.executable, "-m", "dcplan", "report", str(out)],
        ], out))
    return parts


def run(part: Part, timeout: float) -> None:
    """Run a part's commands in order (stopping at the first failure); time them; find its outputs."""
    t0 = time.perf_counter()
    part.returncode, lines = 0, []
    for cmd in part.commands:
        print(f"[{part.name}] {' '.join(_rel(a) for a in cmd)}", flush=True)
        try:
            r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
            part.returncode = r.returncode
            lines += (r.stdout + r.stderr).splitlines()
        except subprocess.TimeoutExpired:
            part.returncode, lines = 124, lines + [f"timed out after {timeout:.0f} s"]
        if part.returncode != 0:
            break
    part.seconds = time.perf_counter() - t0
    part.tail = "\n".join(lines[-25:])
    if part.out.is_dir():
        part.markdown = sorted(part.out.glob("*.md"))
        part.figures = sorted(part.out.rglob("*.png"))
    print(f"[{part.name}] exit {part.returncode} in {part.seconds:.0f} s; {len(part.markdown)} Markdown, "
          f"{len(part.figures)} figures", flush=True)


def _figure_name(part: Part, png: Path) -> str:
    rel = png.relative_to(part.out).as_posix().replace("/", "-")
    return f"{part.name}-{rel}"


def _section(part: Part, docs: Path, stamp: str = "") -> list[str]:
    """The part's Markdown, headings moved two levels down and figure links pointing into docs/figures;
    ``stamp`` (date and commit) says when it ran, so that a section kept by a later ``--parts`` run
    still carries its own."""
    status = "ok" if part.returncode == 0 else f"FAILED (exit {part.returncode})"
    lines = [f"## {part.name}", "", f"Regenerate: `{part.shown}`", "",
             f"Wall time {part.seconds:.0f} s; {status}{'; ' + stamp if stamp else ''}.", ""]
    if part.returncode != 0:
        lines += ["```", part.tail, "```", ""]
    names = {png.relative_to(part.out).as_posix(): _figure_name(part, png) for png in part.figures}
    linked = set()
    for md in part.markdown:
        text = md.read_text(encoding="utf-8")
        text = re.sub(r"^(#+) ", lambda m: "#" * min(len(m.group(1)) + 2, 6) + " ", text, flags=re.M)

        def link(m: re.Match) -> str:
            target = names.get(m.group(2))
            if target is None:
                return m.group(0)
            linked.add(m.group(2))
            return f"![{m.group(1)}](figures/{target})"

        lines += [re.sub(r"!\[([^\]]*)\]\(([^)\s]+)\)", link, text).rstrip(), ""]
    rest = [k for k in names if k not in linked]
    if rest:
        lines += ["Figures:", "", *[f"![{k}](figures/{names[k]})" for k in rest], ""]
    for old in (docs / "figures").glob(f"{part.name}-*.png"):  # a figure the part no longer draws goes
        if old.name not in names.values():
            old.unlink()
    for png in part.figures:
        atomic_write_bytes(docs / "figures" / _figure_name(part, png), png.read_bytes())
    return lines


def _commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + (" with uncommitted changes" if dirty else "")


def _machine() -> str:
    import numpy
    import torch

    cpu = platform.processor() or platform.machine()
    return (f"{platform.platform()}, {cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"torch {torch.__version__}, numpy {numpy.__version__}; load average at the end "
            f"{tuple(round(x, 1) for x in os.getloadavg())}")


def previous(path: Path, names: list[str]) -> dict[str, tuple[str, list[str]]]:
    """From an existing page: each part's summary-table row and section, by part name (``--parts``
    keeps the parts it does not run)."""
    if not path.is_file():
        return {}
    text = path.read_text(encoding="utf-8")
    out = {}
    for name in names:
        row = next((ln for ln in text.splitlines() if ln.startswith(f"| [{name}](#{name}) |")), None)
        m = re.search(rf"^## {re.escape(name)}\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
        if row and m:
            out[name] = (row, [f"## {name}", *m.group(1).rstrip().splitlines(), ""])
    return out


def page(parts: list[Part], profile: str, started: datetime.datetime, seconds: float, argv: list[str], docs: Path,
         left_out: list[str] = (), kept: dict[str, tuple[str, list[str]]] | None = None,
         order: list[str] | None = None) -> str:
    kept = kept or {}
    ran = {p.name: p for p in parts}
    order = order or [p.name for p in parts]
    stamp = f"ran {started.strftime('%Y-%m-%d %H:%M UTC')} at commit {_commit()}"
    lines = [
        "# dcplan results",
        "",
        f"Generated by `python benchmarks/publish.py {' '.join(argv)}`".rstrip() + " (do not edit by hand).",
        "",
        f"- profile: **{profile}**" + (" (every benchmark's `--quick` smoke run and the sweeps' quick profiles: "
                                         "small sizes, so read the numbers as a check that everything runs, "
                                         "not as measurements)" if profile == "quick" else ""),
        f"- date: {started.strftime('%Y-%m-%d %H:%M UTC')}",
        f"- commit: {_commit()}",
        f"- machine: {_machine()}",
        f"- total wall time: {seconds:.0f} s",
        *([f"- kept from the previous page (not run this time; each section says when it ran): {', '.join(kept)}"]
          if kept else []),
        *([f"- left out of this run (`--parts`): {', '.join(left_out)}; regenerate the whole page to include them"]
          if left_out else []),
        "",
        PAPER_NOTE,
        "",
        "| part | wall time (s) | status | regenerate |",
        "|---|---:|---|---|",
        *[f"| [{p.name}](#{p.name}) | {p.seconds:.0f} | {'ok' if p.returncode == 0 else f'FAILED ({p.returncode})'} "
          f"| `{p.shown}` |" if (p := ran.get(n)) else kept[n][0] for n in order if n in ran or n in kept],
        "",
    ]
    for n in order:
        if n in ran:
            lines += _section(ran[n], docs, stamp)
        elif n in kept:
            lines += kept[n][1]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", choices=["quick", "full"], default="quick", help="quick (default) or full")
    ap.add_argument("--parts", default=None, metavar="A,B,...", help="only these parts (benchmark stems, sweep-NAME)")
    ap.add_argument("--timeout", type=float, default=6 * 3600, help="seconds per command (default 6 h)")
    ap.add_argument("--work", type=Path, default=None, help="raw outputs (default results/publish/PROFILE)")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs", help="where RESULTS.md and figures/ go (default docs/)")
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else argv
    work = args.work or ROOT / "results" / "publish" / args.profile
    parts = discover(args.profile, work.resolve())
    every = [p.name for p in parts]
    if args.parts:
        want = [p.strip() for p in args.parts.split(",") if p.strip()]
        unknown = sorted(set(want) - {p.name for p in parts})
        if unknown:
            ap.error(f"--parts: unknown {', '.join(unknown)}; expected some of {', '.join(p.name for p in parts)}")
        parts = [p for p in parts if p.name in want]
    started = datetime.datetime.now(datetime.timezone.utc)
    t0 = time.perf_counter()
    for p in parts:
        run(p, args.timeout)
    run_names = {p.name for p in parts}
    kept = previous(args.docs / "RESULTS.md", [n for n in every if n not in run_names]) if args.parts else {}
    text = page(parts, args.profile, started, time.perf_counter() - t0, argv, args.docs,
                [n for n in every if n not in run_names and n not in kept], kept, every)
    atomic_write_text(args.docs / "RESULTS.md", text)
    failed = [p.name for p in parts if p.returncode != 0]
    print(f"wrote {args.docs / 'RESULTS.md'} ({len(parts)} parts, {time.perf_counter() - t0:.0f} s)"
          + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
