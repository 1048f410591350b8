"""The meshcat viewer: a scene and a path, live in a browser or as one self-contained HTML file.

What is drawn (world frame, metres, z up, the floor at z = 0):
- every arm from the URDF's visual meshes (``pybullet_data/kuka_iiwa/meshes/link_*.obj``), each
  link placed by our batched forward kinematics (:meth:`Kinematics.link_poses`), one colour per
  arm (the fixed base in dark grey);
- the obstacles as boxes and spheres, and the floor as a thin slab under z = 0;
- for a path: the waypoints interpolated finely (no joint moves more than ``step`` radians between
  two frames), one animation frame per state, played with meshcat's animation controls; the links
  that ground truth finds in collision are drawn red in exactly the frames where they collide;
  optionally the trace of each arm's flange (the origin of its last link) as a line.

:func:`draw` turns a scene and waypoints into a :class:`Drawing` (meshcat commands plus what they
show); :func:`html` / :func:`write_html` make one file that works offline from ``file://`` (the
viewer's JavaScript is inlined, the commands are embedded, no server is started), and
:class:`Viewer` / :func:`serve` show a drawing through a local meshcat server on 127.0.0.1.

meshcat is imported only inside the functions that need it, so importing this module starts
nothing. The server :class:`Viewer` starts is :mod:`dcplan.meshcat_server` (meshcat's web server
listens on every interface; ours on 127.0.0.1 only), and :meth:`Viewer.close` terminates it
(meshcat 0.3.2's ``Visualizer.close`` is broken).
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import DcplanError
from .files import atomic_write_text
from .kinematics import Kinematics
from .scene import Scene
from .transforms import homogeneous, matrix_from_euler, matrix_from_quat
from .urdf import load_chain
from .world import quiet_pybullet_import

#: Arm colours (0xRRGGBB), cycled in scene order. None is red-like: red means "in collision".
ARM_COLORS = (0x2F6FD6, 0x2CA02C, 0x8E5CC7, 0x13A8B8, 0xD45AB0, 0x6B8E23, 0x1F3F8F, 0x9C7A2C)
BASE_COLOR = 0x4A4A4A  # every arm's fixed base (URDF link_0)
COLLISION_COLOR = 0xFF1A1A  # links in collision under ground truth
GRAZE_COLOR = 0xFF9900  # where exact certification found the path too close to certify
GRAZE_RADIUS = 0.04  # metres, the marker sphere at such a place
OBSTACLE_COLOR = 0xE39A2D  # boxes and spheres
FLOOR_COLOR = 0xC9CCD1
BACKGROUND_RGB = (0.96, 0.97, 0.98)  # uniform background, top and bottom of meshcat's gradient
FLOOR_THICKNESS = 0.01  # metres; the slab's top face lies just below z = 0
FLOOR_GAP = 0.01  # metres between z = 0 (meshcat's grid) and the slab's top face
FLOOR_MARGIN = 1.2
GRID_SPACING = 0.5  # metres between the floor's grid lines (lines on whole multiples, world frame)
GRID_COLOR = 0x9A9EA6  # metres around the arm bases and obstacles (an iiwa reaches about 1.3 m)
ROOT = ("meshcat", "dcplan")


@dataclass(frozen=True)
class Drawing:
    """What :func:`draw` made: meshcat commands, in order, and the states they show.

    Attributes:
        scene: the scene drawn.
        commands: meshcat command objects (``SetObject``, ``SetTransform``, ``SetProperty``,
            ``SetAnimation``); replayed in order they build the whole picture.
        frames: (F, dof) radians, one row per animation frame (F = 1 for a still picture).
        waypoint_frames: (K,) index into ``frames`` of each waypoint.
        colliding: (F, arms, links) bool, links in collision under ground truth (all False when
            collisions were not checked); link 0 is the base.
        fps: animation frames per second.
        coarsened_from: 0, or the number of waypoints of a path too long to show them all: the
            frames are then an even sample of the waypoints, ``waypoint_frames`` maps each
            waypoint to the frame standing for it, and a frame's ``colliding`` is what ground
            truth says of any of the waypoints it stands for.
    """

    scene: Scene
    commands: tuple[Any, ...]
    frames: NDArray[np.float64]
    waypoint_frames: NDArray[np.int64]
    colliding: NDArray[np.bool_]
    fps: float
    coarsened_from: int = 0
    grazes: int = 0  # places marked where the path could not be certified (exact verification)

    @property
    def animated(self) -> bool:
        """Whether there is an animation (more than one frame)."""
        return len(self.frames) > 1

    @property
    def duration(self) -> float:
        """Length of the animation in seconds (0 for a still picture)."""
        return (len(self.frames) - 1) / self.fps

    @property
    def colliding_frames(self) -> NDArray[np.int64]:
        """Indices of the frames in which any link collides."""
        return np.flatnonzero(self.colliding.any(axis=(1, 2)))

    def info(self) -> dict[str, Any]:
        """A JSON-able summary, also embedded in the HTML page as ``window.dcplan``."""
        return {
            "scene": self.scene.name,
            "fingerprint": self.scene.fingerprint,
            "arms": len(self.scene.arms),
            "obstacles": len(self.scene.obstacles),
            "frames": len(self.frames),
            "fps": self.fps,
            "duration": self.duration,
            "waypoint_frames": self.waypoint_frames.tolist(),
            "colliding_frames": self.colliding_frames.tolist(),
            "coarsened_from": self.coarsened_from,
            "grazes": self.grazes,
        }


# --------------------------------------------------------------------------- states


def _load_meshcat() -> None:
    """Import meshcat once, without the DeprecationWarning its server module raises on import."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat  # noqa: F401


