"""Bad-input corpus, outputs (issue 14 items 2b, 5, 6): output paths, atomic writes, the live
viewer's sockets, long paths in the viewer, SIGTERM and Ctrl-C during labelling.

Every bad output path (a folder where a file goes, a file where a folder goes, a folder that
cannot be created or written, a pipe, a symlink loop, two arguments naming one file, a harvest
target that is no dataset of the scene) is refused with one line naming the argument and the
path, exit 2, nothing created or changed, and *before any work*: each case replaces the first
piece of work its command would do with a function that fails the test if it is called.
"""

from __future__ import annotations

import io
import ipaddress
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from badinput import Case, refused
from dcplan.errors import OutputError
from dcplan.files import STALE_SECONDS, TMP_MARK, atomic_write_bytes, atomic_write_text, check_output
from dcplan.scene import load_scene

DEMO = load_scene("demo")


def _npz(scene_name: str = "demo", n: int = 40) -> bytes:
    """A dataset file of a shipped scene (random labels: the cases are refused before use)."""
    scene = DEMO if scene_name == "demo" else load_scene(scene_name)
    rng = np.random.default_rng(0)
    buf = io.BytesIO()
    np.savez(buf, q=rng.uniform(scene.lower, scene.upper, size=(n, scene.dof)), collides=rng.random(n) < 0.3,
             fingerprint=np.array(scene.fingerprint), scene=np.array(scene.name), source=np.array("uniform"),
             seed=np.array(0, dtype=np.int64))
    return buf.getvalue()


def _unwritable() -> str | None:
    """A folder nobody may create files in: ``{tmp}/ro`` (mode 0555) for a user, ``/sys`` for
    root (permissions do not stop root; sysfs does); None if neither works here."""
    if os.geteuid() != 0:
        return "{tmp}/ro"
    try:
        check_output("/sys/dcplan-probe.json", "-o")
    except OutputError:
        return "/sys"
    return None


RO = _unwritable()
DATA = _npz("demo", 5000)  # training on it would take long: the refusal must come first
PLAN = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random"]

#: Each command that writes, as (id, argv before the output, the output argument, the first piece
#: of its work, files it needs): the work is replaced by a function that fails the test if called.
FILE_OUTPUTS = [
    ("scene-generate", ["scene", "generate", "--arms", "1", "--obstacles", "2"], "-o", "dcplan.generator.generate", {}),
    ("data", ["data", "--scene", "demo", "-n", "50"], "-o", "dcplan.dataset.sample_uniform", {}),
    ("train", ["train", "--data", "{tmp}/d.npz", "--model", "deepcollide", "--quiet"], "-o",
     "dcplan.models.train_model", {"d.npz": DATA}),
    ("plan", PLAN, "-o", "dcplan.cli.load_checker", {}),
    ("plan-html", [*PLAN, "-o", "{tmp}/p.json"], "--html", "dcplan.cli.load_checker", {}),
    ("plan-harvest", [*PLAN, "-o", "{tmp}/p.json"], "--harvest", "dcplan.cli.load_checker", {}),
    ("plan-memory", [*PLAN, "--certify", "lazyprm", "-o", "{tmp}/p.json"], "--memory", "dcplan.cli.load_checker", {}),
    ("view-html", ["view", "--scene", "demo"], "--html", "dcplan.viz.draw", {}),
    ("problems", ["problems", "--scene", "demo", "-k", "1"], "-o", "dcplan.problems.make_problems", {}),
]
#: Commands whose output is a folder, with a file (or folder) they write in it; an id with a
#: ``+`` only adds the case of that inner file.
FOLDER_OUTPUTS = [
    ("demo", ["demo", "-n", "50"], "-o", "dcplan.demo.run_demo", "path.json"),
    ("demo+html", ["demo", "-n", "50"], "-o", "dcplan.demo.run_demo", "replay.html"),
    ("bench-plan", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/problems.json"], "-o",
     "dcplan.planbench.run_plan_benchmark", "runs.csv"),
    ("bench-plan+ompl", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/problems.json"], "-o",
     "dcplan.planbench.run_plan_benchmark", "ompl"),
    ("sweep", ["sweep", "{tmp}/spec.yaml"], "-o", "dcplan.sweep.run_sweep", "rows.jsonl"),
]


