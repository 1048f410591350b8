"""Bad-input corpus, install (issue 14 item 2c): short scene names are confined to the shipped scenes.

A scene name read from a file (a model header, a path file, a sweep spec) must be a shipped
scene's short name: never a path, so no file can make dcplan read a scene outside ``scenes/``.
On the command line, ``--scene`` also takes the user's own file (a ``.yaml`` name or an existing
path); anything else must be a well-formed shipped name. Every CLI case is refused with one line
naming the file and field (or the name given), exit 2, nothing written.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from badinput import Case, refused
from dcplan.errors import SceneError
from dcplan.models import base
from dcplan.scene import SCENES_DIR, load_scene, load_shipped_scene, resolve_scene, shipped_scene_path

DEMO = load_scene("demo")
DEMO_YAML = (SCENES_DIR / "demo.yaml").read_text()
#: A valid scene file outside the shipped scenes, next to the files of each case (the test's folder
#: is the working directory): what a path-like name in a file would reach if it were followed.
OUTSIDE = {"evil.yaml": DEMO_YAML, "sub/evil.yaml": DEMO_YAML}
#: Names that are not a shipped scene's short name (paths, traversal, empty, control characters).
BAD_NAMES = {
    "dotdot": "../../x",
    "passwd": "../../etc/passwd",
    "abs-passwd": "/etc/passwd",
    "inner-dotdot": "paper/../../x",
    "dotdot-shipped": "../scenes/demo",
    "empty": "",
    "nul": "demo\x00x",
    "newline": "demo\nx",
    "trailing-newline": "demo\n",
    "yaml-in-cwd": "evil.yaml",
    "dot-slash": "./evil",
    "sub-yaml": "sub/evil.yaml",
    "upper": "DEMO",
    "backslash": "paper\\pareto-0",
    "space": "paper/pareto-0 ",
}


def _npz() -> bytes:
    """A small dataset file of the demo scene (the cases are refused before it is read)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(DEMO.lower, DEMO.upper, size=(50, DEMO.dof))
    buf = io.BytesIO()
    np.savez(buf, q=q, collides=rng.random(50) < 0.3, fingerprint=np.array(DEMO.fingerprint),
             scene=np.array("demo"), source=np.array("uniform"), seed=np.array(0, dtype=np.int64))
    return buf.getvalue()


def _model(scene_name: str) -> bytes:
    """A model file whose header is well typed and names ``scene_name`` (tensors are a stub)."""
    from safetensors.numpy import save

    header = {"format": base.FORMAT, "version": base.VERSION, "kind": "fastron", "hyperparameters": {},
              "threshold": 0.0, "features": {"type": base.FEATURES, "n_features": 42},
              "scene": {"name": scene_name, "fingerprint": DEMO.fingerprint, "dof": DEMO.dof},
              "training": {}}
    return save({"alpha": np.zeros(1)}, metadata={base.HEADER_KEY: json.dumps(header)})


def _path_file(scene_name: str) -> str:
    return json.dumps({"scene": scene_name, "waypoints": [[0.0] * DEMO.dof, [0.1] * DEMO.dof]})


def _spec(scene_name: str) -> str:
    return json.dumps({"name": "t", "axis": "train_size", "test_size": 50, "data_seed": 0, "repeats": 1,
                       "threads": 1, "models": {"fastron": {"gamma": [10]}}, "scenes": [scene_name],
                       "train_sizes": [50], "profiles": {"quick": {}}})


def _file_cases() -> list[Case]:
    """Every bad name in every file kind that names a scene."""
    cases = []
    for key, name in BAD_NAMES.items():
        cases.append(Case(f"model-header-{key}", ["eval", "--model", "m.safetensors", "--data", "d.npz"],
                          ["m.safetensors", "scene.name", "not a shipped scene name"],
                          files={**OUTSIDE, "m.safetensors": _model(name), "d.npz": _npz()}))
        cases.append(Case(f"path-file-{key}", ["view", "--path", "p.json", "--html", "{tmp}/out.html"],
                          ["p.json", "scene", "not a shipped scene name"],
                          files={**OUTSIDE, "p.json": _path_file(name)}, outputs=["{tmp}/out.html"]))
        cases.append(Case(f"sweep-spec-{key}", ["sweep", "spec.yaml", "-o", "{tmp}/out"],
                          ["spec.yaml", "scenes[0]", "not a shipped scene name"],
                          files={**OUTSIDE, "spec.yaml": _spec(name)}, outputs=["{tmp}/out"]))
    return cases