def interpolate(
    waypoints: ArrayLike, step: float = 0.02, max_frames: int = 6000
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Frames (F, dof) along the straight segments between waypoints (K, dof), radians.

    Each segment is cut into the fewest equal pieces in which no joint moves more than ``step``
    radians; the waypoints themselves are frames. When that would exceed ``max_frames``, the
    step grows until it fits. When the waypoints alone are more than ``max_frames`` (a long
    path), the frames are an even sample of the waypoints (the first and last included) and each
    waypoint's index is that of the frame standing for it (the last sampled one at or before
    it), see :func:`coarse_frames`. Returns the frames and the (K,) frame index of each waypoint.
    """
    w = np.asarray(waypoints, dtype=np.float64)
    if w.ndim != 2 or len(w) == 0:
        raise ValueError(f"waypoints: expected shape (K, dof) with K >= 1, got {w.shape}")
    if not step > 0:
        raise ValueError(f"step: expected a positive angle in radians, got {step!r}")
    if max_frames < 2:
        raise ValueError(f"max_frames: expected at least 2 frames, got {max_frames}")
    if len(w) > max_frames:
        keep = coarse_frames(len(w), max_frames)
        return w[keep], np.searchsorted(keep, np.arange(len(w)), side="right").astype(np.int64) - 1
    if len(w) == 1:
        return w.copy(), np.zeros(1, dtype=np.int64)
    span = np.abs(np.diff(w, axis=0)).max(axis=1)  # (K-1,) largest joint move per segment
    while True:
        pieces = np.maximum(1, np.ceil(span / step - 1e-9).astype(np.int64))
        if pieces.sum() + 1 <= max_frames:
            break
        step *= (pieces.sum() + 1) / max_frames * 1.01
    parts = []
    for i, n in enumerate(pieces):
        t = np.arange(n, dtype=np.float64)[:, None] / n
        parts.append(w[i] + t * (w[i + 1] - w[i]))
    parts.append(w[-1:])
    frames = np.concatenate(parts)
    index = np.concatenate([[0], np.cumsum(pieces)]).astype(np.int64)
    return frames, index


def coarse_frames(n_waypoints: int, max_frames: int) -> NDArray[np.int64]:
    """Indices (F,) increasing, F <= max_frames, of the waypoints a long path's animation shows:
    evenly spaced, the first and the last included."""
    return np.unique(np.round(np.linspace(0, n_waypoints - 1, min(n_waypoints, max_frames))).astype(np.int64))


def link_collisions(scene: Scene, frames: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(F, arms, links) bool: which links collide in each of ``frames`` (F, dof), by ground truth."""
    from .groundtruth import GroundTruth

    quiet_pybullet_import()
    n_links = len(load_chain(scene.robot.urdf).links)
    out = np.zeros((len(frames), len(scene.arms), n_links), dtype=bool)
    gt = GroundTruth(scene)
    try:
        for f, q in enumerate(frames):
            for arm, link in gt.colliding_links(q):
                out[f, arm, link] = True
    finally:
        gt.close()
    return out


