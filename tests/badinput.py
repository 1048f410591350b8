"""The bad-input corpus's runner: a refused input is one line on stderr, exit 2, nothing written.

Each ``tests/test_bad_input*.py`` module holds a table of cases (one class of input each) and
calls :func:`refused` per case. The promise checked is the README's: ``dcplan`` refuses a bad
input with exactly one line on stderr that names the file, field or argument, exit status 2,
no traceback, and no output file created or changed.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from dcplan.cli import main


@dataclass
class Case:
    """One malformed input: ``argv`` for ``dcplan``, the words its error line must contain.

    ``outputs`` are paths the command must neither create nor change; ``files`` are written
    before the run (name relative to the test's folder -> bytes or text); in ``argv``,
    ``{tmp}`` is replaced by that folder. ``subprocess`` runs ``python -m dcplan`` instead of
    calling :func:`dcplan.cli.main` in-process (for signals, pipes and interpreter-level errors).
    """

    id: str
    argv: Sequence[str]
    names: Sequence[str]
    files: dict[str, bytes | str] = field(default_factory=dict)
    outputs: Sequence[str] = ()
    subprocess: bool = False


def _snapshot(paths: list[Path]) -> dict[Path, tuple[bool, bytes | None, int | None]]:
    out = {}
    for p in paths:
        if p.is_file():
            out[p] = (True, p.read_bytes(), p.stat().st_mode)
        else:
            out[p] = (p.exists(), None, None)
    return out


def refused(case: Case, tmp: Path) -> str:
    """Run ``case`` in ``tmp``; assert the promise; return the error line."""
    for name, content in case.files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, str):
            path.write_text(content)
        else:
            path.write_bytes(content)
    argv = [a.replace("{tmp}", str(tmp)) for a in case.argv]
    outputs = [Path(o.replace("{tmp}", str(tmp))) for o in case.outputs]
    before = _snapshot(outputs)
    listing = sorted(p.name for p in tmp.iterdir())
    if case.subprocess:
        proc = subprocess.run([sys.executable, "-m", "dcplan", *argv], capture_output=True, text=True,
                              cwd=tmp, timeout=600, env={**os.environ, "PYTHONWARNINGS": "ignore"})
        rc, err = proc.returncode, proc.stderr
    else:
        buf_out, buf_err = io.StringIO(), io.StringIO()
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            with contextlib.redirect_stdout(buf_out), contextlib.redirect_stderr(buf_err):
                try:
                    rc = main(argv)
                except SystemExit as exc:  # argparse
                    rc = exc.code if isinstance(exc.code, int) else 1
        finally:
            os.chdir(cwd)
        err = buf_err.getvalue()
    lines = [ln for ln in err.splitlines() if ln.strip() and "pybullet build time" not in ln]
    assert "Traceback" not in err, f"{case.id}: traceback\n{err}"
    assert rc == 2, f"{case.id}: exit status {rc}, stderr:\n{err}"
    assert len(lines) == 1, f"{case.id}: expected one line on stderr, got {len(lines)}:\n{err}"
    for word in case.names:
        assert word in lines[0], f"{case.id}: {word!r} not named in: {lines[0]}"
    assert _snapshot(outputs) == before, f"{case.id}: an output was created or changed"
    left = sorted(p.name for p in tmp.iterdir())
    assert left == listing, f"{case.id}: files left behind: {sorted(set(left) - set(listing))}"
    return lines[0]
