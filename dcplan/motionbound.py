"""How far any point of an arm's links can move when its joints move: the motion bound.

For a serial chain, when the joints move along a straight segment q_a -> q_b, every point of link
k moves by at most ``sum_j |dq_j| r_jk`` metres (the sum over the movable joints j that place link
k): a rotation by |dq_j| about joint j's axis moves a point at distance rho from the axis along an
arc of length rho |dq_j|, and the displacements of successive joints add up. ``r_jk`` is an upper
bound, over every configuration of the joints between, on the distance from joint j's axis of any
point of link k's collision geometry (Schwarzer, Saha and Latombe 2005). It is computed here from
the URDF's collision shapes with the triangle inequality along the chain:

    r_jk <= |P_j (o_{j+1} - o_j)| + sum_{i=j+1}^{k-1} |o_{i+1} - o_i| + max_p |p - o_k|

with o_i the origin of link i's frame (joint i's axis passes through it), P_j the projection
perpendicular to joint j's axis (the first offset is fixed in the frame that holds the axis) and
the last term over link k's collision points; for k = j + 1 the exact ``max_p |P_j (p - o_k)|``.
A prismatic joint moves every distal point by |dq_j| (r_jk = 1). Every r_jk is padded by
:data:`SHAPE_MARGIN`, PyBullet's margin around convex collision meshes.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DcplanError
from .scene import Scene
from .transforms import matrix_from_euler
from .urdf import MOVABLE, load_chain, resolve

#: Padding (metres) added to every distance of collision geometry from an axis. PyBullet inflates
#: a convex collision mesh by a margin: probing each Kuka iiwa link with a 1 mm sphere from 300
#: directions found the surface 1.0 mm outside the mesh's vertices (link 0's frame aside: its
#: base never moves). 2 mm covers it with room to spare.
SHAPE_MARGIN = 0.002


def _stl_vertices(path: Path) -> NDArray[np.float64]:
    """Vertices (V, 3) of a binary or ASCII STL file, in the file's units."""
    data = path.read_bytes()
    if len(data) >= 84:
        n = int(np.frombuffer(data[80:84], "<u4")[0])
        if 84 + 50 * n == len(data):
            rec = np.frombuffer(data[84:], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
            return rec["v"].reshape(-1, 3).astype(np.float64)
    text = data.decode("ascii", errors="replace").split()
    pts = [text[i + 1 : i + 4] for i, tok in enumerate(text) if tok == "vertex"]
    if not pts:
        raise DcplanError(f"{path}: no vertices found (expected a binary or ASCII STL mesh)")
    return np.array(pts, dtype=np.float64)


def _obj_vertices(path: Path) -> NDArray[np.float64]:
    rows = [line.split()[1:4] for line in path.read_text(errors="replace").splitlines() if line.startswith("v ")]
    if not rows:
        raise DcplanError(f"{path}: no vertices found (expected an OBJ mesh)")
    return np.array(rows, dtype=np.float64)


def _vec(elem: ET.Element | None, attr: str, default: str) -> NDArray[np.float64]:
    text = default if elem is None else elem.get(attr, default)
    return np.array([float(v) for v in text.split()], dtype=np.float64)


def _corners(half: NDArray[np.float64]) -> NDArray[np.float64]:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return signs * half


@functools.lru_cache(maxsize=16)
def collision_points(urdf: Path) -> tuple[NDArray[np.float64], ...]:
    """Points (V_k, 3) metres, in each link's frame, whose convex hull holds link k's collision
    geometry: mesh vertices, box corners, and the corners of a box around each cylinder or sphere.

    One array per link of the URDF's chain (root first); a link with no collision shape gets (0, 3).
    """
    path = resolve(urdf)
    chain = load_chain(path)
    root = ET.parse(path).getroot()
    by_name = {el.get("name", ""): el for el in root.findall("link")}
    out = []
    for link in chain.links:
        parts = [np.zeros((0, 3))]
        for col in by_name[link.name].findall("collision"):
            origin = col.find("origin")
            rot = matrix_from_euler(_vec(origin, "rpy", "0 0 0"))
            xyz = _vec(origin, "xyz", "0 0 0")
            geo = col.find("geometry")
            shape = None if geo is None or len(geo) == 0 else geo[0]
            if shape is None:
                continue
            if shape.tag == "mesh":
                file = (path.parent / shape.get("filename", "")).resolve()
                if not file.exists():
                    raise DcplanError(f"{path}: link {link.name!r}: collision mesh {file} not found")
                pts = _obj_vertices(file) if file.suffix.lower() == ".obj" else _stl_vertices(file)
                pts = pts * _vec(shape, "scale", "1 1 1")
            elif shape.tag == "box":
                pts = _corners(_vec(shape, "size", "0 0 0") / 2)
            elif shape.tag == "cylinder":
                r, h = float(shape.get("radius", "0")), float(shape.get("length", "0"))
                pts = _corners(np.array([r, r, h / 2]))
            elif shape.tag == "sphere":
                r = float(shape.get("radius", "0"))
                pts = _corners(np.array([r, r, r]))
            else:
                raise DcplanError(f"{path}: link {link.name!r}: unsupported collision geometry <{shape.tag}>")
            parts.append(pts @ rot.T + xyz)
        out.append(np.concatenate(parts))
    return tuple(out)


def _perp(axis: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Norms of the components of vectors v (..., 3) perpendicular to the unit ``axis``."""
    return np.linalg.norm(v - (v @ axis)[..., None] * axis, axis=-1)


@functools.lru_cache(maxsize=16)
def _radii(urdf: Path) -> NDArray[np.float64]:
    chain = load_chain(urdf)
    pts = collision_points(urdf)
    n = len(chain.links)
    movable = [i for i, j in enumerate(chain.joints) if j.kind in MOVABLE]
    # offset[i] = o_{i+1} - o_i in link i's frame (joint i places link i + 1)
    offsets = [j.origin_translation for j in chain.joints]
    reach = [float(np.linalg.norm(p, axis=1).max()) if len(p) else 0.0 for p in pts]
    r = np.zeros((n, len(movable)))
    for col, i in enumerate(movable):
        joint = chain.joints[i]
        axis = joint.axis / np.linalg.norm(joint.axis)  # in link i + 1's frame, through its origin
        for k in range(i + 1, n):
            if joint.kind == "prismatic":
                r[k, col] = 1.0
                continue
            if k == i + 1:
                rho = float(_perp(axis, pts[k]).max()) if len(pts[k]) else 0.0
            else:
                rho = float(_perp(axis, offsets[i + 1])) + sum(
                    float(np.linalg.norm(offsets[m])) for m in range(i + 2, k)
                ) + reach[k]
            r[k, col] = rho + SHAPE_MARGIN
    return r


class MotionBound:
    """Per-link motion bounds of every arm of ``scene`` along straight joint-space segments.

    Link indices are flat, ``arm * links_per_arm + link`` with link 0 the base (as in
    :class:`dcplan.groundtruth.PairClearances`).

    Attributes:
        radii: (links_per_arm, joints_per_arm) metres, ``r_jk`` of the module docstring (0 where
            joint j does not move link k).
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.radii = _radii(resolve(scene.robot.urdf))
        self.links_per_arm, self.joints_per_arm = self.radii.shape
        self.n_arms = len(scene.arms)
        self.n_ends = self.n_arms * self.links_per_arm

    def displacement(self, dq: NDArray[np.float64]) -> NDArray[np.float64]:
        """Largest displacement (N, n_ends) metres of any point of each link for joint motions dq
        (N, dof) radians along straight segments ((dof,) -> (n_ends,))."""
        dq = np.abs(np.asarray(dq, dtype=np.float64))
        single = dq.ndim == 1
        dq = dq.reshape(-1, self.n_arms, self.joints_per_arm)
        out = (dq @ self.radii.T).reshape(len(dq), self.n_ends)
        return out[0] if single else out

    def segment(self, q_a: NDArray[np.float64], q_b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Largest displacement (n_ends,) metres of each link along the segment q_a -> q_b (dof,)."""
        return self.displacement(np.asarray(q_b, dtype=np.float64) - np.asarray(q_a, dtype=np.float64))

    @staticmethod
    def pair_max(bound: NDArray[np.float64]) -> float:
        """An upper bound on the summed displacements of any two links, from (n_ends,) bounds."""
        top = np.sort(bound)[-2:] if len(bound) >= 2 else bound
        return float(top.sum()) if math.isfinite(float(top.sum())) else math.inf