def _quat_xyzw(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions (..., 4) x, y, z, w of rotation matrices (..., 3, 3) (Shepperd's method)."""
    shape = r.shape[:-2]
    m = r.reshape(-1, 3, 3)
    q = np.empty((len(m), 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    k = np.argmax(np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1), axis=1)
    for case in range(4):
        i = k == case
        if not i.any():
            continue
        a = m[i]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + tr[i])
            q[i] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / s, (a[:, 0, 2] - a[:, 2, 0]) / s,
                             (a[:, 1, 0] - a[:, 0, 1]) / s, s / 4], axis=1)
        elif case == 1:
            s = 2.0 * np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2])
            q[i] = np.stack([s / 4, (a[:, 0, 1] + a[:, 1, 0]) / s, (a[:, 0, 2] + a[:, 2, 0]) / s,
                             (a[:, 2, 1] - a[:, 1, 2]) / s], axis=1)
        elif case == 2:
            s = 2.0 * np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2])
            q[i] = np.stack([(a[:, 0, 1] + a[:, 1, 0]) / s, s / 4, (a[:, 1, 2] + a[:, 2, 1]) / s,
                             (a[:, 0, 2] - a[:, 2, 0]) / s], axis=1)
        else:
            s = 2.0 * np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1])
            q[i] = np.stack([(a[:, 0, 2] + a[:, 2, 0]) / s, (a[:, 1, 2] + a[:, 2, 1]) / s, s / 4,
                             (a[:, 1, 0] - a[:, 0, 1]) / s], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(shape + (4,))


# --------------------------------------------------------------------------- commands


def _mix(color: int, other: int, t: float) -> int:
    """``color`` moved a fraction ``t`` towards ``other`` (both 0xRRGGBB)."""
    out = 0
    for shift in (16, 8, 0):
        a, b = (color >> shift) & 0xFF, (other >> shift) & 0xFF
        out |= round(a + t * (b - a)) << shift
    return out


def arm_color(arm: int) -> int:
    """The colour (0xRRGGBB) of arm ``arm`` (scene order)."""
    return ARM_COLORS[arm % len(ARM_COLORS)]


def _link_color(arm: int, link: int) -> int:
    if link == 0:
        return BASE_COLOR
    # Alternate a lighter shade so neighbouring links stay apart at a glance.
    return arm_color(arm) if link % 2 else _mix(arm_color(arm), 0xFFFFFF, 0.35)


class _Recorder:
    """Collects meshcat commands (the ``Visualizer`` calls, without a server)."""

    def __init__(self) -> None:
        import meshcat.commands as mc
        from meshcat.path import Path as MPath

        self._mc = mc
        self._path = MPath
        self.commands: list[Any] = []

    def path(self, *parts: str, root: tuple[str, ...] = ROOT) -> Any:
        return self._path(root + parts)

    def set_object(self, path: Any, geometry: Any, material: Any) -> None:
        self.commands.append(self._mc.SetObject(geometry, material, path))

    def set_line(self, path: Any, points: NDArray[np.float64], color: int) -> None:
        """A polyline through ``points`` (N, 3) metres."""
        import meshcat.geometry as g

        geom = g.PointsGeometry(np.ascontiguousarray(np.asarray(points).T, dtype=np.float32))
        self.commands.append(self._mc.SetObject(g.Line(geom, g.LineBasicMaterial(color=color, linewidth=2.0)), path=path))

    def set_segments(self, path: Any, points: NDArray[np.float64], color: int) -> None:
        """Line segments between consecutive pairs of ``points`` (2M, 3) metres."""
        import meshcat.geometry as g

        geom = g.PointsGeometry(np.ascontiguousarray(np.asarray(points).T, dtype=np.float32))
        self.commands.append(self._mc.SetObject(g.LineSegments(geom, g.LineBasicMaterial(color=color)), path=path))

    def set_transform(self, path: Any, matrix: NDArray[np.float64]) -> None:
        self.commands.append(self._mc.SetTransform(np.asarray(matrix, dtype=np.float64), path))

    def set_property(self, path: Any, key: str, value: Any) -> None:
        self.commands.append(self._mc.SetProperty(key, value, path))

    def set_animation(self, animation: Any, play: bool = True, repetitions: int = 1) -> None:
        self.commands.append(self._mc.SetAnimation(animation, play=play, repetitions=repetitions))


def _obj_geometry(mesh: Path) -> Any:
    """A meshcat geometry holding an .obj file, lowered as ``_meshfile_geometry``.

    (``ObjMeshGeometry.from_file`` lowers as ``_meshfile``, which the viewer accepts with a
    deprecation warning on the browser console.)
    """
    import meshcat.geometry as g

    geom = g.ObjMeshGeometry.from_file(str(mesh))
    lower = geom.lower

    def lowered(object_data: Any) -> dict[str, Any]:
        return dict(lower(object_data), type="_meshfile_geometry")

    geom.lower = lowered  # type: ignore[method-assign]
    return geom


def _bounds(scene: Scene) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper xy corners (2,) of the bases and obstacles, metres."""
    pts = [a.base[:2] for a in scene.arms] + [o.position[:2] for o in scene.obstacles]
    arr = np.array(pts, dtype=np.float64)
    return arr.min(axis=0), arr.max(axis=0)


def _camera(rec: _Recorder, scene: Scene) -> None:
    """Aim meshcat's default camera at the middle of the scene from a distance that frames it."""
    lo, hi = _bounds(scene)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.45])
    radius = 0.5 * float(np.linalg.norm(hi - lo)) + 1.0
    distance = max(2.2, 0.8 * radius / np.tan(np.radians(75 / 2)))
    direction = np.array([0.78, -1.0, 0.72])
    offset = distance * direction / np.linalg.norm(direction)
    rec.set_transform(rec.path("Cameras", "default", root=()), homogeneous(np.eye(3), centre))
    # The camera lives in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there.
    rec.set_property(
        rec.path("Cameras", "default", "rotated", "<object>", root=()),
        "position",
        [float(offset[0]), float(offset[2]), float(-offset[1])],
    )


