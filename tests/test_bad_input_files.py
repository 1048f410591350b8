"""Bad-input corpus, file formats: binary, empty, truncated, nested, duplicate keys, alias bombs,
model headers of the wrong type, planner presets OMPL rejects, damaged sweep rows (issue 14).

Each case is refused with one stderr line naming the file and field, exit status 2, no traceback
and nothing written (:func:`tests.badinput.refused`). The memory bounds are measured too: a
refused input's process stays under 1 GB of peak resident memory.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from badinput import Case, refused
from dcplan.errors import DcplanError
from dcplan.readers import MAX_DEPTH, FileFormatError, parse_json, parse_yaml

REPO = Path(__file__).resolve().parent.parent
DEMO = (REPO / "scenes" / "demo.yaml").read_text()
BINARY = bytes(range(128, 256)) * 4  # not UTF-8 anywhere
NESTED_JSON = "[" * 100_000 + "]" * 100_000
NESTED_YAML = DEMO + "provenance: " + "[" * 200 + "]" * 200 + "\n"


def _bomb(levels: int = 9) -> str:
    """A billion-laughs document: each level an anchored list of 9 aliases of the one before."""
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _preset(body: str) -> str:
    return "planner_configs:\n  X:\n" + "".join(f"    {line}\n" for line in body.split("\n"))


PLAN = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random", "--time", "1"]
SPEC = """name: tiny
axis: train_size
scenes: [demo]
train_sizes: [100]
test_size: 50
models:
  fastron: {gamma: [10]}
