"""A minimal URDF reader for serial arms: the kinematic chain, link inertial origins and meshes.

Only what dcplan needs: revolute/continuous/prismatic/fixed joints along one chain from the root
link. Paths are resolved against ``pybullet_data`` when they are not absolute.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DcplanError
from .transforms import matrix_from_euler

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class Link:
    """One URDF link: its name, inertial origin (centre of mass in the link frame) and visual mesh."""

    name: str
    com_xyz: NDArray[np.float64]  # (3,) metres, link frame
    com_rpy: NDArray[np.float64]  # (3,) radians
    visual_mesh: Path | None
    visual_xyz: NDArray[np.float64]
    visual_rpy: NDArray[np.float64]
    visual_rgba: tuple[float, float, float, float] | None


@dataclass(frozen=True)
class Joint:
    """One URDF joint on the chain, placing ``child`` relative to ``parent``."""

    name: str
    kind: str
    parent: str
    child: str
    origin_rotation: NDArray[np.float64]  # (3, 3)
    origin_translation: NDArray[np.float64]  # (3,) metres
    axis: NDArray[np.float64]  # (3,) unit
    lower: float
    upper: float


@dataclass(frozen=True)
class Chain:
    """A serial chain: ``links[0]`` is the root; ``joints[i]`` places ``links[i + 1]``."""

    path: Path
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]

    @property
    def movable(self) -> tuple[Joint, ...]:
        return tuple(j for j in self.joints if j.kind in MOVABLE)

    @property
    def dof(self) -> int:
        return len(self.movable)

    @property
    def limits(self) -> NDArray[np.float64]:
        """Joint limits (dof, 2) from the URDF, radians (metres for prismatic joints)."""
        return np.array([[j.lower, j.upper] for j in self.movable], dtype=np.float64)


def resolve(path: str | Path) -> Path:
    """Absolute path of a URDF given absolute, relative to the cwd, or relative to pybullet_data."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p.resolve()
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / p


def _vec(elem: ET.Element | None, attr: str, default: str = "0 0 0") -> NDArray[np.float64]:
    text = default if elem is None else elem.get(attr, default)
    return np.array([float(v) for v in text.split()], dtype=np.float64)


@functools.lru_cache(maxsize=16)
def _load(path: Path) -> Chain:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise DcplanError(f"{path}: cannot read URDF ({exc})") from exc
    materials: dict[str, tuple[float, float, float, float]] = {}
    for m in root.findall("material"):
        c = m.find("color")
        if c is not None and m.get("name"):
            materials[m.get("name", "")] = tuple(_vec(c, "rgba", "1 1 1 1"))  # type: ignore[assignment]
    links: dict[str, Link] = {}
    for el in root.findall("link"):
        inertial = el.find("inertial")
        origin = inertial.find("origin") if inertial is not None else None
        visual = el.find("visual")
        mesh_path, vxyz, vrpy, rgba = None, np.zeros(3), np.zeros(3), None
        if visual is not None:
            mesh = visual.find("geometry/mesh")
            if mesh is not None and mesh.get("filename"):
                mesh_path = (path.parent / mesh.get("filename", "")).resolve()
            vorigin = visual.find("origin")
            vxyz, vrpy = _vec(vorigin, "xyz"), _vec(vorigin, "rpy")
            mat = visual.find("material")
            if mat is not None:
                color = mat.find("color")
                rgba = tuple(_vec(color, "rgba")) if color is not None else materials.get(mat.get("name", ""))
        links[el.get("name", "")] = Link(
            el.get("name", ""), _vec(origin, "xyz"), _vec(origin, "rpy"), mesh_path, vxyz, vrpy, rgba  # type: ignore[arg-type]
        )
    by_parent: dict[str, Joint] = {}
    children: set[str] = set()
    for el in root.findall("joint"):
        kind = el.get("type", "")
        parent = el.find("parent")
        child = el.find("child")
        if parent is None or child is None:
            raise DcplanError(f"{path}: joint {el.get('name')!r} lacks parent or child")
        if kind not in MOVABLE + ("fixed",):
            raise DcplanError(f"{path}: joint {el.get('name')!r} has unsupported type {kind!r}")
        origin = el.find("origin")
        limit = el.find("limit")
        lo = float(limit.get("lower", "0")) if limit is not None else 0.0
        hi = float(limit.get("upper", "0")) if limit is not None else 0.0
        if kind == "continuous":
            lo, hi = -np.pi, np.pi
        pname, cname = parent.get("link", ""), child.get("link", "")
        if pname in by_parent:
            raise DcplanError(f"{path}: link {pname!r} has two child joints; only serial chains are supported")
        by_parent[pname] = Joint(
            el.get("name", ""),
            kind,
            pname,
            cname,
            matrix_from_euler(_vec(origin, "rpy")),
            _vec(origin, "xyz"),
            _vec(el.find("axis"), "xyz", "1 0 0"),
            lo,
            hi,
        )
        children.add(cname)
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise DcplanError(f"{path}: expected one root link, found {roots}")
    chain_links, chain_joints = [links[roots[0]]], []
    while chain_links[-1].name in by_parent:
        joint = by_parent[chain_links[-1].name]
        chain_joints.append(joint)
        chain_links.append(links[joint.child])
    return Chain(path, tuple(chain_links), tuple(chain_joints))


def load_chain(path: str | Path) -> Chain:
    """Parse (and cache) the serial chain of a URDF file."""
    return _load(resolve(path))