def draw(
    scene: Scene,
    waypoints: ArrayLike | None = None,
    *,
    step: float = 0.02,
    fps: float = 30.0,
    trace: bool = True,
    collisions: bool = True,
    max_frames: int = 6000,
    grazes: Sequence[tuple[ArrayLike, tuple[int, int]]] = (),
) -> Drawing:
    """Build the meshcat commands that show ``scene`` and, optionally, a path through it.

    Args:
        scene: the scene to draw.
        waypoints: (K, dof) or (dof,) radians, checked against the scene's joint limits; None
            shows the arms at the zero configuration (clipped into the limits).
        step: largest joint move between two animation frames, radians.
        fps: animation frames per second.
        trace: draw each arm's flange trace as a line (only for a path with K >= 2).
        collisions: check every frame with ground truth and draw colliding links red.
        max_frames: upper bound on frames; a longer path is interpolated more coarsely, and a
            path of more waypoints than that is shown by an even sample of them (see
            :func:`interpolate`; ``Drawing.coarse``), each of its frames drawn red where any
            waypoint it stands for collides.
        grazes: places exact certification could not certify (its ``grazes``): each a
            configuration (dof,) and the ``(arm, link)`` that passes too close there, marked by
            an orange sphere at that link's centre of mass.

    Raises:
        ConfigurationError: waypoints of the wrong shape or outside the joint limits.
    """
    _load_meshcat()
    import meshcat.animation as ma
    import meshcat.geometry as g

    if not fps > 0:
        raise ValueError(f"fps: expected a positive number of frames per second, got {fps!r}")
    if waypoints is None:
        waypoints = np.clip(np.zeros(scene.dof), scene.lower, scene.upper)
    w = scene.validate_configurations(waypoints, "waypoints")
    frames, waypoint_frames = interpolate(w, step, max_frames)
    n_frames = len(frames)
    chain = load_chain(scene.robot.urdf)
    n_links = len(chain.links)
    poses = Kinematics(scene).link_poses(frames)  # (F, A, L, 4, 4)
    coarse = n_frames < len(w)  # a long path: the frames are a sample of its waypoints
    if not collisions:
        colliding = np.zeros((n_frames, len(scene.arms), n_links), dtype=bool)
    elif coarse:  # every waypoint is checked; a frame is red where a waypoint it stands for collides
        keep = np.flatnonzero(np.diff(waypoint_frames, prepend=-1))  # first waypoint of each frame
        colliding = np.logical_or.reduceat(link_collisions(scene, w), keep, axis=0)
    else:
        colliding = link_collisions(scene, frames)

    rec = _Recorder()
    bg = [float(c) for c in BACKGROUND_RGB]
    rec.set_property(rec.path("Background", root=()), "top_color", bg)
    rec.set_property(rec.path("Background", root=()), "bottom_color", bg)
    rec.set_property(rec.path("Axes", root=()), "visible", False)
    rec.set_property(rec.path("Grid", root=()), "visible", False)  # ours covers the floor only
    _camera(rec, scene)

    # Floor: a slab whose top face is just below z = 0, with a grid of lines at z = 0 over it.
    lo, hi = _bounds(scene)
    size = np.append(hi - lo + 2 * FLOOR_MARGIN, FLOOR_THICKNESS)
    floor = rec.path("floor")
    rec.set_object(floor, g.Box(size.tolist()), g.MeshLambertMaterial(color=FLOOR_COLOR))
    rec.set_transform(floor, homogeneous(np.eye(3), np.array([*(lo + hi) / 2, -FLOOR_THICKNESS / 2 - FLOOR_GAP])))
    corner, far = (lo + hi) / 2 - size[:2] / 2, (lo + hi) / 2 + size[:2] / 2
    xs = np.arange(np.ceil(corner[0] / GRID_SPACING), np.floor(far[0] / GRID_SPACING) + 1) * GRID_SPACING
    ys = np.arange(np.ceil(corner[1] / GRID_SPACING), np.floor(far[1] / GRID_SPACING) + 1) * GRID_SPACING
    ends = [((x, corner[1], 0.0), (x, far[1], 0.0)) for x in xs] + [((corner[0], y, 0.0), (far[0], y, 0.0)) for y in ys]
    rec.set_segments(rec.path("floor_grid"), np.array(ends).reshape(-1, 3), GRID_COLOR)

    for i, o in enumerate(scene.obstacles):
        path = rec.path("obstacles", f"{i}_{o.shape}")
        geom = g.Box([2 * v for v in o.half_extents]) if o.shape == "box" else g.Sphere(o.radius)  # type: ignore[union-attr]
        rec.set_object(path, geom, g.MeshPhongMaterial(color=OBSTACLE_COLOR, reflectivity=0.3))
        rec.set_transform(path, homogeneous(matrix_from_quat(o.orientation), np.array(o.position)))

    meshes = {link.visual_mesh: _obj_geometry(link.visual_mesh) for link in chain.links if link.visual_mesh}
    animation = ma.Animation(default_framerate=fps)
    animated = n_frames > 1
    frame_keys = list(range(n_frames))
    for a in range(len(scene.arms)):
        for j, link in enumerate(chain.links):
            group = rec.path("arms", f"arm_{a}", f"link_{j}")
            rec.set_transform(group, poses[0, a, j])
            if link.visual_mesh is None:
                continue
            visual = homogeneous(matrix_from_euler(link.visual_rpy), link.visual_xyz)
            hit = colliding[:, a, j]
            parts = [("body", _link_color(a, j), ~hit)]
            if hit.any():
                parts.append(("hit", COLLISION_COLOR, hit))
            for name, color, shown in parts:
                sub = rec.path("arms", f"arm_{a}", f"link_{j}", name)
                rec.set_object(sub, meshes[link.visual_mesh], g.MeshPhongMaterial(color=color, reflectivity=0.4))
                rec.set_transform(sub, visual)
                if not shown[0]:
                    rec.set_property(sub, "visible", False)
                if animated and not shown.all() and shown.any():
                    keys = [0] + [int(f) for f in np.flatnonzero(np.diff(shown)) + 1] + [n_frames - 1]
                    animation.clips[sub] = ma.AnimationClip(
                        tracks={"visible": ma.AnimationTrack("visible", "boolean", keys, [bool(shown[k]) for k in keys])},
                        fps=fps,
                    )
            if animated and j > 0 and not np.allclose(poses[:, a, j], poses[0, a, j]):
                pos = np.round(poses[:, a, j, :3, 3], 6)
                quat = _quat_xyzw(poses[:, a, j, :3, :3])
                # Keep neighbouring quaternions in one hemisphere, for a smooth slerp between keys.
                flip = np.cumprod(np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0, -1.0, 1.0))
                quat[1:] *= flip[:, None]
                animation.clips[group] = ma.AnimationClip(
                    tracks={
                        "position": ma.AnimationTrack("position", "vector3", frame_keys, pos.tolist()),
                        "quaternion": ma.AnimationTrack("quaternion", "quaternion", frame_keys, np.round(quat, 7).tolist()),
                    },
                    fps=fps,
                )
        if trace and len(w) >= 2:
            flange = poses[:, a, -1, :3, 3]  # (F, 3)
            rec.set_line(rec.path("traces", f"arm_{a}"), flange, arm_color(a))
    for i, (q, (arm, link)) in enumerate(grazes):
        pose = Kinematics(scene).link_poses(scene.validate_configurations(q, "grazes")[0])[arm, link]
        mark = rec.path("grazes", f"{i}")
        rec.set_object(mark, g.Sphere(GRAZE_RADIUS), g.MeshLambertMaterial(color=GRAZE_COLOR))
        rec.set_transform(mark, homogeneous(np.eye(3), pose[:3, 3] + pose[:3, :3] @ chain.links[link].com_xyz))
    if animated:
        rec.set_animation(animation, play=True, repetitions=1)
    return Drawing(scene, tuple(rec.commands), frames, waypoint_frames, colliding, float(fps), len(w) if coarse else 0,
                   len(grazes))


