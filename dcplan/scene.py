"""Scenes: several identical arms and static obstacles, with a validated YAML format.

A scene file looks like::

    name: paper/pareto-0
    robot:
      urdf: kuka_iiwa/model.urdf          # absolute, or relative to pybullet_data
      joint_limits: [[-2.967, 2.967], ...] # radians, one [lower, upper] per joint (default: URDF)
    arms:
      - {base: [x, y, z], yaw: 0.3}        # metres, radians
    obstacles:
      - {shape: box, half_extents: [0.1, 0.1, 0.1], position: [x, y, z], orientation: [x, y, z, w]}
      - {shape: sphere, radius: 0.1, position: [x, y, z]}
    collision: {self_collision: false, floor: false}
    provenance: {generator: paper, seed: 0, ...}   # free-form, not part of the fingerprint

Configurations for a scene are (N, dof) radians, arms in file order, joints 1..7 per arm.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from .errors import DcplanError, SceneError
from .files import atomic_write_bytes
from .readers import FileFormatError, load_yaml
from .resources import shipped_dir
from .urdf import load_chain

DEFAULT_URDF = "kuka_iiwa/model.urdf"
SCENES_DIR = shipped_dir("scenes")
#: A shipped scene's short name (``demo``, ``paper/pareto-0``): the shipped files' names, so a
#: short name can hold no ``..``, no absolute path, no control character, and stays in SCENES_DIR.
SCENE_NAME = re.compile(r"[a-z0-9_-]+(?:/[a-z0-9_-]+)*")
SCENE_NAME_RULE = "expected a short name like paper/pareto-0: [a-z0-9_-] parts joined by '/'"
SHAPES = ("box", "sphere")
#: Bounds of a scene's geometry, metres. The shipped scenes and the generator use obstacles of
#: 0.1 m within 2 m of the origin and arm bases within 1.5 m of it; the bounds leave a wide margin
#: and stay where PyBullet was checked to label correctly (spheres and boxes of 100 and 1000 m
#: make every sample collide; the demo scene moved by 1e5 m gives the same labels), while huge
#: sizes, which it labels wrongly, are refused (a 1e16 m box around the demo arms left 0.25 % of
#: samples free; issue 14 saw 15-48 % in collision for sizes of 1e15 m and more).
MAX_SIZE = 100.0  # a half extent or a radius
MAX_POSITION = 1000.0  # any coordinate of an obstacle's position or an arm's base
#: Joint limits, radians: a revolute joint's range beyond a few turns means nothing, and limits
#: near 1e308 make uniform samples overflow to inf.
MAX_JOINT_LIMIT = 100.0


@dataclass(frozen=True)
class Arm:
    """One arm: base position (3,) metres in the world and yaw about world z, radians."""

    base: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Obstacle:
    """A static box (``half_extents``, metres) or sphere (``radius``, metres).

    ``orientation`` is a unit quaternion (x, y, z, w).
    """

    shape: str
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    half_extents: tuple[float, float, float] | None = None
    radius: float | None = None


@dataclass(frozen=True)
class Robot:
    """The arm model: a URDF and the joint limits (dof, 2) radians used for sampling and planning."""

    urdf: str
    joint_limits: tuple[tuple[float, float], ...]

    @property
    def dof(self) -> int:
        return len(self.joint_limits)


@dataclass(frozen=True)
class CollisionRules:
    """Which extra pairs count as collisions (both off in the paper's scenes)."""

    self_collision: bool = False
    floor: bool = False


@dataclass(frozen=True)
class Scene:
    """A validated scene. Build with :func:`load_scene` or :func:`scene_from_dict`."""

    name: str
    robot: Robot
    arms: tuple[Arm, ...]
    obstacles: tuple[Obstacle, ...]
    collision: CollisionRules = CollisionRules()
    provenance: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    source: str = field(default="<dict>", compare=False, hash=False)

    @property
    def dof(self) -> int:
        """Total degrees of freedom: arms x joints per arm."""
        return len(self.arms) * self.robot.dof

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower joint limits (dof,) radians, arms in order."""
        return np.tile(np.array(self.robot.joint_limits)[:, 0], len(self.arms))

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper joint limits (dof,) radians, arms in order."""
        return np.tile(np.array(self.robot.joint_limits)[:, 1], len(self.arms))

    @functools.cached_property
    def fingerprint(self) -> str:
        """A stable hash (16 hex digits) of the geometry that decides collisions.

        Covers the robot file name and limits, the arms, the obstacles and the collision rules;
        not the name, provenance or where the file lies. Computed once per scene object (the
        scene is frozen; every planner call reads it).
        """
        return fingerprint(self)

    def validate_configurations(self, q: Any, name: str = "q") -> NDArray[np.float64]:
        """Return ``q`` as float64 (N, dof); raise ConfigurationError if shape or limits are wrong."""
        from .errors import ConfigurationError

        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dof:
            raise ConfigurationError(
                f"{name}: expected shape (N, {self.dof}) for scene {self.name!r}, got {np.shape(q)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ConfigurationError(f"{name}: contains NaN or infinite values")
        tol = 1e-9
        bad = (arr < self.lower - tol) | (arr > self.upper + tol)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ConfigurationError(
                f"{name}[{i}][{j}] = {arr[i, j]:.6g} rad is outside the joint limits "
                f"[{self.lower[j]:.6g}, {self.upper[j]:.6g}] of scene {self.name!r}"
            )
        return arr


def _canon(x: float) -> float:
    return float(np.round(float(x), 9)) + 0.0  # + 0.0 folds -0.0 into 0.0


def geometry_dict(scene: Scene) -> dict[str, Any]:
    """The part of a scene that decides collisions, with floats rounded to 1e-9."""
    return {
        "robot": {
            "urdf": scene.robot.urdf,
            "joint_limits": [[_canon(a), _canon(b)] for a, b in scene.robot.joint_limits],
        },
        "arms": [{"base": [_canon(v) for v in a.base], "yaw": _canon(a.yaw)} for a in scene.arms],
        "obstacles": [
            {
                "shape": o.shape,
                "position": [_canon(v) for v in o.position],
                "orientation": [_canon(v) for v in o.orientation],
                "size": [_canon(v) for v in (o.half_extents if o.shape == "box" else (o.radius,))],  # type: ignore[union-attr]
            }
            for o in scene.obstacles
        ],
        "collision": {"self_collision": scene.collision.self_collision, "floor": scene.collision.floor},
    }


def fingerprint(scene: Scene) -> str:
    """See :attr:`Scene.fingerprint`."""
    blob = json.dumps(geometry_dict(scene), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- validation


class _Reader:
    """Reads fields from a parsed YAML mapping, raising SceneError with the field's dotted path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, message: str) -> SceneError:
        return SceneError(self.source, path, message)

    def mapping(self, value: Any, path: str, allowed: set[str], required: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path or "<top>", f"expected a mapping, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                raise self.fail(
                    f"{path}.{key}" if path else str(key), f"unknown key; expected one of {sorted(allowed)}"
                )
        for key in sorted(required):
            if key not in value:
                raise self.fail(f"{path}.{key}" if path else key, "missing required key")
        return value

    def number(self, value: Any, path: str, positive: bool = False, bound: float | None = None,
               unit: str = "m") -> float:
        """A finite number; ``positive``: a size in (0, bound]; else, with ``bound``, in [-bound, bound]."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(path, f"expected a finite number, got {value!r}")
        if positive and (v <= 0 or (bound is not None and v > bound)):
            upto = "" if bound is None else f" up to {bound:g}"
            raise self.fail(path, f"expected a positive size in metres{upto}, got {value!r}")
        if not positive and bound is not None and abs(v) > bound:
            raise self.fail(path, f"expected a value in [-{bound:g}, {bound:g}] {unit}, got {value!r}")
        return v

    def vector(self, value: Any, path: str, n: int, positive: bool = False, bound: float | None = None,
               unit: str = "m") -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.fail(path, f"expected a list of {n} numbers, got {value!r}")
        return tuple(self.number(v, f"{path}[{i}]", positive, bound, unit) for i, v in enumerate(value))

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"expected true or false, got {value!r}")
        return value

    def sequence(self, value: Any, path: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"expected a list, got {type(value).__name__}")
        return value


def scene_from_dict(data: Any, source: str = "<dict>") -> Scene:
    """Validate a parsed scene mapping and build a :class:`Scene`; raise SceneError naming the field."""
    r = _Reader(source)
    top = r.mapping(data, "", {"name", "robot", "arms", "obstacles", "collision", "provenance"}, {"name", "arms"})
    name = top["name"]
    if not isinstance(name, str) or not name.strip():
        raise r.fail("name", f"expected a non-empty string, got {name!r}")

    robot_raw = r.mapping(top.get("robot", {}), "robot", {"urdf", "joint_limits"}, set())
    urdf = robot_raw.get("urdf", DEFAULT_URDF)
    if not isinstance(urdf, str):
        raise r.fail("robot.urdf", f"expected a path string, got {urdf!r}")
    try:
        chain = load_chain(urdf)
    except DcplanError as exc:
        raise r.fail("robot.urdf", str(exc)) from None
    if "joint_limits" in robot_raw:
        limits_raw = r.sequence(robot_raw["joint_limits"], "robot.joint_limits")
        if len(limits_raw) != chain.dof:
            raise r.fail("robot.joint_limits", f"expected {chain.dof} [lower, upper] pairs (one per joint of {urdf}), got {len(limits_raw)}")
        limits = tuple(r.vector(v, f"robot.joint_limits[{i}]", 2, bound=MAX_JOINT_LIMIT, unit="rad")
                       for i, v in enumerate(limits_raw))
        for i, (lo, hi) in enumerate(limits):
            if not lo < hi:
                raise r.fail(f"robot.joint_limits[{i}]", f"expected lower < upper, got [{lo}, {hi}]")
    else:
        limits = tuple((float(lo), float(hi)) for lo, hi in chain.limits)
    robot = Robot(urdf, limits)  # type: ignore[arg-type]

    arms_raw = r.sequence(top["arms"], "arms")
    if not arms_raw:
        raise r.fail("arms", "expected at least one arm, got 0")
    arms = []
    for i, a in enumerate(arms_raw):
        m = r.mapping(a, f"arms[{i}]", {"base", "yaw"}, {"base"})
        arms.append(Arm(r.vector(m["base"], f"arms[{i}].base", 3, bound=MAX_POSITION), r.number(m.get("yaw", 0.0), f"arms[{i}].yaw")))  # type: ignore[arg-type]

    obstacles = []
    for i, o in enumerate(r.sequence(top.get("obstacles", []) or [], "obstacles")):
        p = f"obstacles[{i}]"
        m = r.mapping(o, p, {"shape", "position", "orientation", "half_extents", "radius"}, {"shape", "position"})
        shape = m["shape"]
        if shape not in SHAPES:
            raise r.fail(f"{p}.shape", f"unknown shape {shape!r}; expected one of {list(SHAPES)}")
        position = r.vector(m["position"], f"{p}.position", 3, bound=MAX_POSITION)
        quat = r.vector(m.get("orientation", [0, 0, 0, 1]), f"{p}.orientation", 4)
        norm = math.sqrt(sum(v * v for v in quat))
        if abs(norm - 1.0) > 1e-6:
            raise r.fail(f"{p}.orientation", f"expected a unit quaternion [x, y, z, w], got norm {norm:.6g}")
        if shape == "box":
            if "radius" in m:
                raise r.fail(f"{p}.radius", "a box takes half_extents, not radius")
            if "half_extents" not in m:
                raise r.fail(f"{p}.half_extents", "missing required key for a box")
            obstacles.append(Obstacle("box", position, quat, half_extents=r.vector(m["half_extents"], f"{p}.half_extents", 3, positive=True, bound=MAX_SIZE)))  # type: ignore[arg-type]
        else:
            if "half_extents" in m:
                raise r.fail(f"{p}.half_extents", "a sphere takes radius, not half_extents")
            if "radius" not in m:
                raise r.fail(f"{p}.radius", "missing required key for a sphere")
            obstacles.append(Obstacle("sphere", position, quat, radius=r.number(m["radius"], f"{p}.radius", positive=True, bound=MAX_SIZE)))  # type: ignore[arg-type]

    rules_raw = r.mapping(top.get("collision", {}) or {}, "collision", {"self_collision", "floor"}, set())
    rules = CollisionRules(
        r.boolean(rules_raw.get("self_collision", False), "collision.self_collision"),
        r.boolean(rules_raw.get("floor", False), "collision.floor"),
    )
    provenance = top.get("provenance", {}) or {}
    if not isinstance(provenance, dict):
        raise r.fail("provenance", f"expected a mapping, got {type(provenance).__name__}")
    return Scene(name, robot, tuple(arms), tuple(obstacles), rules, dict(provenance), source)


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The YAML mapping of a scene (inverse of :func:`scene_from_dict`)."""
    obstacles = []
    for o in scene.obstacles:
        d: dict[str, Any] = {"shape": o.shape, "position": list(o.position), "orientation": list(o.orientation)}
        if o.shape == "box":
            d["half_extents"] = list(o.half_extents)  # type: ignore[arg-type]
        else:
            d["radius"] = o.radius
        obstacles.append(d)
    return {
        "name": scene.name,
        "robot": {"urdf": scene.robot.urdf, "joint_limits": [list(v) for v in scene.robot.joint_limits]},
        "arms": [{"base": list(a.base), "yaw": a.yaw} for a in scene.arms],
        "obstacles": obstacles,
        "collision": {"self_collision": scene.collision.self_collision, "floor": scene.collision.floor},
        "provenance": dict(scene.provenance),
    }


class _FlowListDumper(yaml.SafeDumper):
    """Writes short numeric lists on one line ([x, y, z]) and mappings in block style."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, (int, float)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write a scene as YAML, atomically."""
    text = yaml.dump(scene_to_dict(scene), Dumper=_FlowListDumper, sort_keys=False, width=120)
    atomic_write_bytes(path, text.encode())


def resolve_scene(name_or_path: str | Path) -> Path:
    """Path of a scene given a file path or a short name such as ``paper/pareto-0`` or ``demo``.

    A YAML file name or an existing path is taken as the user's own file; anything else must be a
    shipped scene's short name (see :func:`shipped_scene_path`).
    """
    p = Path(name_or_path)
    if str(name_or_path) and (p.suffix in (".yaml", ".yml") or p.exists()):
        if not p.exists():
            raise SceneError(str(p), "", "no such file")
        return p
    return shipped_scene_path(str(name_or_path))


def shipped_scene_path(name: Any, source: str = "", field: str = "") -> Path:
    """The file of the shipped scene ``name``, a short name (:data:`SCENE_NAME`), inside ``SCENES_DIR``.

    Never a path: ``..``, absolute names, empty names and control characters are refused, so a
    name read from a file (``field`` of ``source``: a model header, a path file, a sweep spec)
    cannot reach a file outside the shipped scenes. Raises SceneError naming where the name came from.
    """
    if not isinstance(name, str) or not SCENE_NAME.fullmatch(name):
        if source:
            raise SceneError(source, field, f"{name!r:.80} is not a shipped scene name ({SCENE_NAME_RULE})")
        raise SceneError(f"{name!r:.80}", "", f"not a scene file (no such file) and not a shipped scene name ({SCENE_NAME_RULE})")
    candidate = SCENES_DIR / f"{name}.yaml"
    if candidate.is_file() and candidate.resolve().is_relative_to(SCENES_DIR.resolve()):
        return candidate
    known = ", ".join(list_scenes()[:8])
    if source:
        raise SceneError(source, field, f"{name!r} is not a shipped scene (under {SCENES_DIR}); known names include: {known} ...")
    raise SceneError(name, "", f"unknown scene name (not a file, not under {SCENES_DIR}); known names include: {known} ...")


def list_scenes() -> list[str]:
    """Short names of the shipped scenes, sorted."""
    if not SCENES_DIR.is_dir():
        return []
    return sorted(str(p.relative_to(SCENES_DIR).with_suffix("")) for p in SCENES_DIR.rglob("*.yaml"))


def load_shipped_scene(name: Any, source: str, field: str) -> Scene:
    """Load the shipped scene that ``field`` of file ``source`` names: a short name, never a path."""
    return load_scene(shipped_scene_path(name, source, field))


def load_scene(name_or_path: str | Path) -> Scene:
    """Load and validate a scene from a YAML file or a shipped short name; raise SceneError if bad."""
    path = resolve_scene(name_or_path)
    try:
        data = load_yaml(path, "YAML scene")
    except FileFormatError as exc:
        raise SceneError(str(path), "", exc.detail) from None
    except OSError as exc:
        raise SceneError(str(path), "", f"cannot read ({exc.strerror})") from None
    return scene_from_dict(data, str(path))
