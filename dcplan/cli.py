"""The ``dcplan`` command. Thin: parses arguments, calls the library, prints.

Every user error (bad scene file, bad argument, mismatched dataset) ends in one line on stderr,
``dcplan: error: ...``, and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .errors import DcplanError

Handler = Callable[[argparse.Namespace], int]


#: The largest count (-n, -k, --occupancy, --obstacles, ...) accepted: 1e8 configurations of 21 DoF
#: are 17 GB of float64 already; the paper's largest data sets have 1e6 samples.
MAX_COUNT = 10**8
_COUNT = "1e8"
#: The most labelling processes: each holds a PyBullet world (~50 MB); ``label`` also caps them at
#: the work available (one chunk each at least).
MAX_WORKERS = 256
#: Seeds go to numpy (the generator's legacy ``np.random.seed`` takes [0, 2**32 - 1]), torch and OMPL.
MAX_SEED = 2**32 - 1


def _integer(text: str, lo: int, hi: int, what: str) -> int:
    """``text`` as an integer in [lo, hi] ("1e4" style allowed); ArgumentTypeError saying ``what``."""
    text = text.strip()
    v: int | None
    try:
        if "e" in text.lower():
            f = float(text)
            if not (math.isfinite(f) and f == int(f)):
                raise ValueError(text)
            v = int(f)
        else:
            v = int(text)
    except (ValueError, OverflowError):
        v = None
    if v is None or not lo <= v <= hi:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    return _integer(text, 1, MAX_COUNT, f"a positive integer up to {_COUNT}")


def _count(text: str) -> int:
    return _integer(text, 0, MAX_COUNT, f"a non-negative integer up to {_COUNT}")


def _seed(text: str) -> int:
    return _integer(text, 0, MAX_SEED, "an integer in [0, 2**32 - 1]")


def _workers(text: str) -> int:
    return _integer(text, 1, MAX_WORKERS, f"an integer in [1, {MAX_WORKERS}]")


def _training_count(text: str) -> int:
    """``dcplan demo -n``: enough samples for a validation split (DeepCollide keeps 5 %)."""
    return _integer(text, 10, MAX_COUNT, f"an integer in [10, {_COUNT}]")


def _number(text: str, ok: Callable[[float], bool], expected: str) -> float:
    """``text`` as a float when ``ok`` accepts it; ArgumentTypeError "expected EXPECTED, got TEXT"
    otherwise (a non-number is NaN, which no bound accepts)."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not ok(v):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return v


def _seconds(text: str) -> float:
    """A time limit: a positive number of seconds up to MAX_SECONDS (no NaN, no inf)."""
    from .planning.space import MAX_SECONDS

    return _number(text, lambda v: 0 < v <= MAX_SECONDS, f"a positive number of seconds up to {MAX_SECONDS:.0f}")


def _finite(text: str) -> float:
    """A finite number (a decision threshold: NaN would make a learned checker call everything free)."""
    return _number(text, math.isfinite, "a finite number")


def _probability(text: str) -> float:
    """``--max-false-free``: a probability in the open interval (0, 1) (no NaN)."""
    return _number(text, lambda v: 0.0 < v < 1.0, "a probability in (0, 1), e.g. 0.05")


def _probability_list(text: str) -> list[float]:
    """Comma-separated probabilities in (0, 1), at least one."""
    parts = [v for v in text.split(",") if v.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected comma-separated probabilities in (0, 1), got {text!r}")
    return [_probability(v) for v in parts]


def _metres(text: str) -> float:
    """A distance in metres >= 0, finite."""
    return _number(text, lambda v: math.isfinite(v) and v >= 0, "a distance in metres >= 0")


def _factor(text: str) -> float:
    """A resolution factor: a finite number >= 1."""
    return _number(text, lambda v: math.isfinite(v) and v >= 1, "a number >= 1")


def _radians(text: str) -> float:
    """A joint-space radius in radians > 0, finite."""
    return _number(text, lambda v: math.isfinite(v) and v > 0, "a radius in radians > 0")


# --------------------------------------------------------------------------- scene


def cmd_scene_generate(args: argparse.Namespace) -> int:
    from .files import check_output
    from .generator import generate
    from .scene import save_scene

    check_output(args.output, "-o")
    scene = generate(args.arms, args.obstacles, args.arrangement, args.seed, name=args.name)
    save_scene(scene, args.output)
    print(f"wrote {args.output}: {scene.name}, {len(scene.arms)} arms ({scene.dof} DoF), "
          f"{len(scene.obstacles)} obstacles, fingerprint {scene.fingerprint}")
    return 0


def cmd_scene_show(args: argparse.Namespace) -> int:
    scene = scene_argument(args.scene, "NAME_OR_FILE")
    n_box = sum(o.shape == "box" for o in scene.obstacles)
    info: dict[str, object] = {
        "name": scene.name,
        "file": scene.source,
        "fingerprint": scene.fingerprint,
        "robot": scene.robot.urdf,
        "arms": len(scene.arms),
        "dof": scene.dof,
        "obstacles": len(scene.obstacles),
        "boxes": n_box,
        "spheres": len(scene.obstacles) - n_box,
        "self_collision": scene.collision.self_collision,
        "floor": scene.collision.floor,
        "provenance": {k: v for k, v in scene.provenance.items() if k != "obstacle_euler"},
    }
    if args.occupancy:
        from .dataset import sample_uniform

        ds = sample_uniform(scene, args.occupancy, seed=args.seed, workers=args.workers, progress=not args.json)
        info["occupancy"] = ds.occupancy
        info["occupancy_samples"] = args.occupancy
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"scene {scene.name}  ({scene.source})")
    print(f"  fingerprint   {scene.fingerprint}")
    print(f"  robot         {scene.robot.urdf}, {scene.robot.dof} joints per arm")
    print(f"  arms          {len(scene.arms)} ({scene.dof} DoF)")
    for i, a in enumerate(scene.arms):
        print(f"    arm {i}: base ({a.base[0]:+.3f}, {a.base[1]:+.3f}, {a.base[2]:+.3f}) m, yaw {np.degrees(a.yaw):.1f} deg")
    print(f"  obstacles     {len(scene.obstacles)} ({n_box} boxes, {len(scene.obstacles) - n_box} spheres)")
    print(f"  rules         self_collision={scene.collision.self_collision} floor={scene.collision.floor}")
    if info["provenance"]:
        print(f"  provenance    {info['provenance']}")
    if args.occupancy:
        print(f"  occupancy     {100 * info['occupancy']:.1f} % of {args.occupancy} uniform samples in collision")  # type: ignore[operator]
    return 0


def cmd_scene_list(args: argparse.Namespace) -> int:
    from .scene import list_scenes

    for name in list_scenes():
        print(name)
    return 0


# --------------------------------------------------------------------------- data