# --------------------------------------------------------------------------- static HTML


MESH_REF = "dcplan-mesh:"  # a mesh's text in the page is replaced by this prefix and a key


def _packed(drawing: Drawing) -> tuple[list[str], dict[str, str]]:
    """Base64 msgpack of each command, and the .obj texts they share, each stored once.

    Every arm (and every red copy of a link) carries the same link mesh; in the page each mesh
    text is kept once and the commands refer to it by key, which keeps a six-arm page small.
    """
    import umsgpack

    meshes: dict[str, str] = {}
    keys: dict[str, str] = {}
    packed = []
    for command in drawing.commands:
        data = command.lower()
        for geom in data.get("object", {}).get("geometries", []) if data["type"] == "set_object" else []:
            if geom.get("type") == "_meshfile_geometry" and isinstance(geom.get("data"), str):
                key = keys.setdefault(geom["data"], f"{MESH_REF}{len(keys)}")
                meshes[key] = geom["data"]
                geom["data"] = key
        packed.append(base64.b64encode(umsgpack.packb(data)).decode("ascii"))
    return packed, meshes


def html(drawing: Drawing) -> str:
    """One self-contained HTML page showing ``drawing``: works offline from ``file://``.

    The meshcat viewer's JavaScript (three.js included) is inlined and the commands are embedded
    as base64 msgpack, replayed synchronously on load; no server or network is used. The page
    sets ``window.dcplan`` (see :meth:`Drawing.info`, plus ``ready: true``) once the scene is in.
    """
    _load_meshcat()
    import meshcat

    script = Path(meshcat.__file__).parent.joinpath("viewer", "dist", "main.min.js").read_text(encoding="utf-8").replace("</script", "<\\/script")
    info = dict(drawing.info(), ready=True)
    n_hit = len(drawing.colliding_frames)
    legend = f"{_escape(drawing.scene.name)} &middot; {len(drawing.scene.arms)} arms &middot; " \
             f"{len(drawing.scene.obstacles)} obstacles"
    if drawing.animated:
        legend += f" &middot; {len(drawing.frames)} frames, {drawing.duration:.1f} s"
        if drawing.coarsened_from:
            legend += f" (coarsened: {len(drawing.frames)} of {drawing.coarsened_from} waypoints shown)"
        legend += f" &middot; <span style='color:#d00'>red</span>: in collision in {n_hit} frames" if n_hit else \
                  " &middot; collision-free under ground truth"
    if drawing.grazes:
        legend += f" &middot; <span style='color:#f90'>orange</span>: {drawing.grazes} places not certifiable"
    packed, meshes = _packed(drawing)
    commands = ",\n".join(f'"{c}"' for c in packed)
    mesh_json = _script_json(meshes)
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>dcplan: {_escape(drawing.scene.name)}</title>
<style>
  body {{ margin: 0; }}
  #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
  #dcplan-legend {{ position: absolute; left: 8px; top: 6px; font: 13px sans-serif; color: #333;
                    background: rgba(255,255,255,0.7); padding: 2px 6px; border-radius: 3px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="dcplan-legend">{legend}</div>
