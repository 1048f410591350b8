"""Bad-input corpus, numbers (issue 14 items 1, 4, 6): thresholds, datasets, ``--set`` values,
counts, seeds, workers, time limits, scene geometry and sweep-spec numbers.

Every CLI case is refused with one line naming the argument, file or field, exit 2, nothing
written. Python API entry points that take the same numbers get plain tests at the end.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from badinput import Case, refused
from dcplan.errors import ConfigurationError, DatasetError, ModelError, PlanningError
from dcplan.scene import SCENES_DIR, load_scene

DEMO = load_scene("demo")
DEMO_YAML = yaml.safe_load((SCENES_DIR / "demo.yaml").read_text())


def _npz(q: np.ndarray | None = None, n: int = 40) -> bytes:
    """A dataset file of the demo scene (labels are random: the cases are refused before use)."""
    rng = np.random.default_rng(0)
    if q is None:
        q = rng.uniform(DEMO.lower, DEMO.upper, size=(n, DEMO.dof))
    buf = io.BytesIO()
    np.savez(buf, q=q, collides=rng.random(len(q)) < 0.3, fingerprint=np.array(DEMO.fingerprint),
             scene=np.array("demo"), source=np.array("uniform"), seed=np.array(0, dtype=np.int64))
    return buf.getvalue()


def _q_with(row: int, col: int, value: float) -> np.ndarray:
    q = np.random.default_rng(1).uniform(DEMO.lower, DEMO.upper, size=(40, DEMO.dof))
    q[row, col] = value
    return q


def _fitted_fastron():
    """A Fastron model of the demo scene fitted on 200 uniform samples with random labels, and them."""
    from dcplan.dataset import Dataset
    from dcplan.models import make_model

    rng = np.random.default_rng(0)
    q = rng.uniform(DEMO.lower, DEMO.upper, size=(200, DEMO.dof))
    ds = Dataset(q, rng.random(200) < 0.3, DEMO.fingerprint, "demo")
    return make_model("fastron", DEMO).fit(ds), q


def _model_file() -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "m.safetensors"
        _fitted_fastron()[0].save(path)
        return path.read_bytes()


GOOD = _npz()
MODEL = _model_file()
DATASETS = {
    "nan": (_npz(_q_with(7, 2, math.nan)), ["bad.npz", "row 7", "NaN"]),
    "inf": (_npz(_q_with(11, 0, -math.inf)), ["bad.npz", "row 11", "infinite"]),
    "limits": (_npz(_q_with(3, 1, 9.0)), ["bad.npz", "row 3", "joint 1", "joint limits"]),
    "empty": (_npz(np.zeros((0, DEMO.dof))), ["bad.npz", "no configurations"]),
}


def _scene(change: str, value: object) -> str:
    """The demo scene's YAML with one field changed (``obstacles.1.radius`` style paths)."""
    data = yaml.safe_load(yaml.safe_dump(DEMO_YAML))
    *parents, last = change.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[int(last) if isinstance(node, list) else last] = value
    return yaml.safe_dump(data)


SCENES = {
    "radius-1e15": ("obstacles.1.radius", 1e15, "obstacles[1].radius"),
    "radius-101": ("obstacles.1.radius", 101.0, "obstacles[1].radius"),
    "half-extent-1e15": ("obstacles.0.half_extents", [0.1, 1e15, 0.1], "obstacles[0].half_extents[1]"),
    "position-1e4": ("obstacles.2.position", [0.1, 1e4, 0.2], "obstacles[2].position[1]"),
    "position-1e300": ("obstacles.2.position", [1e300, 0.0, 0.2], "obstacles[2].position[0]"),
    "base-2000": ("arms.0.base", [0.1, 0.0, -2000.0], "arms[0].base[2]"),
    "joint-limit-1e308": ("robot.joint_limits.0", [-1e308, 1e308], "robot.joint_limits[0][0]"),
}