"""


def _plan_preset(id: str, body: str, names: list[str]) -> Case:
    return Case(id, [*PLAN, "--preset", "{tmp}/p.yaml", "-o", "{tmp}/out.json"], ["p.yaml", *names],
                files={"p.yaml": _preset(body)}, outputs=["{tmp}/out.json"])


# --------------------------------------------------------------------------- text files


TEXT_CASES = [
    # binary (not UTF-8) files, per kind of text file
    Case("scene-binary", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "UTF-8"], files={"s.yaml": BINARY}),
    Case("scene-binary-plan", [*PLAN[:2], "{tmp}/s.yaml", *PLAN[3:], "-o", "{tmp}/out.json"], ["s.yaml", "UTF-8"],
         files={"s.yaml": BINARY}, outputs=["{tmp}/out.json"]),
    Case("preset-binary", [*PLAN, "--preset", "{tmp}/p.yaml", "-o", "{tmp}/out.json"], ["p.yaml", "UTF-8"],
         files={"p.yaml": BINARY}, outputs=["{tmp}/out.json"]),
    Case("spec-binary", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "UTF-8"],
         files={"spec.yaml": BINARY}, outputs=["{tmp}/sw"]),
    Case("path-binary", ["view", "--path", "{tmp}/path.json", "--html", "{tmp}/v.html"], ["path.json", "UTF-8"],
         files={"path.json": BINARY}, outputs=["{tmp}/v.html"]),
    Case("problems-binary", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/pr.json", "-o", "{tmp}/b"],
         ["pr.json", "UTF-8"], files={"pr.json": BINARY}, outputs=["{tmp}/b"]),
    Case("scene-nul", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "YAML"], files={"s.yaml": "name: a\x00b\n"}),
    # empty files
    Case("scene-empty", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "empty"], files={"s.yaml": ""}),
    Case("scene-blank", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "empty"], files={"s.yaml": "\n  \n"}),
    Case("preset-empty", [*PLAN, "--preset", "{tmp}/p.yaml", "-o", "{tmp}/out.json"], ["p.yaml", "empty"],
         files={"p.yaml": ""}, outputs=["{tmp}/out.json"]),
    Case("spec-empty", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "empty"],
         files={"spec.yaml": ""}, outputs=["{tmp}/sw"]),
    Case("path-empty", ["view", "--path", "{tmp}/path.json", "--html", "{tmp}/v.html"], ["path.json", "empty"],
         files={"path.json": ""}, outputs=["{tmp}/v.html"]),
    Case("problems-empty", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/pr.json", "-o", "{tmp}/b"],
         ["pr.json", "empty"], files={"pr.json": ""}, outputs=["{tmp}/b"]),
    # deeply nested documents (RecursionError before)
    Case("path-nested", ["view", "--path", "{tmp}/path.json", "--html", "{tmp}/v.html"], ["path.json", "nested"],
         files={"path.json": NESTED_JSON}, outputs=["{tmp}/v.html"]),
    Case("problems-nested", ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/pr.json", "-o", "{tmp}/b"],
         ["pr.json", "nested"], files={"pr.json": NESTED_JSON}, outputs=["{tmp}/b"]),
    Case("scene-nested", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "nested"], files={"s.yaml": NESTED_YAML}),
    Case("spec-nested", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "nested"],
         files={"spec.yaml": SPEC + "description: " + "[" * 100 + "]" * 100 + "\n"}, outputs=["{tmp}/sw"]),
    # duplicate keys (the later one silently won before)
    Case("scene-duplicate-key", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "duplicate key 'name'", "line 1"],
         files={"s.yaml": DEMO + "name: again\n"}),
    Case("preset-duplicate-key", [*PLAN, "--preset", "{tmp}/p.yaml", "-o", "{tmp}/out.json"],
         ["p.yaml", "duplicate key 'range'", "line 4"],
         files={"p.yaml": _preset("type: geometric::RRTConnect\nrange: 0.1\nrange: 0.2")}, outputs=["{tmp}/out.json"]),
    Case("spec-duplicate-key", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "duplicate key 'test_size'"],
         files={"spec.yaml": SPEC + "test_size: 60\n"}, outputs=["{tmp}/sw"]),
    # alias bombs and self-referring aliases
    Case("scene-alias-bomb", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "aliases expand"],
         files={"s.yaml": DEMO + "provenance:\n" + "".join(f"  {ln}\n" for ln in _bomb().splitlines())}),
    Case("scene-alias-loop", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "refers to itself"],
         files={"s.yaml": DEMO + "provenance: &p {loop: *p}\n"}),
    Case("spec-alias-bomb", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "aliases expand"],
         files={"spec.yaml": _bomb() + SPEC.replace("name: tiny", "name: tiny\ndescription: *a8")}, outputs=["{tmp}/sw"]),
    Case("preset-alias-bomb", [*PLAN, "--preset", "{tmp}/p.yaml", "-o", "{tmp}/out.json"], ["p.yaml", "aliases expand"],
         files={"p.yaml": _bomb() + _preset("type: geometric::RRTConnect")}, outputs=["{tmp}/out.json"]),
    # not a mapping / syntax errors stay one line (PyYAML's messages span several)
    Case("scene-bad-syntax", ["scene", "show", "{tmp}/s.yaml"], ["s.yaml", "line 2"], files={"s.yaml": "a: [1,\nb: : c\n"}),
]


# --------------------------------------------------------------------------- planner presets


PRESET_CASES = [
    _plan_preset("preset-neighbors-inf", "type: geometric::PRM\nmax_nearest_neighbors: .inf", ["max_nearest_neighbors"]),
    _plan_preset("preset-neighbors-huge", "type: geometric::PRM\nmax_nearest_neighbors: 1e12", ["max_nearest_neighbors"]),
    _plan_preset("preset-border-fraction", "type: geometric::KPIECE1\nborder_fraction: 7", ["border_fraction", "(0, 1]"]),
    _plan_preset("preset-segment-1", "type: geometric::RRTConnect\nlongest_valid_segment_fraction: 1",
                 ["longest_valid_segment_fraction"]),
    _plan_preset("preset-segment-tiny", "type: geometric::RRTConnect\nlongest_valid_segment_fraction: 1e-9",
                 ["longest_valid_segment_fraction", "states per edge"]),
    _plan_preset("preset-goal-bias-nan", "type: geometric::RRT\ngoal_bias: .nan", ["goal_bias"]),
    _plan_preset("preset-range-negative", "type: geometric::RRTConnect\nrange: -1", ["range"]),
    _plan_preset("preset-samples-fraction", "type: geometric::FMT\nnum_samples: 2.5", ["num_samples", "integer"]),
    _plan_preset("preset-samples-huge", "type: geometric::FMT\nnum_samples: 1e9", ["num_samples"]),
]


# --------------------------------------------------------------------------- problem and path fields


def _problems(**changes: object) -> str:
    data = {"format": "dcplan-problems", "scene": "demo", "fingerprint": "x", "seed": 0,
            "problems": [{"start": [0.0] * 14, "goal": [0.1] * 14}]}
    data.update(changes)
    return json.dumps(data)


BENCH = ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/pr.json", "-o", "{tmp}/b"]
FIELD_CASES = [
    Case("problems-seed-string", BENCH, ["pr.json", "seed"], files={"pr.json": _problems(seed="abc")}, outputs=["{tmp}/b"]),
    Case("problems-seed-fraction", BENCH, ["pr.json", "seed"], files={"pr.json": _problems(seed=1.5)}, outputs=["{tmp}/b"]),
    Case("problems-solve-time-list", BENCH, ["pr.json", "solve_time"], files={"pr.json": _problems(solve_time=[1])},
         outputs=["{tmp}/b"]),
]


# --------------------------------------------------------------------------- sweeps


def _meta(**spec_changes: object) -> str:
    spec = {"name": "tiny", "description": "", "axis": "train_size", "profile": "quick", "scenes": ["demo"],
            "train_sizes": [100], "test_size": 50, "data_seed": 0, "threads": 1}
    spec.update(spec_changes)
    return json.dumps({"spec": spec, "tasks": [{"id": "t1"}]})


ROW = {"task": "t1", "scene": "demo", "model": "fastron", "setting": {}, "train_size": 100, "dof": 14, "obstacles": 8,
       "accuracy": 0.9, "tpr": 0.8, "tnr": 0.95, "test_occupancy": 0.3, "train_s": 1.0, "infer_us": 1.0,
       "infer_us_no_fk": 1.0}
REPORT = ["report", "{tmp}/sw"]
REPORT_OUT = ["{tmp}/sw/REPORT.md", "{tmp}/sw/accuracy.png"]


def _report(id: str, rows: bytes | str, names: list[str], meta: bytes | str | None = None) -> Case:
    return Case(id, REPORT, names, files={"sw/sweep.json": meta or _meta(), "sw/rows.jsonl": rows}, outputs=REPORT_OUT)


SWEEP_CASES = [
    _report("rows-bad-json-line", json.dumps(ROW) + "\n{not json\n" + json.dumps(ROW) + "\n", ["rows.jsonl", "line 2"]),
    _report("rows-not-object", "[1, 2]\n", ["rows.jsonl", "line 1", "object"]),
    _report("rows-missing-field", json.dumps({**ROW, "accuracy": None}) + "\n", ["rows.jsonl", "accuracy"]),
    _report("rows-wrong-type", json.dumps({**ROW, "task": 7}) + "\n", ["rows.jsonl", "task"]),
    _report("rows-binary-line", BINARY + b"\n", ["rows.jsonl", "line 1", "UTF-8"]),
    _report("rows-nested", NESTED_JSON + "\n", ["rows.jsonl", "nested"]),
    _report("meta-binary", "", ["sweep.json", "UTF-8"], meta=BINARY),
    _report("meta-bad-axis", "", ["sweep.json", "spec"], meta=_meta(axis="nope")),
    _report("meta-not-object", "", ["sweep.json", "spec"], meta="[]"),
    Case("sweep-resume-bad-rows", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["rows.jsonl", "line 1"],
         files={"spec.yaml": SPEC, "sw/rows.jsonl": "garbage\n" + json.dumps(ROW) + "\n"},
         outputs=["{tmp}/sw/sweep.json", "{tmp}/sw/rows.jsonl"]),
    Case("sweep-no-tasks", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", "models", "no task"],
         files={"spec.yaml": SPEC.replace("fastron: {gamma: [10]}", "fastron: {grid: {gamma: [10]}, train_sizes: [200]}")},
         outputs=["{tmp}/sw"]),
]


@pytest.mark.parametrize("case", TEXT_CASES + PRESET_CASES + FIELD_CASES + SWEEP_CASES,
                         ids=[c.id for c in TEXT_CASES + PRESET_CASES + FIELD_CASES + SWEEP_CASES])
def test_refused(case: Case, tmp_path: Path) -> None:
    refused(case, tmp_path)


# --------------------------------------------------------------------------- datasets and models


@pytest.fixture(scope="module")
def assets() -> dict[str, bytes]:
    """A 50-sample demo dataset, a tiny DeepCollide and a tiny Fastron model, as file bytes."""
    import tempfile

    from dcplan.dataset import sample_uniform
    from dcplan.models import train_model
    from dcplan.scene import load_scene

    scene = load_scene("demo")
    ds = sample_uniform(scene, 50, seed=0, workers=1)
    out: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as d:
        ds.save(Path(d) / "d.npz")
        train_model("deepcollide", scene, ds, {"epochs": 1, "width": 8, "L": 2, "threads": 1}).save(Path(d) / "m.safetensors")
        train_model("fastron", scene, ds, {"max_updates": 10}).save(Path(d) / "f.safetensors")
        for name in ("d.npz", "m.safetensors", "f.safetensors"):
            out[name] = (Path(d) / name).read_bytes()
    return out


def _with_header(model: bytes, change: dict[str, object]) -> bytes:
    """``model`` with its JSON header changed: ``{"a.b": v}`` sets header[a][b], v None deletes it;
    ``{"__raw__": text}`` replaces the header's text."""
    from safetensors.numpy import load, save

    size = int.from_bytes(model[:8], "little")
    text = json.loads(model[8 : 8 + size])["__metadata__"]["dcplan"]
    if "__raw__" in change:
        text = str(change["__raw__"])
    else:
        header = json.loads(text)
        for key, value in change.items():
            *parents, last = key.split(".")
            node = header
            for p in parents:
                node = node[p]
            if value is None:
                del node[last]
            else:
                node[last] = value
        text = json.dumps(header)
    return save(load(model), metadata={"dcplan": text})