def cmd_data(args: argparse.Namespace) -> int:
    from .dataset import sample_uniform
    from .files import check_output

    check_output(args.output, "-o")
    scene = scene_argument(args.scene)
    around = None
    if args.around is not None:
        around = _parse_configuration(args.around, "around", scene)
        if around is None:
            raise DcplanError("--around: expected comma-separated joint values in radians, not 'random'")
        from .planning.plan import as_configuration

        around = as_configuration(scene, around, "--around")
    elif args.radius is not None:
        raise DcplanError("--radius applies to --around Q")
    ds = sample_uniform(scene, args.n, seed=args.seed, workers=args.workers, progress=True,
                        clearance=args.clearance, around=around, radius=args.radius)
    ds.save(args.output)
    margin = (f" within {ds.clearance:g} m (exact: {100 * ds.exact.mean():.1f} %, kept as collides_exact)"
              if ds.clearance else "")
    print(f"wrote {args.output}: {len(ds)} {ds.source} configurations of {scene.name} ({scene.dof} DoF), "
          f"occupancy {100 * ds.occupancy:.1f} % in collision{margin}")
    return 0


def scene_argument(value: str, argument: str = "--scene") -> Any:
    """The scene ``argument`` (``--scene`` or a positional NAME_OR_FILE) names: a file or a shipped short name.

    A name that resolves to nothing is refused naming the argument; a file with bad contents is
    refused naming the file and field (see :func:`dcplan.scene.load_scene`).
    """
    from .errors import SceneError
    from .scene import load_scene, resolve_scene

    try:
        path = resolve_scene(value)
    except SceneError as exc:
        raise SceneError(argument, "", str(exc)) from None
    return load_scene(path)


# --------------------------------------------------------------------------- parser


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's promise: a usage error is one line on stderr, exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_safety_flags(parser: argparse.ArgumentParser, many: bool) -> None:
    """The safety knob's flags (``--max-false-free``, ``--recheck``, ``--trust-endpoints``) of ``plan``
    (``many`` False: one EPS) and ``bench plan`` (``many`` True: a list of EPS, one entry each)."""
    if many:
        parser.add_argument("--max-false-free", type=_probability_list, default=None, metavar="EPS,EPS,...",
                            help="the safety knob: one entry per EPS, each learned checker at the threshold its "
                                 "calibration gives for P(collides | says free) <= EPS")
    else:
        parser.add_argument("--max-false-free", type=_probability, default=None, metavar="EPS",
                            help="the safety knob: the threshold from the model's calibration at which a state the "
                                 "model calls free collides with probability <= EPS on held-out data (e.g. 0.05)")
    parser.add_argument("--recheck", type=_factor, default=None, metavar="FACTOR",
                        help="re-check each found path with the learned checker at the planning resolution / FACTOR "
                             "(one batched call) and plan again, within --time, while it fails")
    parser.add_argument("--trust-endpoints", type=_radians, default=None, metavar="RADIUS",
                        help="states within RADIUS rad of the start or goal (of each problem) are taken as free "
                             "although the learned checker calls them colliding (the user's word, at the user's risk)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dcplan", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    scene = sub.add_parser("scene", help="generate, show and list scenes")
    scene_sub = scene.add_subparsers(dest="scene_command", required=True, metavar="ACTION")
    gen = scene_sub.add_parser("generate", help="generate a scene with the paper's generator")
    gen.add_argument("--arms", type=_positive_int, required=True, help="number of Kuka iiwa arms")
    gen.add_argument("--obstacles", type=_count, required=True, help="number of obstacles (cubes and spheres alternate)")
    gen.add_argument("--arrangement", choices=["default", "close", "far"], default="default",
                     help="base distances: default 0.5-5.0 m, close 0.5-2.0 m, far 2.0-5.0 m")
    gen.add_argument("--seed", type=_seed, default=0, help="numpy legacy seed (the paper's draw order)")
    gen.add_argument("--name", default=None, help="scene name written into the file")
    gen.add_argument("-o", "--output", type=Path, required=True, help="scene file to write (YAML)")
    gen.set_defaults(func=cmd_scene_generate)

    show = scene_sub.add_parser("show", help="print a summary of a scene")
    show.add_argument("scene", metavar="NAME_OR_FILE", help="short name (paper/pareto-0) or YAML file")
    show.add_argument("--occupancy", type=_count, default=0, metavar="N",
                      help="also estimate the fraction of C-space in collision from N uniform samples")
    show.add_argument("--seed", type=_seed, default=0, help="seed of the occupancy samples")
    show.add_argument("--workers", type=_workers, default=None, help="labelling processes (default: all cores)")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(func=cmd_scene_show)

    lst = scene_sub.add_parser("list", help="list the shipped scenes' short names")
    lst.set_defaults(func=cmd_scene_list)

    data = sub.add_parser("data", help="sample uniform configurations and label them with ground truth")
    data.add_argument("--scene", required=True, help="short name or YAML file")
    data.add_argument("-n", type=_positive_int, required=True, help="number of configurations (1e4 style allowed)")
    data.add_argument("--seed", type=_seed, default=0, help="sampling seed")
    data.add_argument("--workers", type=_workers, default=None, help="labelling processes (default: all cores)")
    data.add_argument("--clearance", type=_metres, default=0.0, metavar="METRES",
                      help="label a configuration colliding when any checked pair is closer than METRES (a safety "
                           "margin to train on; default 0: exact labels, which the file keeps as collides_exact)")
    data.add_argument("--around", type=_configuration_arg, default=None, metavar="Q",
                      help="sample in the joint-space ball of --radius around Q (comma-separated radians), e.g. an "
                           "endpoint the model wrongly calls colliding, instead of uniformly")
    data.add_argument("--radius", type=_radians, default=None, metavar="RAD",
                      help="radius of the --around ball, radians (default 0.3)")
    data.add_argument("-o", "--output", type=Path, required=True, help="dataset file to write (.npz)")
    data.set_defaults(func=cmd_data)

    for register in EXTRA_COMMANDS:
        register(sub)
    return parser


#: Functions ``register(subparsers)`` that add more commands (train, eval, plan, view, ...).
EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


# --------------------------------------------------------------------------- sweep, report


def cmd_sweep(args: argparse.Namespace) -> int:
    from .files import check_output
    from .sweep import load_spec, run_sweep
    from .sweep.runner import ROWS

    check_output(args.output, "-o", folder=True, inside=("sweep.json", ROWS))
    spec = load_spec(args.spec, args.profile)
    n = len(spec.tasks())
    print(f"sweep {spec.name} ({spec.profile}): {n} tasks on {len(spec.scenes)} scenes -> {args.output}", flush=True)
    rows = run_sweep(spec, args.output, executor=args.executor, address=args.address)
    print(f"{len(rows)} of {n} rows in {args.output}/rows.jsonl; next: dcplan report {args.output}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .files import check_output
    from .sweep.report import make_report

    check_output(Path(args.dir) / "REPORT.md", "DIR")
    path = make_report(args.dir)
    print(f"wrote {path} (and its figures beside it)")
    return 0


def _register_sweep(sub: argparse._SubParsersAction) -> None:
    sw = sub.add_parser("sweep", help="run a sweep spec (benchmarks/sweeps/*.yaml) locally or on Ray")
    sw.add_argument("spec", type=Path, metavar="SPEC", help="sweep spec file (YAML)")
    sw.add_argument("--profile", default="quick", help="profile in the spec (quick or full)")
    sw.add_argument("--executor", choices=["local", "ray"], default="local",
                    help="local process pool (default) or Ray (pip install 'dcplan[ray]')")
    sw.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray instance)")
    sw.add_argument("-o", "--output", type=Path, required=True, help="folder for sweep.json and rows.jsonl (resumable)")
    sw.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="draw a sweep's figures and write DIR/REPORT.md")
    rp.add_argument("dir", type=Path, metavar="DIR", help="a sweep output folder")
    rp.set_defaults(func=cmd_report)