def _file_cases() -> list[tuple[Case, str]]:
    out = []
    for name, argv, arg, work, files in FILE_OUTPUTS:
        bad = {
            "is-a-folder": ("{tmp}/out", {"out/keep": "kept"}, ["is a folder"]),
            "in-a-file": ("{tmp}/f.txt/sub/out.x", {"f.txt": "a file"}, ["f.txt is a file, not a folder"]),
            "pipe": ("{tmp}/fifo", {}, ["not a regular file"]),
            "symlink-loop": ("{tmp}/loop", {}, ["cannot write there"]),
        }
        if RO is not None:
            bad["unwritable"] = (f"{RO}/out.x", {}, ["cannot write there"])
        for kind, (path, extra, words) in bad.items():
            outputs = [path, *(f"{{tmp}}/{k}" for k in extra)] + (["{tmp}/p.json"] if "{tmp}/p.json" in argv else [])
            out.append((Case(f"{name}:{kind}", [*argv, arg, path], [arg, path.replace("{tmp}/", ""), *words],
                             files={**files, **extra}, outputs=outputs), work))
    return out


def _folder_cases() -> list[tuple[Case, str]]:
    out = []
    for name, argv, arg, work, inside in FOLDER_OUTPUTS:
        bad = {
            "is-a-file": ("{tmp}/f.txt", {"f.txt": "a file"}, ["is a file; expected a folder"]),
            "in-a-file": ("{tmp}/f.txt/out", {"f.txt": "a file"}, ["f.txt is a file, not a folder"]),
            f"{inside}-is-a-file-or-folder": (
                "{tmp}/out",
                {f"out/{inside}": "a file"} if inside == "ompl" else {f"out/{inside}/keep": "kept"},
                [inside, "is a file" if inside == "ompl" else "is a folder"],
            ),
        }
        if RO is not None:
            bad["unwritable"] = (f"{RO}/out", {}, ["cannot write there"])
        for kind, (path, extra, words) in bad.items():
            if "+" in name and kind != f"{inside}-is-a-file-or-folder":
                continue  # the same as the command's own cases
            outputs = [path, *(f"{{tmp}}/{k}" for k in extra)]
            out.append((Case(f"{name}:{kind}", [*argv, arg, path], [arg, path.replace("{tmp}/", ""), *words],
                             files=extra, outputs=outputs), work))
    return out


OTHER = [
    (Case("plan:same-file-o-and-html", [*PLAN, "-o", "{tmp}/p.json", "--html", "{tmp}/p.json"],
          ["--html", "the same file as -o"], outputs=["{tmp}/p.json"]), "dcplan.cli.load_checker"),
    (Case("plan:same-file-o-and-harvest-via-link", [*PLAN, "-o", "{tmp}/p.json", "--harvest", "{tmp}/link.npz"],
          ["--harvest", "link.npz", "the same file as -o"], outputs=["{tmp}/p.json"]), "dcplan.cli.load_checker"),
    (Case("plan:harvest-of-another-scene", [*PLAN, "-o", "{tmp}/p.json", "--harvest", "{tmp}/h.npz"],
          ["--harvest", "h.npz", "paper/pareto-0"], files={"h.npz": _npz("paper/pareto-0", 20)},
          outputs=["{tmp}/p.json", "{tmp}/h.npz"]), "dcplan.cli.load_checker"),
    (Case("plan:harvest-not-a-dataset", [*PLAN, "-o", "{tmp}/p.json", "--harvest", "{tmp}/h.npz"],
          ["--harvest", "h.npz"], files={"h.npz": "not a dataset\n"}, outputs=["{tmp}/p.json", "{tmp}/h.npz"]),
     "dcplan.cli.load_checker"),
    (Case("data:newline-in-the-name-of-a-folder", ["data", "--scene", "demo", "-n", "50", "-o", "{tmp}/new\nline"],
          ["-o", "new\\nline'", "is a folder"], files={"new\nline/keep": "kept"}, outputs=["{tmp}/new\nline/keep"]),
     "dcplan.dataset.sample_uniform"),
    (Case("report:is-a-file", ["report", "{tmp}/f.txt"], ["DIR", "REPORT.md", "f.txt is a file, not a folder"],
          files={"f.txt": "a file"}, outputs=["{tmp}/f.txt"]), "dcplan.sweep.report.make_report"),
    (Case("report:REPORT.md-is-a-folder", ["report", "{tmp}/sw"], ["DIR", "REPORT.md", "is a folder"],
          files={"sw/REPORT.md/keep": "kept"}, outputs=["{tmp}/sw/REPORT.md/keep"]), "dcplan.sweep.report.make_report"),
]