def _dataset(npz: bytes, **changes: object) -> bytes:
    with np.load(io.BytesIO(npz)) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)  # type: ignore[arg-type]
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


EVAL = ["eval", "--model", "{tmp}/bad.safetensors", "--data", "{tmp}/d.npz", "--scene", "demo"]

#: (case id, header change, words the error must name); the model file is the tiny DeepCollide.
HEADER_CASES = [
    ("header-threshold-nan", {"threshold": float("nan")}, ["threshold", "finite"]),
    ("header-threshold-inf", {"threshold": float("inf")}, ["threshold", "finite"]),
    ("header-threshold-string", {"threshold": "0.5"}, ["threshold"]),
    ("header-threshold-missing", {"threshold": None}, ["threshold"]),
    ("header-scene-string", {"scene": "demo"}, ["field scene"]),
    ("header-scene-fingerprint-number", {"scene.fingerprint": 5}, ["scene.fingerprint"]),
    ("header-training-list", {"training": [1, 2]}, ["field training"]),
    ("header-kind-list", {"kind": ["deepcollide"]}, ["field kind"]),
    ("header-hyperparameters-string", {"hyperparameters": "wide"}, ["field hyperparameters"]),
    ("header-features-count-string", {"features.n_features": "28"}, ["features.n_features"]),
    ("header-width-string", {"hyperparameters.width": "wide"}, ["width"]),
    ("header-width-huge", {"hyperparameters.width": 10**9}, ["width"]),
    ("header-width-max-mismatch", {"hyperparameters.width": 4096}, ["block1.0.weight", "4096"]),
    ("header-L-huge", {"hyperparameters.L": 10**6}, ["L"]),
    ("header-L-max-mismatch", {"hyperparameters.L": 64}, ["freq", "64"]),
    ("header-nested", {"__raw__": '{"a": ' + "[" * 10_000 + "]" * 10_000 + "}"}, ["header", "nested"]),
    ("header-not-json", {"__raw__": "{oops"}, ["header", "JSON"]),
]