def _spec(**fields: object) -> str:
    spec = {"name": "t", "scenes": ["demo"], "train_sizes": [100], "test_size": 100,
            "models": {"fastron": {"gamma": [10]}}}
    spec.update(fields)
    return yaml.safe_dump(spec)


SPECS = {
    "test-size-nan": (_spec(test_size=math.nan), "test_size"),
    "test-size-inf": (_spec(test_size=math.inf), "test_size"),
    "test-size-1e12": (_spec(test_size=10**12), "test_size"),
    "repeats-1e9": (_spec(repeats=10**9), "repeats"),
    "train-sizes-1e12": (_spec(train_sizes=[100, 10**12]), "train_sizes[1]"),
    "train-sizes-nan": (_spec(train_sizes=[math.nan]), "train_sizes[0]"),
    "model-train-sizes-1e12": (_spec(models={"fastron": {"grid": {"gamma": [10]}, "train_sizes": [10**12]}}),
                               "models.fastron.train_sizes[0]"),
    "workers-1e9": (_spec(workers=10**9), "workers"),
    "threads-1e6": (_spec(threads=10**6), "threads"),
    "data-seed-negative": (_spec(data_seed=-1), "data_seed"),
    "grid-1e8-points": (_spec(models={"fastron": {k: list(range(1, 101)) for k in
                                                  ("gamma", "beta", "max_updates", "kNS")}}), "models"),
    "grid-1001-values": (_spec(models={"fastron": {"gamma": list(range(1, 1002))}}), "models.fastron.gamma"),
    "grid-gamma-inf": (_spec(models={"fastron": {"gamma": [math.inf]}}), "models.fastron.gamma"),
    "grid-threads-1e12": (_spec(models={"deepcollide": {"threads": [10**12]}}), "models.deepcollide.threads"),
}

OUT = "{tmp}/out.json"
PLAN = ["plan", "--scene", "demo", "--checker", "groundtruth", "--start", "random", "--goal", "random"]
PLAN_MODEL = ["plan", "--scene", "demo", "--checker", "{tmp}/m.safetensors", "--start", "random", "--goal", "random"]
BENCH = ["bench", "plan", "--scene", "demo", "--problems", "{tmp}/p.json"]
TRAIN = ["train", "--scene", "demo", "--data", "{tmp}/d.npz", "--model"]