def _unknown_cases() -> list[Case]:
    """Well-formed names that no shipped scene has (a file of that name in the folder is not taken)."""
    return [
        Case("model-header-unknown", ["eval", "--model", "m.safetensors", "--data", "d.npz"],
             ["m.safetensors", "scene.name", "'evil' is not a shipped scene", "--scene"],
             files={**OUTSIDE, "m.safetensors": _model("evil"), "d.npz": _npz()}),
        Case("path-file-unknown", ["view", "--path", "p.json", "--html", "{tmp}/out.html"],
             ["p.json", "scene", "'sub/evil' is not a shipped scene"],
             files={**OUTSIDE, "p.json": _path_file("sub/evil")}, outputs=["{tmp}/out.html"]),
        Case("sweep-spec-unknown", ["sweep", "spec.yaml", "-o", "{tmp}/out"],
             ["spec.yaml", "scenes[0]", "'evil' is not a shipped scene"],
             files={**OUTSIDE, "spec.yaml": _spec("evil")}, outputs=["{tmp}/out"]),
    ]


#: ``--scene`` values that are neither the user's file (no ``.yaml`` name, no existing path) nor a
#: well-formed shipped name, for each command that takes a scene.
CLI_NAMES = {"dotdot": "../../x", "inner-dotdot": "paper/../../x", "empty": "", "nul": "demo\x00x",
             "newline": "demo\nx", "upper": "Demo"}


def _cli_cases() -> list[Case]:
    commands = {
        "scene-show": lambda s: ["scene", "show", s],
        "data": lambda s: ["data", "--scene", s, "-n", "50", "-o", "{tmp}/out.npz"],
        "plan": lambda s: ["plan", "--scene", s, "--checker", "groundtruth", "--start", "random",
                           "--goal", "random", "-o", "{tmp}/out.json"],
        "view": lambda s: ["view", "--scene", s, "--html", "{tmp}/out.html"],
        "demo": lambda s: ["demo", "--scene", s, "-n", "50", "-o", "{tmp}/out"],
    }
    cases = []
    for cmd, argv in commands.items():
        for key, name in CLI_NAMES.items():
            outputs = [a for a in argv("") if a.startswith("{tmp}/")]
            cases.append(Case(f"cli-{cmd}-{key}", argv(name), [repr(name)[1:-1], "not a shipped scene name"],
                              files=OUTSIDE, outputs=outputs))
    # a file name with a line break: the error quoting it stays one line (the CLI escapes it)
    cases.append(Case("cli-scene-show-newline-in-file-name", ["scene", "show", "a\nb.yaml"],
                      ["a\\nb.yaml", "no such file"]))
    return cases


CASES = _file_cases() + _unknown_cases() + _cli_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_refused(case: Case, tmp_path: Path) -> None:
    line = refused(case, tmp_path)
    assert "\x00" not in line


@pytest.mark.parametrize("name", list(BAD_NAMES.values()), ids=list(BAD_NAMES))
def test_load_shipped_scene_refuses_paths(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    for rel, text in OUTSIDE.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    with pytest.raises(SceneError, match=r"^f\.json: scene: .* is not a shipped scene name"):
        load_shipped_scene(name, "f.json", "scene")
    with pytest.raises(SceneError, match="is not a shipped scene"):
        shipped_scene_path(name, "f.json", "scene")


@pytest.mark.parametrize("name", [3, None, ["demo"], b"demo"])
def test_shipped_scene_path_refuses_non_strings(name: object) -> None:
    with pytest.raises(SceneError, match="f.json: scene: .* is not a shipped scene name"):
        shipped_scene_path(name, "f.json", "scene")


def test_short_names_stay_in_the_shipped_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every shipped name resolves inside SCENES_DIR; a path-like short name on the API is refused."""
    from dcplan.scene import list_scenes

    names = list_scenes()
    assert "demo" in names and "paper/pareto-0" in names
    root = SCENES_DIR.resolve()
    for name in names:
        assert shipped_scene_path(name).resolve().is_relative_to(root)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.yaml").write_text(DEMO_YAML)
    for name in ("../../x", "paper/../../x", "", "x\n"):
        with pytest.raises(SceneError, match="not a shipped scene name"):
            load_scene(name)


def test_explicit_files_stay_allowed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The user's own file on the command line or the API: a .yaml name, or any existing path."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_text(DEMO_YAML)
    (tmp_path / "noext").write_text(DEMO_YAML)
    (tmp_path / "sub").mkdir()
    assert resolve_scene("mine.yaml") == Path("mine.yaml")
    assert load_scene("./noext").fingerprint == DEMO.fingerprint
    assert load_scene(str(tmp_path / "sub" / ".." / "mine.yaml")).fingerprint == DEMO.fingerprint
    assert load_shipped_scene("demo", "f.json", "scene").fingerprint == DEMO.fingerprint