EXTRA_COMMANDS.append(_register_sweep)


# --------------------------------------------------------------------------- view


def _view_positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def cmd_view(args: argparse.Namespace) -> int:
    from . import viz
    from .pathfile import read_path
    from .scene import load_shipped_scene

    if args.html is not None and args.zmq_url is not None:
        raise DcplanError("--zmq-url is for the live viewer; leave it out with --html (the file needs no server)")
    if args.html is not None:
        from .files import check_output

        check_output(args.html, "--html")
    path_file = read_path(args.path) if args.path is not None else None
    if args.scene is not None:
        scene = scene_argument(args.scene)
    elif path_file is not None and path_file.scene is not None:  # read from a file: a shipped name only
        scene = load_shipped_scene(path_file.scene, path_file.source, "scene")
    else:
        raise DcplanError("view: give --scene NAME_OR_FILE" + (f" ({args.path} names no scene)" if args.path else ""))
    waypoints = path_file.check(scene) if path_file is not None else None
    options = {"step": args.step, "fps": args.fps, "trace": args.trace, "collisions": args.collisions}
    if args.html is not None:
        drawing = viz.write_html(scene, waypoints, args.html, **options)
        what = "a still picture"
        if drawing.animated:
            hit = len(drawing.colliding_frames)
            what = (f"{len(drawing.frames)} frames ({drawing.duration:.1f} s), "
                    + (f"{hit} in collision under ground truth (red)" if hit else "none in collision"))
            if drawing.coarsened_from:
                what += (f"; the path's {drawing.coarsened_from} waypoints are too many to animate each, "
                         "so the frames are an even sample of them (a frame is red if any waypoint it stands for collides)")
        print(f"wrote {args.html}: {scene.name}, {what}")
        if args.open:
            viz.open_file(args.html)
        return 0
    viz.serve(scene, waypoints, zmq_url=args.zmq_url, open_browser=args.open,
              log=lambda line: print(line, flush=True), **options)
    return 0


def _register_view(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="show a scene and a path in meshcat: live (until Ctrl-C) or as one HTML file")
    v.add_argument("--scene", default=None, metavar="NAME_OR_FILE",
                   help="short name (demo, paper/pareto-0) or YAML file (default: the scene the path file names)")
    v.add_argument("--path", type=Path, default=None, metavar="PATH.json",
                   help="path file: a JSON list of configurations, or an object with 'waypoints' (radians)")
    v.add_argument("--html", type=Path, default=None, metavar="OUT.html",
                   help="write one self-contained HTML file (works offline) and exit, instead of serving live")
    v.add_argument("--open", action="store_true", help="open the page in the default browser")
    v.add_argument("--zmq-url", default=None, metavar="URL",
                   help="attach to a running meshcat server (e.g. tcp://127.0.0.1:6000) instead of starting one")
    v.add_argument("--step", type=_view_positive_float, default=0.02, metavar="RAD",
                   help="largest joint move between two animation frames, radians (default 0.02)")
    v.add_argument("--fps", type=_view_positive_float, default=30.0, help="animation frames per second (default 30)")
    v.add_argument("--trace", action=argparse.BooleanOptionalAction, default=True,
                   help="draw each arm's flange trace along the path (default: on)")
    v.add_argument("--collisions", action=argparse.BooleanOptionalAction, default=True,
                   help="check every frame with ground truth and draw colliding links red (default: on)")
    v.set_defaults(func=cmd_view)


EXTRA_COMMANDS.append(_register_view)


# --------------------------------------------------------------------------- plan


def _configuration_arg(text: str) -> str:
    return text.strip()


def _parse_configuration(text: str, what: str, scene: object) -> "np.ndarray | None":
    """``random`` -> None; otherwise comma-separated radians (length is checked by plan())."""
    from .errors import ConfigurationError

    if text.lower() == "random":
        return None
    try:
        return np.array([float(v) for v in text.replace(" ", "").split(",") if v != ""], dtype=np.float64)
    except ValueError:
        raise ConfigurationError(
            f"--{what}: expected 'random' or comma-separated joint values in radians, got {text!r}"
        ) from None


def _stages_arg(text: str) -> "tuple[int, ...] | str":
    """``--motion-batches``: 'doubling', 'one' (one call per edge) or comma-separated leading sizes."""
    text = text.strip().lower()
    if text == "doubling":
        return text
    if text == "one":
        return ()
    try:
        sizes = tuple(int(v) for v in text.split(","))
    except ValueError:
        sizes = ()
    if not sizes or any(k < 1 for k in sizes):
        raise argparse.ArgumentTypeError(
            f"expected 'doubling', 'one' or comma-separated batch sizes >= 1, got {text!r}")
    return sizes


def load_checker(spec: str, scene: object, threshold: float | None = None) -> tuple[object, str]:
    """The checker named on the command line: ``groundtruth`` or a model file; and its label."""
    from .groundtruth import GroundTruth

    if spec.lower() in ("groundtruth", "ground-truth", "gt"):
        if threshold is not None:
            raise DcplanError("--threshold applies to a learned checker, not to groundtruth")
        return GroundTruth(scene), "groundtruth"  # type: ignore[arg-type]
    path = Path(spec)
    from .demo import DEFAULT_CHECKERS

    if not path.exists() and spec.lower() in DEFAULT_CHECKERS:
        from .demo import default_model, default_model_path, default_train_size

        kind = spec.lower()
        n_train = default_train_size(kind)
        cached = default_model_path(scene, kind, n_train)  # type: ignore[arg-type]
        if not cached.exists():
            print(f"no cached {kind} model for {scene.name}: training one on {n_train} uniform samples "  # type: ignore[attr-defined]
                  f"(as dcplan demo does) -> {cached}", file=sys.stderr, flush=True)
        model, _ = default_model(scene, kind, n_train, progress=True)  # type: ignore[arg-type]
        if threshold is not None:
            model.threshold = float(threshold)
        return model, f"{kind} ({cached})"
    if not path.exists():
        raise DcplanError(f"--checker: {spec!r} is neither 'groundtruth', {', '.join(map(repr, DEFAULT_CHECKERS))} "
                          "nor an existing model file")
    from .models import load_model

    model = load_model(path, scene)  # type: ignore[arg-type]
    if threshold is not None:
        model.threshold = float(threshold)
    return model, f"{model.kind} ({path})"


