"""A regular install works (issue 14 item 7): the wheel ships scenes/ and planners/ in the package.

The slow tests build a wheel from a clean copy of the checkout (no network: ``--no-index``,
``--no-build-isolation``), install it into a fresh virtual environment that sees the system's
torch/ompl/pybullet (``--system-site-packages``) without touching the system's editable dcplan,
and run the venv's ``dcplan`` from another folder. An editable install of the copy is checked too.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from dcplan import resources

REPO = Path(__file__).resolve().parent.parent
DATA = ("scenes", "planners")
#: What a clean clone does not hold (the .gitignore's build outputs, caches and results).
NOT_IN_A_CLONE = shutil.ignore_patterns(".git", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                                        ".ruff_cache", ".benchmarks", "results", ".dcplan-cache", "data",
                                        "*.npz", "*.log", "*.nbi", "*.nbc")


def _data_files(name: str) -> list[str]:
    """Files of the top-level folder ``name``, relative to it (posix)."""
    root = REPO / name
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def test_pyproject_lists_every_package_and_data_folder() -> None:
    """The explicit package list (needed to map scenes/ and planners/) misses no subpackage or folder."""
    tool = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    code = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "dcplan").rglob("__init__.py")}
    data: set[str] = set()
    for name in DATA:
        assert tool["package-dir"][f"dcplan.{name}"] == name
        root = REPO / name
        data |= {".".join(("dcplan", name, *p.relative_to(root).parts)) for p in [root, *root.rglob("*")] if p.is_dir()}
    assert set(tool["packages"]) == code | data


def test_shipped_dir_prefers_the_package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Installed from a wheel, the data lie in the package; in a checkout, next to it."""
    (tmp_path / "dcplan").mkdir()
    (tmp_path / "scenes").mkdir()
    monkeypatch.setattr(resources, "PACKAGE_DIR", tmp_path / "dcplan")
    assert resources.shipped_dir("scenes") == tmp_path / "scenes"
    (tmp_path / "dcplan" / "scenes").mkdir()
    assert resources.shipped_dir("scenes") == tmp_path / "dcplan" / "scenes"


def test_this_checkout_finds_its_data() -> None:
    from dcplan.planning.presets import PLANNERS_DIR
    from dcplan.scene import SCENES_DIR

    assert (SCENES_DIR / "demo.yaml").is_file() and (PLANNERS_DIR / "rrtconnect.yaml").is_file()


def _need_build_tools() -> None:
    for module in ("pip", "setuptools", "venv"):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed")


def _clean_copy(tmp: Path) -> Path:
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=NOT_IN_A_CLONE)
    return src


def _venv(path: Path) -> Path:
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(path)], check=True)
    return path / "bin" / "python"


def _pip(python: Path, *args: str) -> None:
    """The system's pip run by ``python``: installs into that interpreter's environment, offline."""
    subprocess.run([str(python), "-m", "pip", "--disable-pip-version-check", "-q", *args, "--no-index", "--no-deps"],
                   check=True, capture_output=True, text=True)


def _env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return {**env, "DCPLAN_CACHE": str(tmp / "cache"), "PYTHONWARNINGS": "ignore"}


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{' '.join(cmd)}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _system_dcplan() -> tuple[str, str]:
    """Where the system interpreter's dcplan lives and how it was installed (editable or not)."""
    code = ("import dcplan, importlib.metadata as m; d = m.distribution('dcplan');"
            "print(dcplan.__file__); print(d.read_text('direct_url.json'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd="/").stdout
    first, _, rest = out.partition("\n")
    return first, rest


WHERE = ("import dcplan, dcplan.scene as s, dcplan.planning.presets as p;"
         "print(dcplan.__file__); print(s.SCENES_DIR); print(p.PLANNERS_DIR);"
         "print(','.join(sorted(p.available_presets())))")


@pytest.mark.slow
def test_wheel_installs_and_runs_from_another_folder(tmp_path: Path) -> None:
    _need_build_tools()
    system_before = _system_dcplan()
    src = _clean_copy(tmp_path)
    wheels = tmp_path / "wheels"
    _pip(Path(sys.executable), "wheel", "--no-build-isolation", "-w", str(wheels), str(src))
    (wheel,) = wheels.glob("dcplan-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in DATA:
        missing = [f for f in _data_files(name) if f"dcplan/{name}/{f}" not in names]
        assert not missing, f"the wheel lacks {name}/ files: {missing[:5]}"

    venv = tmp_path / "venv"
    python = _venv(venv)
    _pip(python, "install", "--force-reinstall", str(wheel))
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = _env(tmp_path)
    site = next((venv / "lib").glob("python3*/site-packages")).resolve()

    module, scenes, planners, presets = _run([str(python), "-c", WHERE], work, env).split("\n")[:4]
    assert Path(module).resolve().is_relative_to(site), module
    assert Path(scenes).resolve() == site / "dcplan" / "scenes"
    assert Path(planners).resolve() == site / "dcplan" / "planners"
    assert {"RRTConnect", "RRT", "PRM", "PRMstar", "RRTstar", "BITstar", "KPIECE1"} <= set(presets.split(","))

    dcplan = str(venv / "bin" / "dcplan")
    listed = _run([dcplan, "scene", "list"], work, env).split()
    assert "demo" in listed and "paper/pareto-0" in listed and len(listed) == len(_data_files("scenes"))
    shown = _run([dcplan, "scene", "show", "paper/pareto-0"], work, env)
    assert str(site / "dcplan" / "scenes" / "paper" / "pareto-0.yaml") in shown
    _run([dcplan, "plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random",
          "--preset", "RRT", "--time", "10", "-o", "path.json"], work, env)
    assert (work / "path.json").is_file()
    assert _system_dcplan() == system_before, "installing into the venv changed the system's dcplan"


@pytest.mark.slow
def test_editable_install_reads_the_top_level_folders(tmp_path: Path) -> None:
    _need_build_tools()
    system_before = _system_dcplan()
    src = _clean_copy(tmp_path)
    python = _venv(tmp_path / "venv")
    _pip(python, "install", "--no-build-isolation", "-e", str(src))
    work = tmp_path / "elsewhere"
    work.mkdir()
    module, scenes, planners, presets = _run([str(python), "-c", WHERE], work, _env(tmp_path)).split("\n")[:4]
    assert Path(module).resolve() == (src / "dcplan" / "__init__.py").resolve()
    assert Path(scenes).resolve() == (src / "scenes").resolve()
    assert Path(planners).resolve() == (src / "planners").resolve()
    assert "RRTConnect" in presets.split(",")
    assert _system_dcplan() == system_before, "installing into the venv changed the system's dcplan"