CASES = _file_cases() + _folder_cases() + OTHER


def _prepare(case: Case, tmp: Path) -> None:
    """What a Case's ``files`` cannot make: a pipe, a symlink loop, a read-only folder, a link."""
    argv = " ".join(case.argv)
    if "{tmp}/fifo" in argv:
        os.mkfifo(tmp / "fifo")
    if "{tmp}/loop" in argv:
        (tmp / "loop").symlink_to(tmp / "loop")
    if "{tmp}/link.npz" in argv:
        (tmp / "link.npz").symlink_to(tmp / "p.json")
    if "{tmp}/ro" in argv:
        (tmp / "ro").mkdir(mode=0o555)


def _forbid(monkeypatch: pytest.MonkeyPatch, work: str) -> None:
    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"{work} ran: the output path was not checked before the work")

    monkeypatch.setattr(work, forbidden)


@pytest.mark.parametrize("case, work", CASES, ids=[c.id for c, _ in CASES])
def test_bad_output_path_is_refused_before_any_work(case: Case, work: str, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    _prepare(case, tmp_path)
    _forbid(monkeypatch, work)
    refused(case, tmp_path)


def test_corpus_covers_every_command_that_writes() -> None:
    commands = {c.id.split(":")[0] for c, _ in CASES}
    assert {"scene-generate", "data", "train", "plan", "plan-html", "plan-harvest", "plan-memory", "view-html",
            "problems", "demo", "bench-plan", "sweep", "report"} <= commands


# --------------------------------------------------------------------------- writes in order


def test_plan_writes_the_path_before_the_harvest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A harvest that fails after planning (here: forced) leaves the path file written."""
    from dcplan.cli import main
    from dcplan.errors import DatasetError

    def failing(*args: object, **kwargs: object) -> None:
        raise DatasetError("harvest failed")

    monkeypatch.setattr("dcplan.planning.harvest", failing)
    out = tmp_path / "p.json"
    rc = main([*PLAN, "--time", "2", "--harvest", str(tmp_path / "h.npz"), "-o", str(out)])
    assert rc == 2
    assert "waypoints" in json.loads(out.read_text()) and not (tmp_path / "h.npz").exists()


# --------------------------------------------------------------------------- atomic writes


def test_atomic_write_keeps_the_mode_new_files_get_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        new = tmp_path / "new.txt"
        atomic_write_text(new, "a")
        assert new.stat().st_mode & 0o777 == 0o644
        os.chmod(new, 0o640)
        atomic_write_text(new, "b")
        assert new.stat().st_mode & 0o777 == 0o640 and new.read_text() == "b"
    finally:
        os.umask(old)


def test_atomic_write_through_a_symlink_replaces_its_target(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "data.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real"]
    assert [p.name for p in (tmp_path / "real").iterdir()] == ["data.json"]


def test_stale_temporaries_of_a_killed_write_are_removed_fresh_ones_kept(tmp_path: Path) -> None:
    target = tmp_path / "big.npz"
    stale, fresh, other = (tmp_path / f".big.npz{TMP_MARK}dead", tmp_path / f".big.npz{TMP_MARK}busy",
                           tmp_path / f".other.npz{TMP_MARK}dead")
    for p in (stale, fresh, other):
        p.write_bytes(b"partial")
    past = time.time() - STALE_SECONDS - 60
    for p in (stale, other):
        os.utime(p, (past, past))
    atomic_write_bytes(target, b"whole")
    assert target.read_bytes() == b"whole"
    assert not stale.exists() and fresh.exists() and other.exists()  # another target's are its own


def test_a_temporary_killed_mid_write_is_recognisable_and_cleaned_next_time(tmp_path: Path) -> None:
    """SIGKILL during a large atomic write leaves ``.<name>.dcplan-tmp-*``; the target is untouched."""
    target = tmp_path / "big.bin"
    target.write_bytes(b"old")
    code = ("import os, time\n"
            "from dcplan.files import atomic_write_bytes\n"
            "def hang(fd):\n  print('writing', flush=True); time.sleep(60)\n"
            "os.fsync = hang  # stop inside the write, after the bytes went to the temporary\n"
            f"atomic_write_bytes({str(target)!r}, b'x' * 100_000)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
        proc.kill()
    finally:
        proc.wait()
    left = [p for p in tmp_path.iterdir() if p != target]
    assert len(left) == 1 and left[0].name.startswith(f".big.bin{TMP_MARK}") and target.read_bytes() == b"old"
    past = time.time() - STALE_SECONDS - 1
    os.utime(left[0], (past, past))
    atomic_write_bytes(target, b"new")
    assert [p.name for p in tmp_path.iterdir()] == ["big.bin"] and target.read_bytes() == b"new"


def test_a_failed_atomic_write_is_an_output_error_and_leaves_nothing(tmp_path: Path) -> None:
    (tmp_path / "out").mkdir()
    with pytest.raises(OutputError, match="out: cannot write"):
        atomic_write_text(tmp_path / "out", "x")  # a folder: the rename fails
    assert [p.name for p in tmp_path.iterdir()] == ["out"] and not list((tmp_path / "out").iterdir())


def test_check_output_accepts_missing_folders_and_leaves_nothing(tmp_path: Path) -> None:
    assert check_output(tmp_path / "a" / "b" / "c.json", "-o") == (tmp_path / "a" / "b" / "c.json").resolve()
    assert check_output(tmp_path / "new", "-o", folder=True, inside=("x.csv",)) == (tmp_path / "new").resolve()
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- viewer


def _listening_addresses(pid: int) -> list[str]:
    """Local addresses ``ip:port`` of the TCP sockets process ``pid`` listens on (from /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed since the listing (the server is still starting)
            continue
        m = re.fullmatch(r"socket:\[(\d+)\]", target)
        if m:
            inodes.add(m.group(1))
    out = []
    for table, width in (("tcp", 4), ("tcp6", 16)):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            hex_ip, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_ip)
            # /proc prints each 32-bit word in host (little-endian) order
            ip = b"".join(raw[i:i + 4][::-1] for i in range(0, width, 4))
            out.append(f"{ipaddress.ip_address(ip)}:{int(hex_port, 16)}")
    return out


def test_live_viewer_listens_on_loopback_only() -> None:
    """The server ``dcplan view`` starts binds its web (HTTP, WebSocket) and zmq sockets to loopback."""
    from dcplan import viz

    with viz.Viewer() as viewer:
        assert viewer.owns_server
        addresses = _listening_addresses(viewer.server_pid)  # type: ignore[arg-type]
        port = int(viewer.url.split(":")[2].split("/")[0])
        assert any(a.endswith(f":{port}") for a in addresses), addresses  # the web server is among them
        assert len(addresses) >= 2 and all(a.split(":")[0] in ("127.0.0.1", "::1") for a in addresses), addresses
        proc = viewer.server_proc
    assert proc is not None and proc.poll() is not None  # stopped


# --------------------------------------------------------------------------- long paths


def test_long_path_is_coarsened_and_every_waypoint_still_marks_collisions() -> None:
    from dcplan import viz

    rng = np.random.default_rng(0)
    w = np.clip(np.cumsum(rng.normal(scale=0.2, size=(90, DEMO.dof)), axis=0), DEMO.lower, DEMO.upper)
    d = viz.draw(DEMO, w, max_frames=20, trace=False)
    assert d.coarsened_from == 90 and len(d.frames) <= 20 and d.info()["coarsened_from"] == 90
    assert np.array_equal(d.frames[[0, -1]], w[[0, -1]]) and d.waypoint_frames[-1] == len(d.frames) - 1
    assert np.all(np.diff(d.waypoint_frames) >= 0)
    each = viz.link_collisions(DEMO, w)
    for k in range(len(w)):  # a link colliding at any waypoint is red in the frame standing for it
        assert not (each[k] & ~d.colliding[d.waypoint_frames[k]]).any(), k
    assert each.any() and "coarsened: " in viz.html(d)


def test_view_html_of_a_path_longer_than_the_frame_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dcplan.cli import main

    k = 6500
    t = np.linspace(0, 1, k)[:, None]
    w = DEMO.lower * 0.3 * (1 - t) + DEMO.upper * 0.3 * t
    (tmp_path / "long.json").write_text(json.dumps({"scene": "demo", "waypoints": w.tolist()}))
    out = tmp_path / "long.html"
    assert main(["view", "--path", str(tmp_path / "long.json"), "--html", str(out), "--no-trace"]) == 0
    printed = capsys.readouterr().out
    assert f"the path's {k} waypoints are too many to animate each" in printed and "even sample" in printed
    assert f"of {k} waypoints shown" in out.read_text()


# --------------------------------------------------------------------------- signals


def _start_labelling(tmp_path: Path) -> subprocess.Popen[bytes]:
    """``dcplan data`` on a 2-process pool, returned once its progress bar counts labelled chunks
    (the workers run)."""
    proc = subprocess.Popen([sys.executable, "-m", "dcplan", "data", "--scene", "demo", "-n", "1e6", "--workers", "2",
                             "-o", str(tmp_path / "x.npz")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            cwd=tmp_path, start_new_session=True)
    assert proc.stderr is not None
    seen = b""
    while not any(int(n) >= 4096 for n in re.findall(rb"\| *(\d+)/1000000", seen)):
        chunk = os.read(proc.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    proc.seen = seen  # type: ignore[attr-defined]
    return proc


def test_a_pool_closed_while_its_workers_start_does_not_hang(tmp_path: Path) -> None:
    """``Pool.terminate`` stops a starting worker with SIGTERM: a worker must never start with
    SIGTERM ignored (it would outlive the terminate, block on the queue's lock and hang it)."""
    script = tmp_path / "pool.py"
    script.write_text("from dcplan.groundtruth import LabelPool\nfrom dcplan.scene import load_scene\n"
                      "if __name__ == '__main__':\n    s = load_scene('demo')\n"
                      "    for _ in range(3):\n        LabelPool(s, workers=2).close()\n    print('closed')\n")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and out.strip() == "closed" and "Traceback" not in err, err


@pytest.mark.parametrize("how", ["sigterm", "sigterm-group", "ctrl-c-group"])
def test_interrupted_labelling_prints_one_line_and_no_worker_traceback(how: str, tmp_path: Path) -> None:
    proc = _start_labelling(tmp_path)
    try:
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGTERM if how == "sigterm-group" else signal.SIGINT)
        _, rest = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = (proc.seen + rest).decode("utf-8", "replace")  # type: ignore[attr-defined]
    assert "Traceback" not in err and "leaked" not in err, err[-2000:]
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    expected = ("dcplan: interrupted", 130) if how == "ctrl-c-group" else ("dcplan: terminated (SIGTERM)", 143)
    assert (last, proc.returncode) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no dataset, no temporary