def _set_max_false_free(checker: object, eps: float, threshold: float | None) -> float:
    """``--max-false-free EPS``: set a learned checker's threshold from its calibration; returns it."""
    from .groundtruth import GroundTruth

    if threshold is not None:
        raise DcplanError("--max-false-free and --threshold both set the threshold: give one")
    if isinstance(checker, GroundTruth):
        raise DcplanError("--max-false-free applies to a learned checker, not to groundtruth")
    t = checker.threshold_for(eps)  # type: ignore[attr-defined]
    checker.threshold = t  # type: ignore[attr-defined]
    return t


def _check_plan_outputs(args: argparse.Namespace, scene: object) -> None:
    """Before any work: every file ``dcplan plan`` writes can be written, each its own file, and
    an existing ``--harvest`` file is a dataset of this scene (the harvest appends to it)."""
    from .files import check_outputs

    check_outputs([("-o", args.output), ("--html", args.html), ("--harvest", args.harvest), ("--memory", args.memory)])
    if args.harvest is not None and args.certify is None and args.harvest.exists():
        from .dataset import Dataset
        from .errors import DatasetError

        try:
            Dataset.load(args.harvest, scene)  # type: ignore[arg-type]
        except DatasetError as exc:
            raise DatasetError(f"--harvest: {exc} (the harvest appends to a dataset of this scene)") from None


def _exact_tolerance(text: str) -> float:
    """A grazing tolerance: a finite number of metres > 0."""
    return _number(text, lambda v: math.isfinite(v) and v > 0, "a finite distance > 0 metres")


def _exact_summary(v: Any) -> str:
    """One line for an exact verdict (:class:`dcplan.planning.exact.Certification`)."""
    if v.verdict == "certified":
        return "CERTIFIED collision-free along the whole path"
    if v.verdict == "colliding":
        return f"IN COLLISION in segment {v.first_colliding_segment}"
    g = min(v.grazes, key=lambda s: s.distance)
    return (f"NOT CERTIFIABLE: segment {g.segment} passes {g.distance * 1000:.3f} mm from {g.pair} "
            f"(tolerance {v.tolerance * 1000:g} mm)")


def cmd_plan(args: argparse.Namespace) -> int:
    from .files import atomic_write_text
    from .groundtruth import GroundTruth
    from .planning import (
        DEFAULT_VERIFY_FACTOR,
        harvest,
        load_preset,
        plan,
        random_free_configuration,
        verify_and_repair,
    )
    from .planning.checkers import DEFAULT_STAGES

    scene = scene_argument(args.scene)
    preset = load_preset(args.preset)
    if args.tolerance is not None and args.verify != "exact":
        raise DcplanError("--tolerance applies to --verify exact")
    if args.verify == "exact" and args.verify_resolution is not None:
        raise DcplanError("--verify-resolution applies to --verify discrete (exact has no resolution)")
    if args.memory is not None and args.certify is None:
        raise DcplanError("--memory applies to --certify roadmap|lazyprm")
    _check_plan_outputs(args, scene)
    if args.certify is not None:  # before any model is loaded or trained
        from .planning.certify import validate_strategy

        validate_strategy(args.certify)  # (--time is checked by its argument type, _seconds)
    checker, label = load_checker(args.checker, scene, args.threshold)
    if args.max_false_free is not None:
        t = _set_max_false_free(checker, args.max_false_free, args.threshold)
        cal = checker.calibration_  # type: ignore[attr-defined]
        print(f"--max-false-free {args.max_false_free:g}: threshold {t:.3f} from the calibration "
              f"(P(collides | says free) <= {args.max_false_free:g} on {len(cal)} held-out configurations: {cal.source})")
    if args.certify is not None:
        if args.trust_endpoints is not None:
            raise DcplanError("--trust-endpoints does not combine with --certify (ground truth checks the endpoints)")
        return _plan_certified(args, scene, preset, checker, label)
    exact = isinstance(checker, GroundTruth)
    if args.trust_endpoints is not None and exact:
        raise DcplanError("--trust-endpoints applies to a learned checker, not to groundtruth")
    gt = checker if exact else GroundTruth(scene)
    verify = args.verify or args.repair
    rng = np.random.default_rng(args.seed)
    ends = []
    for what in ("start", "goal"):
        q = _parse_configuration(getattr(args, what), what, scene)
        if q is None:  # free under ground truth and under the checker
            q = random_free_configuration(scene, rng, gt, *(() if exact else (checker,)))
        ends.append(q)
    if args.trust_endpoints is not None:
        from .planning.endpoints import TrustedEndpoints

        checker = TrustedEndpoints(checker, ends, args.trust_endpoints)
    planner: Any = plan
    if args.recheck is not None:
        if exact:
            raise DcplanError("--recheck applies to a learned checker, not to groundtruth")
        from functools import partial

        from .planning.recheck import plan_rechecked

        planner = partial(plan_rechecked, factor=args.recheck)
    result = planner(scene, checker, ends[0], ends[1], preset=preset, time=args.time, seed=args.seed,
                     record=bool(args.harvest), ground_truth=gt if verify else None, name=label,
                     stop_on_first=args.first,
                     stages=DEFAULT_STAGES if args.motion_batches is None else args.motion_batches)
    print(f"{preset.name} with {label} in {scene.name}: {result.status.lower()} in "
          f"{result.planning_seconds:.3f} s (+{result.simplify_seconds:.3f} s simplifying), "
          f"{len(result.waypoints)} waypoints, length {result.length:.3f} rad")
    c = result.counts
    print(f"  checker asked: {c.states} states, {c.motions} motions ({c.motion_states} interpolated "
          f"states, {c.invalid_motions} invalid) at {result.resolution:.4f} rad")
    verified: bool | None = None
    grazes: list[Any] = []  # exact verification's uncertifiable places on the returned path
    if verify and result.exact:
        res = args.verify_resolution or result.resolution * DEFAULT_VERIFY_FACTOR
        method = args.verify or "discrete"
        chk = verify_and_repair(scene, result.waypoints, gt, res, do_repair=args.repair, time=args.time, seed=args.seed,
                                method=method, tolerance=args.tolerance)
        v = chk.verification
        if method == "exact":
            print(f"  ground truth, exact ({v.states_checked} checks, {v.seconds:.3f} s): {_exact_summary(v)}")
        else:
            state = "collision-free" if v.valid else f"IN COLLISION from segment {v.first_colliding_segment}"
            print(f"  ground truth at {res:.4f} rad ({v.states_checked} checks): {state}")
        if chk.repair is not None:
            rep = chk.repair
            print(f"  repair: {rep.stretches_replanned} stretches replanned with ground truth in {rep.seconds:.2f} s "
                  f"({rep.ground_truth_checks} checks): {'collision-free' if rep.valid else 'STILL IN COLLISION'}")
        result.waypoints = chk.waypoints
        result.verification = chk.as_dict(result.resolution)
        verified = chk.valid
        if method == "exact" and not chk.valid:  # the returned path is the one verified (repair failed or off)
            grazes = [(s.configuration, s.pair[0]) for s in v.grazes if s.pair is not None]
    data = result.to_json()
    data["checker"] = label
    atomic_write_text(args.output, json.dumps(data, indent=1) + "\n")  # the primary result first
    print(f"wrote {args.output}")
    if args.harvest:
        h = harvest(scene, result.recorder, args.harvest, exact=exact, workers=args.workers, seed=args.seed)  # type: ignore[arg-type]
        what = f"appended to {h.appended_to} existing" if h.appended_to else "new file"
        print(f"  harvested {h.distinct} distinct states ({h.recorded} checks; "
              f"{h.labelled_by_ground_truth} labelled by ground truth) -> {h.path} ({what}, {h.total} in all)")
    if args.html and result.found:
        from .viz import write_html

        write_html(scene, result.waypoints, args.html, grazes=grazes)
        print(f"wrote {args.html}")
    if args.view and result.found:
        from .viz import serve

        serve(scene, result.waypoints)
    return 0 if result.exact and verified is not False else 1