CASES = [
    # ---- thresholds: NaN/inf made a learned checker call everything free
    *[Case(f"plan-threshold-{v}", [*PLAN_MODEL, f"--threshold={v}", "-o", OUT], ["--threshold", "finite"],
           outputs=[OUT]) for v in ("nan", "inf", "-inf", "NaN")],
    *[Case(f"bench-thresholds-{v}", [*BENCH, f"--thresholds={v}", "-o", "{tmp}/b"], ["--thresholds", "finite"],
           outputs=["{tmp}/b"]) for v in ("nan", "0,inf", "-0.5,-inf", ",")],
    # ---- datasets entering eval and train: NaN/inf/out-of-limit rows, empty files
    *[Case(f"eval-dataset-{k}", ["eval", "--model", "{tmp}/m.safetensors", "--data", "{tmp}/bad.npz", "--scene", "demo"],
           names, files={"bad.npz": data, "m.safetensors": MODEL}, outputs=["{tmp}/bad.npz"])
      for k, (data, names) in DATASETS.items()],
    *[Case(f"train-{m}-dataset-{k}", [*TRAIN[:4], "{tmp}/bad.npz", "--model", m, "-o", "{tmp}/m2.safetensors"],
           names, files={"bad.npz": data}, outputs=["{tmp}/m2.safetensors"])
      for k, (data, names) in DATASETS.items() for m in ("fastron", "deepcollide")],
    *[Case(f"train-noscene-dataset-{k}", ["train", "--data", "{tmp}/bad.npz", "--model", "fastron", "-o",
                                          "{tmp}/m2.safetensors"], names, files={"bad.npz": data},
           outputs=["{tmp}/m2.safetensors"]) for k, (data, names) in DATASETS.items()],
    *[Case(f"train-second-dataset-{k}", [*TRAIN[:4], "{tmp}/d.npz", "{tmp}/bad.npz", "--model", "fastron", "-o",
                                         "{tmp}/m2.safetensors"], names, files={"d.npz": GOOD, "bad.npz": data},
           outputs=["{tmp}/m2.safetensors"]) for k, (data, names) in DATASETS.items() if k != "empty"],
    Case("data-n-0", ["data", "--scene", "demo", "-n", "0", "-o", "{tmp}/x.npz"], ["-n", "positive"],
         outputs=["{tmp}/x.npz"]),
    # ---- train --set: NaN, inf, out of range, absurd; refused before any training, naming the key
    *[Case(f"train-{m}-set-{kv}", [*TRAIN, m, "--set", kv, "-o", "{tmp}/m2.safetensors"], [kv.split("=")[0]],
           files={"d.npz": GOOD}, outputs=["{tmp}/m2.safetensors"])
      for m, kvs in {
          "deepcollide": ["sigma=nan", "sigma=inf", "sigma=1e9", "beta=inf", "beta=nan", "lr=inf", "lr=nan", "lr=1e6",
                          "lr_min=nan", "weight_decay=inf", "validation_fraction=nan", "threads=1e12",
                          "threads=-2", "L=1e400", "L=100", "L=nan", "width=1e9", "width=0", "epochs=1e12",
                          "epochs=inf", "patience=1e12", "batch_size=1e12", "seed=-1", "seed=4294967296"],
          "fastron": ["gamma=inf", "gamma=nan", "gamma=1e300", "beta=inf", "beta=nan", "sigma=inf", "sigma=100",
                      "max_updates=1e12", "max_support_points=1e12", "allowance=1e12", "active_rounds=1e9",
                      "kNS=1e9", "seed=-1", "seed=1e300"],
      }.items() for kv in kvs],
    # ---- counts, seeds, workers, time limits, for every command that takes them
    *[Case(f"{cmd}-n-{v}", [*argv, v, *rest], [flag], outputs=[out])
      for cmd, argv, rest, flag, out in [
          ("data", ["data", "--scene", "demo", "-n"], ["-o", "{tmp}/x.npz"], "-n", "{tmp}/x.npz"),
          ("demo", ["demo", "-n"], ["-o", "{tmp}/demo"], "-n", "{tmp}/demo"),
          ("occupancy", ["scene", "show", "demo", "--occupancy"], [], "--occupancy", "{tmp}/none"),
          ("obstacles", ["scene", "generate", "--arms", "1", "--obstacles"], ["-o", "{tmp}/s.yaml"], "--obstacles",
           "{tmp}/s.yaml"),
          ("arms", ["scene", "generate", "--obstacles", "1", "--arms"], ["-o", "{tmp}/s.yaml"], "--arms",
           "{tmp}/s.yaml"),
          ("problems-k", ["problems", "--scene", "demo", "-o", "{tmp}/p.json", "-k"], [], "-k", "{tmp}/p.json"),
          ("bench-runs", [*BENCH, "-o", "{tmp}/b", "--runs"], [], "--runs", "{tmp}/b"),
      ] for v in ("1e400", "-1", "1.5", "nan", "1e12")],
    Case("demo-n-5", ["demo", "-n", "5", "-o", "{tmp}/demo"], ["-n", "10"], outputs=["{tmp}/demo"]),
    *[Case(f"{cmd}-seed-{v}", [*argv, "--seed", v], ["--seed", "2**32 - 1"], outputs=[out])
      for cmd, argv, out in [
          ("data", ["data", "--scene", "demo", "-n", "5", "-o", "{tmp}/x.npz"], "{tmp}/x.npz"),
          ("plan", [*PLAN, "-o", OUT], OUT),
          ("bench", [*BENCH, "-o", "{tmp}/b"], "{tmp}/b"),
          ("demo", ["demo", "-o", "{tmp}/demo"], "{tmp}/demo"),
          ("problems", ["problems", "--scene", "demo", "-k", "1", "-o", "{tmp}/p.json"], "{tmp}/p.json"),
          ("train", [*TRAIN, "fastron", "-o", "{tmp}/m2.safetensors"], "{tmp}/m2.safetensors"),
          ("generate", ["scene", "generate", "--arms", "1", "--obstacles", "1", "-o", "{tmp}/s.yaml"], "{tmp}/s.yaml"),
          ("show", ["scene", "show", "demo", "--occupancy", "5"], "{tmp}/none"),
      ] for v in ("-1", "4294967296", "1e400", "nan")],
    *[Case(f"{cmd}-workers-{v}", [*argv, "--workers", v], ["--workers"], outputs=[out])
      for cmd, argv, out in [
          ("data", ["data", "--scene", "demo", "-n", "5", "-o", "{tmp}/x.npz"], "{tmp}/x.npz"),
          ("plan", [*PLAN, "-o", OUT, "--harvest", "{tmp}/h.npz"], "{tmp}/h.npz"),
          ("show", ["scene", "show", "demo", "--occupancy", "5"], "{tmp}/none"),
      ] for v in ("0", "-3", "100000", "1e12")],
    *[Case(f"{cmd}-{flag[2:]}-{v}", [*argv, flag, v], [flag, "seconds"], outputs=[out])
      for cmd, argv, flag, out in [
          ("plan", [*PLAN, "-o", OUT], "--time", OUT),
          ("plan-certify", [*PLAN, "--certify", "groundtruth", "-o", OUT], "--time", OUT),
          ("bench", [*BENCH, "-o", "{tmp}/b"], "--time", "{tmp}/b"),
          ("bench", [*BENCH, "-o", "{tmp}/b"], "--repair-time", "{tmp}/b"),
          ("demo", ["demo", "-o", "{tmp}/demo"], "--time", "{tmp}/demo"),
          ("problems", ["problems", "--scene", "demo", "-k", "1", "-o", "{tmp}/p.json"], "--time", "{tmp}/p.json"),
      ] for v in ("-1", "0", "inf", "nan", "1e10", "soon")],
    *[Case(f"plan-verify-resolution-{v}", [*PLAN, "--verify", "--verify-resolution", v, "-o", OUT],
           ["--verify-resolution"], outputs=[OUT]) for v in ("nan", "inf", "-0.1", "0")],
    # ---- scene geometry: sizes and positions bounded (PyBullet labels huge shapes wrongly)
    *[Case(f"scene-{k}-{cmd}", [*argv[:pos], "{tmp}/s.yaml", *argv[pos:]], ["s.yaml", fld],
           files={"s.yaml": _scene(change, value)}, outputs=out)
      for k, (change, value, fld) in SCENES.items()
      for cmd, argv, pos, out in [("show", ["scene", "show"], 2, []),
                                  ("data", ["data", "--scene", "-n", "5", "-o", "{tmp}/x.npz"], 2, ["{tmp}/x.npz"])]],
    # ---- sweep specs: bounds checked before anything is allocated
    *[Case(f"sweep-{k}", ["sweep", "{tmp}/spec.yaml", "-o", "{tmp}/sw"], ["spec.yaml", fld],
           files={"spec.yaml": text}, outputs=["{tmp}/sw"]) for k, (text, fld) in SPECS.items()],
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_refused(case: Case, tmp_path: Path) -> None:
    refused(case, tmp_path)


def test_case_ids_are_unique() -> None:
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))