<script>
{script}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var meshes = {mesh_json};
  var commands = [
{commands}
  ];
  // While replaying, put each shared mesh text back where a command refers to it.
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    if (cmd.type === "set_object" && cmd.object && cmd.object.geometries) {{
      cmd.object.geometries.forEach(function (g) {{
        if (typeof g.data === "string" && meshes.hasOwnProperty(g.data)) g.data = meshes[g.data];
      }});
    }}
    return handle(cmd);
  }};
  for (var i = 0; i < commands.length; i++) {{
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var k = 0; k < text.length; k++) bytes[k] = text.charCodeAt(k);
    viewer.handle_command_bytearray(bytes);
  }}
  delete viewer.handle_command;  // back to meshcat's own
  viewer.gui.open();  // show the animation controls; keep the scene tree folded
  if (viewer.scene_tree.folder) viewer.scene_tree.folder.close();
  window.dcplan = {_script_json(info)};
}})();
</script>
</body>
</html>
"""


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _script_json(obj: Any) -> str:
    """JSON to embed inside ``<script>``: no ``</script>``, ``<!--`` or line separator can end it early."""
    text = json.dumps(obj)
    for ch, code in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026"), ("\u2028", "\\u2028"), ("\u2029", "\\u2029")):
        text = text.replace(ch, code)
    return text


def write_html(scene: Scene, waypoints: ArrayLike | None, out: str | Path, **options: Any) -> Drawing:
    """Draw ``scene`` (and the path ``waypoints``, or None) and write the page atomically to ``out``.

    ``options`` go to :func:`draw`. Returns the drawing.
    """
    drawing = draw(scene, waypoints, **options)
    atomic_write_text(out, html(drawing))
    return drawing


# --------------------------------------------------------------------------- live server


def _probe(zmq_url: str, timeout_s: float = 3.0) -> str:
    """The web URL of the meshcat server at ``zmq_url``; raise DcplanError if none answers."""
    import zmq

    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        if not sock.poll(int(timeout_s * 1000)):
            raise DcplanError(
                f"no meshcat server answers at {zmq_url} (start one with `meshcat-server`, "
                "or leave out --zmq-url to start one here)"
            )
        return sock.recv().decode("utf-8")
    except zmq.ZMQError as exc:
        raise DcplanError(f"cannot reach a meshcat server at {zmq_url!r}: {exc}") from None
    finally:
        sock.close()


def _start_server() -> tuple[subprocess.Popen[bytes], str]:
    """Start :mod:`dcplan.meshcat_server` (web, WebSocket and zmq on 127.0.0.1 only); return the
    process and its zmq URL. Raise DcplanError if it exits before saying where it listens."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)  # where this dcplan package is importable
    env["PYTHONPATH"] = os.pathsep.join([root, env["PYTHONPATH"]]) if env.get("PYTHONPATH") else root
    # stderr (a line per browser connection) is not read: a pipe would fill and stall the server.
    proc = subprocess.Popen([sys.executable, "-u", "-m", "dcplan.meshcat_server"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    assert proc.stdout is not None
    for raw in proc.stdout:
        line = raw.decode("utf-8", "replace").strip()
        if line.startswith("zmq_url="):
            proc.stdout.readline()  # web_url=...; the viewer asks the server for it
            return proc, line.partition("=")[2]
    proc.wait()
    proc.stdout.close()
    raise DcplanError(f"the meshcat server exited at start with status {proc.returncode}")


class Viewer:
    """A meshcat server on 127.0.0.1 (started here, or an existing one) that shows drawings.

    Use as a context manager, or call :meth:`close`: a server started here is terminated (its
    process waited for); an attached one is left running. Attributes: ``url`` (the page to open),
    ``zmq_url``, ``server_proc`` (``subprocess.Popen`` or None when attached).
    """

    def __init__(self, zmq_url: str | None = None) -> None:
        _load_meshcat()
        import meshcat

        self._closed = False
        self.server_proc: subprocess.Popen[bytes] | None = None
        if zmq_url is not None:
            _probe(zmq_url)
        else:  # our server, not meshcat's: meshcat's web server listens on every interface
            self.server_proc, zmq_url = _start_server()
            atexit.register(self.close)
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
                self._vis = meshcat.Visualizer(zmq_url=zmq_url)
        except BaseException:
            self.close()
            raise
        self.zmq_url: str = self._vis.window.zmq_url
        self.url: str = self._vis.url()

    @property
    def owns_server(self) -> bool:
        """Whether this viewer started its server (and so stops it on close)."""
        return self.server_proc is not None

    @property
    def server_pid(self) -> int | None:
        return None if self.server_proc is None else int(self.server_proc.pid)

    def show(self, drawing: Drawing) -> None:
        """Replace what dcplan drew before (if anything) with ``drawing``."""
        import meshcat.commands as mc
        from meshcat.path import Path as MPath

        window = self._vis.window
        window.send(mc.Delete(MPath(ROOT)))
        for command in drawing.commands:
            window.send(command)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the server process if this viewer started it; idempotent."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        with contextlib.suppress(Exception):
            self._vis.window.zmq_socket.close(linger=0)
        proc = self.server_proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout_s)
        if proc is not None:
            for stream in (proc.stdout, proc.stderr):
                with contextlib.suppress(Exception):
                    stream.close()  # type: ignore[union-attr]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt (main thread only), so cleanup runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def serve(
    scene: Scene,
    waypoints: ArrayLike | None = None,
    *,
    zmq_url: str | None = None,
    open_browser: bool = False,
    log: Callable[[str], None] = print,
    drawing: Drawing | None = None,
    **options: Any,
) -> None:
    """Show ``scene`` (and the path ``waypoints``) live, until Ctrl-C (or SIGTERM).

    Starts a meshcat server on 127.0.0.1, or attaches to the one at ``zmq_url``; prints (through
    ``log``) the URL to open; on exit stops the server it started. ``options`` go to :func:`draw`
    (ignored when a ready ``drawing`` is given). Raises DcplanError if the server dies.
    """
    with _sigterm_as_interrupt(), Viewer(zmq_url) as viewer:
        if drawing is None:
            drawing = draw(scene, waypoints, **options)
        viewer.show(drawing)
        try:  # from here on, Ctrl-C (or SIGTERM) is the normal way out
            where = f"meshcat server pid {viewer.server_pid}" if viewer.owns_server else f"attached to {viewer.zmq_url}"
            log(f"viewing {scene.name} at {viewer.url}  ({where}, zmq {viewer.zmq_url}); Ctrl-C to stop")
            if drawing.coarsened_from:
                log(f"  the path's {drawing.coarsened_from} waypoints are shown by {len(drawing.frames)} frames, "
                    "an even sample (a frame is red if any waypoint it stands for collides)")
            if open_browser:
                import webbrowser

                webbrowser.open(viewer.url, new=2)
            while True:
                proc = viewer.server_proc
                if proc is not None and proc.poll() is not None:
                    raise DcplanError(f"the meshcat server (pid {proc.pid}) exited with status {proc.returncode}")
                time.sleep(0.25)
        except KeyboardInterrupt:
            pass
    if viewer.owns_server:
        log(f"stopped meshcat server (pid {viewer.server_pid})")


def open_file(path: str | Path) -> None:
    """Open a written HTML file in the user's browser."""
    import webbrowser

    webbrowser.open(Path(path).resolve().as_uri(), new=2)


__all__: Sequence[str] = (
    "Drawing",
    "Viewer",
    "arm_color",
    "draw",
    "html",
    "interpolate",
    "link_collisions",
    "open_file",
    "serve",
    "write_html",
)