def _plan_certified(args: argparse.Namespace, scene: object, preset: object, checker: object, label: str) -> int:
    """``dcplan plan --certify STRATEGY``: a path ground truth accepts, or exit status 1."""
    from .files import atomic_write_text
    from .groundtruth import GroundTruth
    from .planning import random_free_configuration
    from .planning.certify import Certifier, path_json

    strategy = args.certify
    exact = isinstance(checker, GroundTruth)
    if args.memory is not None and strategy not in ("roadmap", "lazyprm"):
        raise DcplanError(f"--memory: strategy {strategy!r} keeps no memory (use roadmap or lazyprm)")
    if args.verify_resolution is not None:
        raise DcplanError("--verify-resolution: --certify verifies at a quarter of the planning resolution")
    if args.harvest is not None:
        raise DcplanError("--harvest does not combine with --certify (plan without --certify to harvest)")
    model = None if exact else checker
    if strategy in ("roadmap", "repair") and model is None:
        raise DcplanError(f"--certify {strategy}: --checker must be a learned model, not groundtruth")
    gt = checker if exact else GroundTruth(scene)  # type: ignore[arg-type]
    cert = Certifier(scene, gt, model, strategy=strategy, preset=preset, seed=args.seed,  # type: ignore[arg-type]
                     verify=args.verify or "discrete", tolerance=args.tolerance)
    if args.memory is not None and args.memory.exists():
        memory = cert.load_memory(args.memory)
        print(f"memory {args.memory}: {memory.n_vertices} vertices, {memory.n_edges} edges "
              f"({memory.stats()['edges_certified']} certified) from {memory.queries} earlier queries")
    rng = np.random.default_rng(args.seed)
    ends = []
    for what in ("start", "goal"):
        q = _parse_configuration(getattr(args, what), what, scene)
        if q is None:  # free under ground truth (the learned checker's opinion does not matter)
            q = random_free_configuration(scene, rng, gt)  # type: ignore[arg-type]
        ends.append(q)
    r = cert.query(ends[0], ends[1], time=args.time, seed=args.seed)
    checks = ", ".join(f"{k} {v}" for k, v in r.ground_truth_checks.items() if v)
    where = "along the whole path (exact)" if cert.verify == "exact" else f"at {r.resolution:.4f} rad"
    state = f"certified collision-free by ground truth {where}" if r.found else "NO certified path"
    print(f"certify {strategy} with {label} in {scene.name}: {state} in {r.seconds:.3f} s "  # type: ignore[attr-defined]
          f"({r.source}); {len(r.waypoints)} waypoints, length {r.length:.3f} rad")
    print(f"  ground-truth checks: {r.total_ground_truth_checks} ({checks or 'none'}), "
          f"{r.ground_truth_seconds:.3f} s inside ground truth")
    data = path_json(scene, r, label, preset, args.seed, args.time, ends[0], ends[1])  # type: ignore[arg-type]
    atomic_write_text(args.output, json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.output}")
    if args.memory is not None and cert.memory is not None:
        cert.save_memory(args.memory)
        print(f"wrote {args.memory} ({cert.memory.n_vertices} vertices, {cert.memory.n_edges} edges)")
    if args.html and r.found:
        from .viz import write_html

        write_html(scene, r.waypoints, args.html)  # type: ignore[arg-type]
        print(f"wrote {args.html}")
    if args.view and r.found:
        from .viz import serve

        serve(scene, r.waypoints)  # type: ignore[arg-type]
    return 0 if r.found else 1


def _certify_arg(text: str) -> str:
    from .planning.certify import STRATEGIES

    if text not in STRATEGIES:
        raise argparse.ArgumentTypeError(f"unknown strategy {text!r}; expected one of {', '.join(STRATEGIES)}")
    return text


