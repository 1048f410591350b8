"""The ``dcplan`` command. Thin: parses arguments, calls the library, prints.

Every user error (bad scene file, bad argument, mismatched dataset) ends in one line on stderr,
``dcplan: error: ...``, and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .errors import DcplanError

Handler = Callable[[argparse.Namespace], int]


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _count(text: str) -> int:
    try:
        v = int(float(text)) if "e" in text.lower() else int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


# --------------------------------------------------------------------------- scene


def cmd_scene_generate(args: argparse.Namespace) -> int:
    from .generator import generate
    from .scene import save_scene

    scene = generate(args.arms, args.obstacles, args.arrangement, args.seed, name=args.name)
    save_scene(scene, args.output)
    print(f"wrote {args.output}: {scene.name}, {len(scene.arms)} arms ({scene.dof} DoF), "
          f"{len(scene.obstacles)} obstacles, fingerprint {scene.fingerprint}")
    return 0


def cmd_scene_show(args: argparse.Namespace) -> int:
    from .scene import load_scene

    scene = load_scene(args.scene)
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
    from .scene import load_scene

    scene = load_scene(args.scene)
    ds = sample_uniform(scene, args.n, seed=args.seed, workers=args.workers, progress=True)
    ds.save(args.output)
    print(f"wrote {args.output}: {len(ds)} configurations of {scene.name} ({scene.dof} DoF), "
          f"occupancy {100 * ds.occupancy:.1f} % in collision")
    return 0


# --------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dcplan", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    scene = sub.add_parser("scene", help="generate, show and list scenes")
    scene_sub = scene.add_subparsers(dest="scene_command", required=True, metavar="ACTION")
    gen = scene_sub.add_parser("generate", help="generate a scene with the paper's generator")
    gen.add_argument("--arms", type=_positive_int, required=True, help="number of Kuka iiwa arms")
    gen.add_argument("--obstacles", type=_count, required=True, help="number of obstacles (cubes and spheres alternate)")
    gen.add_argument("--arrangement", choices=["default", "close", "far"], default="default",
                     help="base distances: default 0.5-5.0 m, close 0.5-2.0 m, far 2.0-5.0 m")
    gen.add_argument("--seed", type=int, default=0, help="numpy legacy seed (the paper's draw order)")
    gen.add_argument("--name", default=None, help="scene name written into the file")
    gen.add_argument("-o", "--output", type=Path, required=True, help="scene file to write (YAML)")
    gen.set_defaults(func=cmd_scene_generate)

    show = scene_sub.add_parser("show", help="print a summary of a scene")
    show.add_argument("scene", metavar="NAME_OR_FILE", help="short name (paper/pareto-0) or YAML file")
    show.add_argument("--occupancy", type=_count, default=0, metavar="N",
                      help="also estimate the fraction of C-space in collision from N uniform samples")
    show.add_argument("--seed", type=int, default=0, help="seed of the occupancy samples")
    show.add_argument("--workers", type=_positive_int, default=None, help="labelling processes (default: all cores)")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.set_defaults(func=cmd_scene_show)

    lst = scene_sub.add_parser("list", help="list the shipped scenes' short names")
    lst.set_defaults(func=cmd_scene_list)

    data = sub.add_parser("data", help="sample uniform configurations and label them with ground truth")
    data.add_argument("--scene", required=True, help="short name or YAML file")
    data.add_argument("-n", type=_count, required=True, help="number of configurations (1e4 style allowed)")
    data.add_argument("--seed", type=int, default=0, help="sampling seed")
    data.add_argument("--workers", type=_positive_int, default=None, help="labelling processes (default: all cores)")
    data.add_argument("-o", "--output", type=Path, required=True, help="dataset file to write (.npz)")
    data.set_defaults(func=cmd_data)

    for register in EXTRA_COMMANDS:
        register(sub)
    return parser


#: Functions ``register(subparsers)`` that add more commands (train, eval, plan, view, ...).
EXTRA_COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = []


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DcplanError as exc:
        print(f"dcplan: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dcplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