# --------------------------------------------------------------------------- Python API


@pytest.fixture(scope="module")
def fastron():
    return _fitted_fastron()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "0.5", None, True])
def test_model_threshold_must_be_finite(fastron, value) -> None:
    """A NaN threshold made ``score > threshold`` False everywhere: a checker calling all free."""
    from dcplan.models import make_model

    model, q = fastron
    before = model.collides(q).copy()
    with pytest.raises(ModelError, match="threshold"):
        model.threshold = value
    assert model.threshold == 0.0
    assert np.array_equal(model.collides(q), before) and before.any()
    with pytest.raises(ModelError, match="threshold"):
        make_model("fastron", DEMO, threshold=value)


def test_planning_with_nan_threshold_is_refused(fastron) -> None:
    """The benchmark's threshold sweep and the CLI go through the same setter: refused up front."""
    from dcplan.planbench import CheckerEntry

    model, _ = fastron
    entry = CheckerEntry("fastron@nan", model, math.nan)
    with pytest.raises(ModelError, match="threshold"):
        entry.activate()
    assert model.threshold == 0.0


def test_model_threshold_accepts_numbers(fastron) -> None:
    model, q = fastron
    try:
        model.threshold = np.float32(-0.25)
        assert model.threshold == -0.25 and isinstance(model.threshold, float)
        model.threshold = 1
        assert model.collides(q).sum() <= (model.score(q) > 0).sum()
    finally:
        model.threshold = 0.0