def _strategies_arg(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated strategy names")
    return [_certify_arg(n) for n in names]


def _register_plan(sub: argparse._SubParsersAction) -> None:
    pl = sub.add_parser("plan", help="plan a motion in OMPL with ground truth or a learned checker")
    pl.add_argument("--scene", required=True, help="short name or YAML file")
    pl.add_argument("--checker", required=True,
                    metavar="groundtruth|deepcollide|deepcollide-fast|deepcollide-plus|deepcollide-fast-plus|fastron|MODEL_FILE",
                    help="'groundtruth' (PyBullet), a model file from 'dcplan train', or deepcollide / "
                         "deepcollide-fast / deepcollide-plus / deepcollide-fast-plus / fastron: the cached model of "
                         "'dcplan demo --checker "
                         "NAME' for this scene (trained on first use)")
    pl.add_argument("--preset", default="RRTConnect",
                    help="planner preset: a name in planners/ (RRTConnect, RRT, PRM, PRMstar, RRTstar, "
                         "BITstar, KPIECE1) or a YAML file in MoveIt's ompl_planning.yaml shape")
    pl.add_argument("--start", required=True, type=_configuration_arg, metavar="Q|random",
                    help="comma-separated radians (dof values), or 'random' (collision-free, drawn with --seed); "
                         "write --start=-0.5,... when the first value is negative")
    pl.add_argument("--goal", required=True, type=_configuration_arg, metavar="Q|random", help="as --start")
    pl.add_argument("--time", type=_seconds, default=5.0, help="planning time limit, seconds (default 5)")
    pl.add_argument("--seed", type=_seed, default=0, help="seed of OMPL's sampling and of random start/goal")
    pl.add_argument("--first", action="store_true",
                    help="stop at the first solution (optimising planners otherwise use all of --time)")
    pl.add_argument("--threshold", type=_finite, default=None,
                    help="decision threshold of a learned checker (for experts; see --max-false-free)")
    _add_safety_flags(pl, many=False)
    pl.add_argument("--motion-batches", type=_stages_arg, default=None, metavar="doubling|one|K,K,...",
                    help="how a learned checker gets an edge's states, in OMPL's order, stopping at the first "
                         "batch with a collision: leading batch sizes then the rest (default 1,1,1,1,1,1,1,1), "
                         "'doubling' (1, 2, 4, ...), or 'one' call per edge; the answer is the same")
    pl.add_argument("--verify", nargs="?", const="discrete", default=None, choices=("discrete", "exact"),
                    help="check the path with ground truth (start and goal must be free under it): discrete "
                         "(the default: every state at --verify-resolution) or exact (the whole path: "
                         "clearances and a motion bound; certified, colliding or not certifiable)")
    pl.add_argument("--tolerance", type=_exact_tolerance, default=None, metavar="M",
                    help="--verify exact: grazing tolerance, metres (default 0.0001)")
    pl.add_argument("--verify-resolution", type=_view_positive_float, default=None, metavar="RAD",
                    help="verification spacing, radians (default: a quarter of the planning resolution)")
    pl.add_argument("--repair", action="store_true",
                    help="replan segments that collide under ground truth (implies --verify)")
    pl.add_argument("--certify", nargs="?", const="roadmap", default=None, type=_certify_arg,
                    metavar="STRATEGY",
                    help="return only a path ground truth certifies at a quarter of the planning resolution: "
                         "roadmap (default: persistent lazy roadmap with the learned prior), lazyprm (the same "
                         "without the prior), repair (plan with the model, repair with ground truth), "
                         "groundtruth (plan with ground truth)")
    pl.add_argument("--memory", type=Path, default=None, metavar="FILE",
                    help="with --certify roadmap|lazyprm: the scene's persistent roadmap (read if it exists, "
                         "then written back), bound to the scene, the model and the resolution")
    pl.add_argument("--harvest", type=Path, default=None, metavar="FILE",
                    help="save every state the planner checked, labelled by ground truth (appends)")
    pl.add_argument("--workers", type=_workers, default=None, help="labelling processes for --harvest")
    pl.add_argument("--html", type=Path, default=None, help="also write a static HTML replay of the path")
    pl.add_argument("--view", action="store_true", help="show the path live in meshcat (Ctrl-C to stop)")
    pl.add_argument("-o", "--output", type=Path, required=True, help="path file to write (JSON)")
    pl.set_defaults(func=cmd_plan)


EXTRA_COMMANDS.append(_register_plan)


# --------------------------------------------------------------------------- train, eval


def _scene_for(data_paths: Sequence[Path], scene_arg: str | None) -> object:
    """The scene named by --scene, or the shipped scene whose fingerprint the first dataset has."""
    from .dataset import Dataset
    from .scene import list_scenes, load_scene

    if scene_arg:
        return scene_argument(scene_arg)
    first = Dataset.load(data_paths[0])
    for name in list_scenes():
        try:
            s = load_scene(name)
        except DcplanError:
            continue
        if s.fingerprint == first.fingerprint:
            return s
    raise DcplanError(
        f"{data_paths[0]}: no shipped scene has fingerprint {first.fingerprint} "
        f"(dataset scene {first.scene or 'unnamed'!r}); pass --scene NAME_OR_FILE"
    )


def _parse_settings(items: Sequence[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise DcplanError(f"--set: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def cmd_train(args: argparse.Namespace) -> int:
    from .dataset import Dataset, concatenate
    from .models import model_class, train_model

    from .files import check_output

    check_output(args.output, "-o")
    settings: dict[str, Any] = _parse_settings(args.set)
    kind, name = args.model, args.model
    if kind.startswith("deepcollide-"):  # a named setting; --set overrides its values
        from .models.deepcollide import named_setting

        kind, settings = "deepcollide", {**named_setting(name), **settings}
    cls = model_class(kind)
    if args.seed is not None:
        settings["seed"] = str(args.seed)
    scene = _scene_for(args.data, args.scene)
    cls(scene, **settings)  # type: ignore[arg-type]  # checks the settings before the data are read
    ds = concatenate([Dataset.load(p, scene) for p in args.data])  # type: ignore[arg-type]
    model = train_model(kind, scene, ds, settings, progress=not args.quiet)  # type: ignore[arg-type]
    model.training_summary_["setting_name"] = name
    model.save(args.output)
    summary = model.training_summary_
    extra = ""
    if kind == "deepcollide":
        extra = (f", best epoch {summary['best_epoch']}/{summary['epochs_run']}, "
                 f"validation accuracy {100 * summary['best_validation_accuracy']:.1f} %")
    else:
        extra = f", {summary['n_support']} support points, stopped: {summary['stop_reason']}"
    print(f"wrote {args.output}: {name} on {scene.name} ({len(ds)} samples), "  # type: ignore[attr-defined]
          f"trained in {summary.get('train_seconds', float('nan')):.1f} s{extra}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from .dataset import Dataset
    from .metrics import confusion, inference_timings
    from .models import load_model, read_header
    from .scene import load_shipped_scene

    if args.scene:
        scene = scene_argument(args.scene)
    else:
        header = read_header(args.model)
        name = header["scene"].get("name", "")
        try:  # a name read from a file: a shipped scene's short name, never a path
            scene = load_shipped_scene(name, str(args.model), "model header field scene.name")
        except DcplanError as exc:
            raise DcplanError(f"{exc}; pass --scene NAME_OR_FILE") from None
    model = load_model(args.model, scene)
    ds = Dataset.load(args.data, scene)
    c = confusion(model.collides(ds.q), ds.collides)
    t = inference_timings(model, ds.q)
    import torch

    result = {
        "model": str(args.model), "kind": model.kind, "scene": scene.name, "data": str(args.data),
        "accuracy": c.accuracy, "tpr": c.tpr, "tnr": c.tnr, "n": c.n,
        "tp": c.tp, "tn": c.tn, "fp": c.fp, "fn": c.fn,
        "per_config_us": t["per_config_us"], "per_config_us_no_fk": t["per_config_us_no_fk"],
        "fk_us": t["fk_us"], "single_us": t["single_us"], "batch": len(ds), "threads": torch.get_num_threads(),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{model.kind} on {scene.name}, {c.n} configurations of {args.data}")
    print(f"  accuracy  {100 * c.accuracy:.2f} %   TPR {100 * c.tpr:.2f} %   TNR {100 * c.tnr:.2f} %")
    print(f"  inference {t['per_config_us']:.2f} us/config batched incl. FK "
          f"({t['per_config_us_no_fk']:.2f} us without FK; batch {len(ds)}, {result['threads']} threads), "
          f"{t['single_us']:.1f} us one at a time")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from .dataset import Dataset, concatenate
    from .files import check_output
    from .models import calibrate, load_model

    out = args.output or args.model
    check_output(out, "-o")
    scene = _scene_for(args.data, args.scene)
    model = load_model(args.model, scene)  # type: ignore[arg-type]
    ds = concatenate([Dataset.load(p, scene) for p in args.data])  # type: ignore[arg-type]
    cal = calibrate(model, ds, f"{len(ds)} samples of {', '.join(str(p) for p in args.data)}")
    model.save(out)
    points = []
    for eps in (0.01, 0.02, 0.05, 0.1):
        try:
            points.append(f"EPS {eps:g} -> threshold {cal.threshold_for(eps):.3f}")
        except DcplanError:
            points.append(f"EPS {eps:g} -> none")
    print(f"wrote {out}: {model.kind} calibrated on {len(ds)} configurations ({100 * cal.occupancy:.1f} % in "
          f"collision); {'; '.join(points)}")
    return 0


def _register_models(sub: argparse._SubParsersAction) -> None:
    tr = sub.add_parser("train", help="fit a learned collision checker (deepcollide or fastron) on datasets")
    tr.add_argument("--data", type=Path, nargs="+", required=True, metavar="FILE",
                    help="dataset files (.npz) of one scene; several are concatenated")
    tr.add_argument("--scene", default=None, metavar="NAME_OR_FILE",
                    help="scene (default: the shipped scene with the dataset's fingerprint)")
    tr.add_argument("--model", choices=["deepcollide", "deepcollide-fast", "deepcollide-plus", "deepcollide-fast-plus",
                                        "fastron"],
                    required=True,
                    help="model kind, or a named DeepCollide setting (deepcollide-fast, deepcollide-plus, "
                         "deepcollide-fast-plus; "
                         "--set overrides its values)")
    tr.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="a hyperparameter, e.g. L=12, width=128, gamma=10 (repeatable)")
    tr.add_argument("--seed", type=_seed, default=None, help="training seed (same as --set seed=S)")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.add_argument("-o", "--output", type=Path, required=True, help="model file to write (.safetensors)")
    tr.set_defaults(func=cmd_train)

    ev = sub.add_parser("eval", help="accuracy, TPR, TNR and inference time of a model on a dataset")
    ev.add_argument("--model", type=Path, required=True, help="model file")
    ev.add_argument("--data", type=Path, required=True, metavar="FILE", help="labelled dataset (.npz)")
    ev.add_argument("--scene", default=None, metavar="NAME_OR_FILE",
                    help="scene (default: the shipped scene named in the model file)")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.set_defaults(func=cmd_eval)

    ca = sub.add_parser("calibrate", help="fit a model's calibration (score -> P(collides), the --max-false-free "
                                          "thresholds) on labelled configurations it was not trained on")
    ca.add_argument("model", type=Path, metavar="MODEL", help="model file (.safetensors)")
    ca.add_argument("--data", type=Path, nargs="+", required=True, metavar="FILE",
                    help="held-out dataset files (.npz, dcplan data) of the model's scene; several are concatenated")
    ca.add_argument("--scene", default=None, metavar="NAME_OR_FILE",
                    help="scene (default: the shipped scene with the dataset's fingerprint)")
    ca.add_argument("-o", "--output", type=Path, default=None,
                    help="model file to write (default: MODEL itself, replaced atomically)")
    ca.set_defaults(func=cmd_calibrate)


EXTRA_COMMANDS.append(_register_models)


# --------------------------------------------------------------------------- problems, bench


def cmd_problems(args: argparse.Namespace) -> int:
    from .problems import make_problems

    from .files import check_output

    check_output(args.output, "-o")
    scene = scene_argument(args.scene)
    ps = make_problems(scene, args.k, seed=args.seed, solve_time=args.time, progress=True)
    ps.save(args.output)
    print(f"wrote {args.output}: {len(ps)} start/goal pairs for {scene.name} (GT-free, straight line colliding, "
          f"GT RRTConnect median {np.median(ps.gt_plan_seconds):.2f} s)")
    return 0


def _float_list(text: str) -> list[float]:
    """Comma-separated finite numbers (decision thresholds), at least one."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected comma-separated finite numbers, got {text!r}")
    return values


def cmd_bench_plan(args: argparse.Namespace) -> int:
    from .files import check_output
    from .planbench import OUTPUT_FILES, CheckerEntry, run_plan_benchmark
    from .problems import load_problems

    check_output(args.output, "-o", folder=True, inside=OUTPUT_FILES)
    check_output(Path(args.output) / "ompl", "-o", folder=True)
    scene = scene_argument(args.scene)
    problems = load_problems(args.problems, scene)
    strategies = args.certify or []
    if args.persistent and not strategies:
        raise DcplanError("--persistent applies to --certify roadmap|lazyprm")
    entries = []
    for spec in [c.strip() for c in args.checkers.split(",") if c.strip()]:
        checker, _ = load_checker(spec, scene)
        exact = spec.lower() in ("groundtruth", "ground-truth", "gt")
        name = "groundtruth" if exact else f"{checker.kind}-{Path(spec).stem}"  # type: ignore[attr-defined]
        if strategies:  # certified queries: each strategy that fits this checker
            fits = [s for s in strategies if (s in ("groundtruth", "lazyprm")) == exact]
            entries.extend(CheckerEntry(f"{name}+{s}", checker, None, s) for s in fits)
            continue
        if exact:
            entries.append(CheckerEntry("groundtruth", checker))
            continue
        trust = args.trust_endpoints
        tag = ("" if trust is None else f"+trust{trust:g}") + ("" if args.recheck is None else f"+recheck{args.recheck:g}")
        if args.max_false_free:
            if args.thresholds:
                raise DcplanError("--max-false-free and --thresholds both set thresholds: give one")
            for eps in args.max_false_free:
                t = checker.threshold_for(eps)  # type: ignore[attr-defined]
                entries.append(CheckerEntry(f"{name}@ff{eps:g}{tag}", checker, t, trust_endpoints=trust,
                                            max_false_free=eps, recheck=args.recheck))
            continue
        for t in args.thresholds or [None]:
            entries.append(CheckerEntry((name if t is None else f"{name}@{t:g}") + tag, checker, t,
                                        trust_endpoints=trust, recheck=args.recheck))
    if not entries:
        raise DcplanError(f"--certify {','.join(strategies)}: no strategy fits --checkers {args.checkers} "
                          "(groundtruth and lazyprm take 'groundtruth'; roadmap and repair take a model)")
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    rows = run_plan_benchmark(scene, problems, entries, presets, runs=args.runs, time=args.time, out_dir=args.output,
                              seed=args.seed, repair=not args.no_repair, repair_time=args.repair_time,
                              persistent=args.persistent, verify=args.verify)
    print((Path(args.output) / "summary.md").read_text())
    print(f"{len(rows)} runs; wrote {args.output}/ (runs.csv, paths.jsonl, summary.md/json, ompl/*.log, *.png)")
    return 0


def _register_bench(sub: argparse._SubParsersAction) -> None:
    pr = sub.add_parser("problems", help="make start/goal pairs (GT-free, straight line colliding, GT-solvable)")
    pr.add_argument("--scene", required=True, help="short name or YAML file")
    pr.add_argument("-k", type=_positive_int, required=True, help="number of pairs")
    pr.add_argument("--seed", type=_seed, default=0, help="seed of the pair draws")
    pr.add_argument("--time", type=_seconds, default=30.0, help="seconds ground-truth RRTConnect gets per pair")
    pr.add_argument("-o", "--output", type=Path, required=True, help="problem file to write (JSON)")
    pr.set_defaults(func=cmd_problems)
    bench = sub.add_parser("bench", help="benchmarks")
    bsub = bench.add_subparsers(dest="bench_command", required=True, metavar="WHAT")
    bp = bsub.add_parser("plan", help="planner success against ground truth per checker x preset")
    bp.add_argument("--scene", required=True, help="short name or YAML file")
    bp.add_argument("--problems", type=Path, required=True, help="problem file (dcplan problems)")
    bp.add_argument("--checkers", default="groundtruth", help="comma-separated: groundtruth and/or model files")
    bp.add_argument("--presets", default="RRTConnect", help="comma-separated preset names (planners/)")
    bp.add_argument("--runs", type=_positive_int, default=1, help="runs per problem")
    bp.add_argument("--time", type=_seconds, default=10.0, help="planning time limit per run, seconds")
    bp.add_argument("--repair-time", type=_seconds, default=5.0, help="seconds per replanned stretch in repair")
    bp.add_argument("--no-repair", action="store_true", help="verify only; do not repair invalid paths")
    bp.add_argument("--verify", choices=("discrete", "exact"), default="discrete",
                    help="how ground truth checks each path: discrete (every state at a quarter of the planning "
                         "resolution; the default) or exact (the whole path certified; repair targets it)")
    bp.add_argument("--thresholds", type=_float_list, default=None,
                    help="decision thresholds to sweep for learned checkers (the safety knob), e.g. -0.5,0,0.5")
    _add_safety_flags(bp, many=True)
    bp.add_argument("--certify", type=_strategies_arg, default=None, metavar="S,S,...",
                    help="certified queries with these strategies instead of plan + verify + repair: "
                         "groundtruth and lazyprm run for the groundtruth checker, roadmap and repair for models")
    bp.add_argument("--persistent", action="store_true",
                    help="with --certify: a roadmap keeps its memory across the problems (default: empty each run)")
    bp.add_argument("--seed", type=_seed, default=0, help="base seed of the runs")
    bp.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    bp.set_defaults(func=cmd_bench_plan)


EXTRA_COMMANDS.append(_register_bench)


# --------------------------------------------------------------------------- demo


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import OUTPUT_FILES, run_demo
    from .files import check_output

    check_output(args.output, "-o", folder=True, inside=OUTPUT_FILES[:1] if args.no_html else OUTPUT_FILES)
    scene = scene_argument(args.scene)
    r = run_demo(scene, kind=args.checker, out=args.output, n_train=args.n, seed=args.seed, time_limit=args.time,
                 html=not args.no_html)
    s = r.summary
    print(f"\ndemo on {s['scene']}: {s['checker']} held-out accuracy {100 * s['accuracy']:.1f} %, "
          f"certified path {'found' if s['found'] else 'NOT found'} in {s['planning_s']:.2f} s ({s['source']}, "
          f"{s['ground_truth_checks']} ground-truth checks), "
          f"{'re-checked collision-free by ground truth' if s['verified'] else 'NOT verified'}; total {s['total_s']:.1f} s")
    print(f"wrote {r.path_file}" + (f" and {r.html_file} (open it in a browser: no server needed)" if r.html_file else ""))
    return 0 if s["found"] and s["verified"] else 1


def _register_demo(sub: argparse._SubParsersAction) -> None:
    dm = sub.add_parser("demo", help="the main job end to end on a shipped scene: label, train, plan, verify, replay")
    dm.add_argument("--scene", default="demo", help="short name or YAML file (default: demo)")
    dm.add_argument("--checker", choices=["deepcollide", "deepcollide-fast", "deepcollide-plus", "deepcollide-fast-plus",
                                          "fastron"],
                    default="deepcollide",
                    help="learned checker: the paper's DeepCollide (default), the fast setting (L 8, width 64), "
                         "the recommended setting or the fast one on its data (more samples, see the README), "
                         "or Fastron FK")
    dm.add_argument("-n", type=_training_count, default=None,
                    help="uniform training samples (default 20000; deepcollide-plus, deepcollide-fast-plus: the "
                         "300000 they are meant for)")
    dm.add_argument("--seed", type=_seed, default=0, help="seed of data, training, query and planning")
    dm.add_argument("--time", type=_seconds, default=5.0, help="planning time limit, seconds")
    dm.add_argument("--no-html", action="store_true", help="skip the HTML replay")
    dm.add_argument("-o", "--output", type=Path, default=Path("results/demo"), help="output folder (default results/demo)")
    dm.set_defaults(func=cmd_demo)


EXTRA_COMMANDS.append(_register_demo)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so that cleanup runs (process pools are
    terminated, temporaries removed, a viewer's server stopped) and one line is printed."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise _Terminated


def _one_line(message: str) -> str:
    """``message`` with line breaks and other control characters escaped: an error stays one line
    even where it quotes a name or path given with a newline in it."""
    return "".join(c if c.isprintable() or c == "\t" else repr(c)[1:-1] for c in message)


def _stdout_closed() -> bool:
    """True if stdout is a pipe whose reader has gone; then stdout is pointed at /dev/null, so
    the interpreter's last flush stays quiet."""
    import os
    import select

    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        if not any(ev & select.POLLERR for _, ev in poller.poll(0)):
            return False
        os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
    except (OSError, ValueError, AttributeError):  # no real stdout (a test's StringIO)
        return False
    return True


def main(argv: Sequence[str] | None = None) -> int:
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _raise_terminated) if main_thread else None
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()  # a reader that stopped early (dcplan ... | head) shows here, not at exit
        return rc
    except DcplanError as exc:
        print(f"dcplan: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if not _stdout_closed():
            raise
        return 141  # 128 + SIGPIPE: what a shell reports for a writer whose reader went away
    except _Terminated:
        print("dcplan: terminated (SIGTERM)", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print("dcplan: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())