@pytest.mark.parametrize("change,names", [(c, n) for _, c, n in HEADER_CASES], ids=[i for i, _, _ in HEADER_CASES])
def test_model_header_refused(change: dict[str, object], names: list[str], assets: dict[str, bytes], tmp_path: Path) -> None:
    files = {"d.npz": assets["d.npz"], "bad.safetensors": _with_header(assets["m.safetensors"], change)}
    refused(Case("header", EVAL, ["bad.safetensors", *names], files=files), tmp_path)


def test_fastron_header_iterations_refused(assets: dict[str, bytes], tmp_path: Path) -> None:
    files = {"d.npz": assets["d.npz"], "bad.safetensors": _with_header(assets["f.safetensors"], {"training.iterations": "x"})}
    refused(Case("fastron-iterations", EVAL, ["bad.safetensors", "training.iterations"], files=files), tmp_path)


#: (case id, how to make the file from the good dataset bytes, words the error must name).
DATASET_CASES = [
    ("npy-renamed-npz", lambda d: _npy(np.zeros((3, 14))), ["data.npz", ".npy"]),
    ("text-renamed-npz", lambda d: b"hello, not an archive\n", ["data.npz", "not a zip"]),
    ("empty-npz", lambda d: b"", ["data.npz", "empty"]),
    ("truncated-npz", lambda d: d[: len(d) // 2], ["data.npz", "not a readable .npz"]),
    ("corrupt-npz", lambda d: d[:200] + bytes(60) + d[260:], ["data.npz"]),
    ("object-array-npz", lambda d: _dataset(d, q=np.array([None] * 3, dtype=object)), ["data.npz", "field q", "objects"]),
    ("seed-string-npz", lambda d: _dataset(d, seed=np.array("abc")), ["data.npz", "field seed"]),
    ("seed-vector-npz", lambda d: _dataset(d, seed=np.array([1, 2])), ["data.npz", "field seed"]),
    ("fingerprint-number-npz", lambda d: _dataset(d, fingerprint=np.array(5)), ["data.npz", "field fingerprint"]),
]


@pytest.mark.parametrize("make,names", [(m, n) for _, m, n in DATASET_CASES], ids=[i for i, _, _ in DATASET_CASES])
def test_dataset_file_refused(make, names: list[str], assets: dict[str, bytes], tmp_path: Path) -> None:  # noqa: ANN001
    files = {"m.safetensors": assets["m.safetensors"], "data.npz": make(assets["d.npz"])}
    argv = ["eval", "--model", "{tmp}/m.safetensors", "--data", "{tmp}/data.npz", "--scene", "demo"]
    line = refused(Case("dataset", argv, names, files=files), tmp_path)
    if "pickle" in line:  # only an archive that really holds Python objects may say so
        assert "objects" in line


#: (case id, model bytes maker, words): truncated or non-safetensors model files.
MODEL_FILE_CASES = [
    ("model-truncated", lambda m: m[: len(m) // 2], ["bad.safetensors", "not a readable model file"]),
    ("model-empty", lambda m: b"", ["bad.safetensors", "not a readable model file"]),
    ("model-binary", lambda m: BINARY, ["bad.safetensors", "not a readable model file"]),
]


@pytest.mark.parametrize("make,names", [(m, n) for _, m, n in MODEL_FILE_CASES], ids=[i for i, _, _ in MODEL_FILE_CASES])
def test_model_file_refused(make, names: list[str], assets: dict[str, bytes], tmp_path: Path) -> None:  # noqa: ANN001
    files = {"d.npz": assets["d.npz"], "bad.safetensors": make(assets["m.safetensors"])}
    refused(Case("model-file", EVAL, names, files=files), tmp_path)


def test_huge_declared_npz_refused(assets: dict[str, bytes], tmp_path: Path) -> None:
    """An archive whose q header claims 1e12 rows is refused before numpy allocates them."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        head = io.BytesIO()
        np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 14)})
        zf.writestr("q.npy", head.getvalue())
        zf.writestr("collides.npy", _npy(np.zeros(3, dtype=bool)))
        zf.writestr("fingerprint.npy", _npy(np.array("x")))
    files = {"m.safetensors": assets["m.safetensors"], "data.npz": buf.getvalue()}
    argv = ["eval", "--model", "{tmp}/m.safetensors", "--data", "{tmp}/data.npz", "--scene", "demo"]
    refused(Case("huge-npz", argv, ["data.npz", "field q", "declares"], files=files), tmp_path)


# --------------------------------------------------------------------------- peak memory of refusals


def _peak_rss_mb(argv: list[str], cwd: Path) -> tuple[int, str, float]:
    """Run ``python -m dcplan argv`` from a fresh interpreter; (exit status, stderr, its peak RSS MB)."""
    probe = (
        "import resource, subprocess, sys\n"
        "p = subprocess.run([sys.executable, '-m', 'dcplan', *sys.argv[1:]], capture_output=True, text=True)\n"
        "sys.stderr.write(p.stderr)\n"
        "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    r = subprocess.run([sys.executable, "-c", probe, *argv], capture_output=True, text=True, cwd=cwd, timeout=300,
                       env={**os.environ, "PYTHONWARNINGS": "ignore"})
    rc, kb = r.stdout.split()
    return int(rc), r.stderr, int(kb) / 1024


def test_refusals_stay_under_1gb(assets: dict[str, bytes], tmp_path: Path) -> None:
    """The inputs that allocated without bound are refused with a small peak resident memory:
    a preset whose edges had 1e9 states, a model header of width 4096 over tiny tensors, an
    alias bomb (they are measured, not timed)."""
    (tmp_path / "p.yaml").write_text(_preset("type: geometric::RRTConnect\nlongest_valid_segment_fraction: 1e-9"))
    (tmp_path / "d.npz").write_bytes(assets["d.npz"])
    (tmp_path / "w.safetensors").write_bytes(_with_header(assets["m.safetensors"], {"hyperparameters.width": 4096,
                                                                                     "hyperparameters.L": 64}))
    (tmp_path / "bomb.yaml").write_text(DEMO + "provenance:\n" + "".join(f"  {ln}\n" for ln in _bomb(12).splitlines()))
    runs = {
        "preset": [*PLAN, "--preset", "p.yaml", "-o", "out.json"],
        "model": ["eval", "--model", "w.safetensors", "--data", "d.npz", "--scene", "demo"],
        "bomb": ["scene", "show", "bomb.yaml"],
    }
    for what, argv in runs.items():
        rc, err, mb = _peak_rss_mb(argv, tmp_path)
        assert rc == 2 and "Traceback" not in err, f"{what}: {rc} {err}"
        assert mb < 1024, f"{what}: peak RSS {mb:.0f} MB"
    assert not (tmp_path / "out.json").exists()


# --------------------------------------------------------------------------- pipes


def test_closed_stdout_ends_quietly(assets: dict[str, bytes], tmp_path: Path) -> None:
    """``dcplan eval ... | head``: a reader that stops early ends the command without a traceback."""
    (tmp_path / "d.npz").write_bytes(assets["d.npz"])
    (tmp_path / "m.safetensors").write_bytes(assets["m.safetensors"])
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written
    try:
        r = subprocess.run([sys.executable, "-m", "dcplan", "eval", "--model", "m.safetensors", "--data", "d.npz",
                            "--scene", "demo"], stdout=write, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                           timeout=300, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    finally:
        os.close(write)
    assert "Traceback" not in r.stderr and "BrokenPipe" not in r.stderr, r.stderr
    assert r.returncode in (0, 141), r.stderr


# --------------------------------------------------------------------------- the loader itself


def test_yaml_numbers_and_keys() -> None:
    """``1e-3`` is a number (YAML 1.2), quoted text stays text; merge keys may be overridden."""
    data = parse_yaml("a: 1e-3\nb: 2E5\nc: -1.5e+2\nd: '1e-3'\ne: 10\nf: .inf\ng: abc\n")
    assert data == {"a": 1e-3, "b": 2e5, "c": -150.0, "d": "1e-3", "e": 10, "f": float("inf"), "g": "abc"}
    assert parse_yaml("base: &b {x: 1, y: 2}\nm:\n  <<: *b\n  x: 3\n")["m"] == {"x": 3, "y": 2}
    with pytest.raises(FileFormatError, match="duplicate key 'x' at line 3.*first given on line 2"):
        parse_yaml("m:\n  x: 1\n  x: 2\n")


def test_scene_reads_exponent_numbers(tmp_path: Path) -> None:
    from dcplan.scene import load_scene

    p = tmp_path / "s.yaml"
    p.write_text(DEMO.replace("radius: 0.1", "radius: 1e-1"))
    scene = load_scene(p)
    assert scene.fingerprint == load_scene("demo").fingerprint


def test_json_depth_bound() -> None:
    assert parse_json("[" * MAX_DEPTH + "]" * MAX_DEPTH) is not None
    with pytest.raises(FileFormatError, match="nested deeper"):
        parse_json("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))


def test_api_segment_fraction_bounded() -> None:
    """The Python API refuses what the preset file refuses: no edge of more than MAX_EDGE_STATES."""
    from dcplan.planning.space import MAX_EDGE_STATES, JointSpace, edge_states
    from dcplan.scene import load_scene

    scene = load_scene("demo")
    with pytest.raises(DcplanError, match="segment_fraction"):
        JointSpace(scene, 1e-9)
    with pytest.raises(DcplanError, match="segment_fraction"):
        JointSpace(scene, 1.0)
    a, b = np.zeros(scene.dof), np.full(scene.dof, 0.5)
    with pytest.raises(DcplanError, match="states"):
        edge_states(a, b, 1e-9)
    assert len(edge_states(a, b, float(np.linalg.norm(b - a)) / MAX_EDGE_STATES)) <= MAX_EDGE_STATES