def test_benchmark_refuses_bad_time_before_any_run(tmp_path: Path, gt) -> None:
    """``--time -1`` wrote a full benchmark with every run 'start or goal invalid'."""
    from dcplan.planbench import CheckerEntry, run_plan_benchmark
    from dcplan.problems import ProblemSet

    q = np.zeros((1, DEMO.dof))
    problems = ProblemSet("demo", DEMO.fingerprint, q, q)
    entry = CheckerEntry("groundtruth", gt)
    for kwargs in ({"time": -1.0}, {"time": math.inf}, {"time": math.nan}, {"repair_time": math.nan},
                   {"runs": 0}):
        with pytest.raises(PlanningError, match=next(iter(kwargs))):
            run_plan_benchmark(DEMO, problems, [entry], ["RRTConnect"], out_dir=tmp_path / "b", progress=False,
                               **kwargs)  # type: ignore[arg-type]
    assert not (tmp_path / "b").exists()


def test_benchmark_run_does_not_swallow_request_errors(tmp_path: Path, monkeypatch) -> None:
    """Only a colliding start or goal is a per-run outcome; any other PlanningError stops the run."""
    import dcplan.planning
    from dcplan.errors import CollidingEndpointError
    from dcplan.planbench import CheckerEntry, run_plan_benchmark
    from dcplan.problems import ProblemSet

    class Always:  # a checker calling everything free (the planner is replaced below)
        n_checked, seconds = 0, 0.0

    def failing(*args, **kwargs):
        raise PlanningError("preset: something about the whole request")

    def colliding(*args, **kwargs):
        raise CollidingEndpointError("start configuration is in collision according to the checker (x)")

    q = np.zeros((1, DEMO.dof))
    problems = ProblemSet("demo", DEMO.fingerprint, q, q)
    monkeypatch.setattr(dcplan.planning, "plan", failing)
    with pytest.raises(PlanningError, match="whole request"):
        run_plan_benchmark(DEMO, problems, [CheckerEntry("x", Always())], ["RRTConnect"], out_dir=tmp_path / "b",
                           progress=False, repair=False)
    assert not (tmp_path / "b").exists()
    monkeypatch.setattr(dcplan.planning, "plan", colliding)
    rows = run_plan_benchmark(DEMO, problems, [CheckerEntry("x", Always())], ["RRTConnect"], progress=False,
                              repair=False)
    assert [r["status"] for r in rows] == ["start or goal invalid"]


@pytest.mark.parametrize("time", [math.inf, math.nan, -1.0, 0.0, 1e10, "5"])
def test_plan_and_certify_refuse_bad_time(time, gt) -> None:
    """``--time inf`` timed out at once (OMPL's clock overflows); the API refuses it too."""
    from dcplan.planning import plan
    from dcplan.planning.certify import Certifier

    q = np.zeros(DEMO.dof)
    with pytest.raises(PlanningError, match="time"):
        plan(DEMO, gt, q, q, time=time)
    with pytest.raises(PlanningError, match="time"):
        Certifier(DEMO, gt, None, strategy="groundtruth").query(q, q, time=time)


def test_repair_time_is_checked_even_without_a_repair(gt) -> None:
    from dcplan.planning import verify_and_repair

    w = np.zeros((2, DEMO.dof))
    with pytest.raises(PlanningError, match="repair time"):
        verify_and_repair(DEMO, w, gt, 0.05, do_repair=True, time=math.nan)


def test_dataset_loader_names_file_and_row(tmp_path: Path) -> None:
    from dcplan.dataset import Dataset

    for name, (data, words) in DATASETS.items():
        path = tmp_path / "bad.npz"
        path.write_bytes(data)
        with pytest.raises(DatasetError) as exc:
            Dataset.load(path, DEMO)
        assert all(w in str(exc.value) for w in words), (name, str(exc.value))
    path.write_bytes(GOOD)
    assert len(Dataset.load(path, DEMO)) == 40


def test_fit_refuses_rows_outside_the_limits() -> None:
    from dcplan.dataset import Dataset
    from dcplan.models import make_model

    ds = Dataset(_q_with(5, 3, 7.5), np.zeros(40, bool), DEMO.fingerprint, "demo")
    with pytest.raises(DatasetError, match="row 5: joint 3"):
        make_model("fastron", DEMO).fit(ds)


def test_inference_timings_refuse_an_empty_batch(fastron) -> None:
    from dcplan.metrics import inference_timings

    with pytest.raises(ConfigurationError, match="at least one configuration"):
        inference_timings(fastron[0], np.zeros((0, DEMO.dof)))


def test_labelling_uses_no_more_processes_than_chunks(monkeypatch) -> None:
    """``--workers`` is capped at the work available (here 40 configurations: 2 chunks of 32)."""
    import dcplan.groundtruth as groundtruth

    made: list[int] = []

    class Pool:
        def __init__(self, scene, workers):
            made.append(workers)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

        def label(self, q, progress=False, chunk=None):
            return np.zeros(len(q), bool)

    monkeypatch.setattr(groundtruth, "LabelPool", Pool)
    groundtruth.label(DEMO, np.zeros((40, DEMO.dof)), workers=200)
    assert made == [2]


@pytest.mark.parametrize("value", [100.0, 1e-3])
def test_scene_sizes_within_bounds_are_accepted(value: float) -> None:
    from dcplan.scene import scene_from_dict

    data = yaml.safe_load(_scene("obstacles.1.radius", value))
    data["obstacles"][2]["position"] = [1000.0, -1000.0, 0.5]
    s = scene_from_dict(data)
    assert s.obstacles[1].radius == value and s.obstacles[2].position[0] == 1000.0


def test_sweep_task_count_is_computed_without_building_tasks() -> None:
    from dcplan.sweep.spec import count_tasks, spec_from_dict

    spec = spec_from_dict(yaml.safe_load(_spec(
        train_sizes=[100, 200, 300], repeats=2,
        models={"fastron": {"grid": {"gamma": [1, 10], "beta": [1, 10, 100]}, "train_sizes": [100, 300]},
                "deepcollide": {"L": [4, 8]}})))
    assert count_tasks(spec) == len(spec.tasks()) == 2 * (2 * 6 + 3 * 2)


@pytest.mark.parametrize("key,value", [("gamma", math.inf), ("threads", 10**12), ("seed", -1), ("width", 10**9)])
def test_model_settings_api_refuses_absurd_values(key: str, value: object) -> None:
    from dcplan.models import make_model

    kind = "fastron" if key == "gamma" else "deepcollide"
    with pytest.raises(ModelError, match=key):
        make_model(kind, DEMO, **{key: value})
