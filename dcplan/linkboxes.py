"""World axis-aligned boxes around every arm link, from compiled forward kinematics.

:meth:`dcplan.groundtruth.GroundTruth.free_radii` selects the pairs worth a closest-point query by
their boxes' gap. PyBullet's ``getAABB`` gives them at ~1.3 us a call, 24 calls per 3-arm state
(~32 us measured on pareto-0, more than the configuration itself costs to set); here one compiled
call gives all of them (the same shape as PyBullet's: the world box of the link's local box, which
is the AABB of its collision mesh's vertices, padded by :data:`dcplan.motionbound.SHAPE_MARGIN`).
Only for chains whose movable joints all turn about their z axis (the Kuka iiwa); other chains use
PyBullet's boxes.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .kinematics import Kinematics
from .motionbound import SHAPE_MARGIN, collision_points
from .scene import Scene
from .urdf import resolve


@njit(cache=True, fastmath=False, nogil=True)
def _link_boxes(q, joints, base, origin, movable, centre, half, pad, out):  # type: ignore[no-untyped-def]
    """Boxes out (A * L, 2, 3) (min, max corner) of every link (root first) of every arm at q (dof,)."""
    n_joints = origin.shape[0]
    n_links = n_joints + 1
    t = np.empty((3, 4))
    m = np.empty((3, 4))
    for a in range(base.shape[0]):
        for i in range(3):
            for j in range(4):
                t[i, j] = base[a, i, j]
        k = a * joints
        for link in range(n_links):
            if link > 0:
                o = origin[link - 1]
                for i in range(3):
                    for j in range(4):
                        m[i, j] = o[i, j]
                if movable[link - 1] > 0.5:  # origin @ Rz(q)
                    c, s = np.cos(q[k]), np.sin(q[k])
                    k += 1
                    for i in range(3):
                        m0, m1 = m[i, 0], m[i, 1]
                        m[i, 0] = c * m0 + s * m1
                        m[i, 1] = c * m1 - s * m0
                r = np.empty((3, 4))
                for i in range(3):
                    for j in range(4):
                        r[i, j] = t[i, 0] * m[0, j] + t[i, 1] * m[1, j] + t[i, 2] * m[2, j]
                    r[i, 3] += t[i, 3]
                t[:, :] = r
            row = a * n_links + link
            for i in range(3):
                cw = t[i, 3] + t[i, 0] * centre[link, 0] + t[i, 1] * centre[link, 1] + t[i, 2] * centre[link, 2]
                hw = abs(t[i, 0]) * half[link, 0] + abs(t[i, 1]) * half[link, 1] + abs(t[i, 2]) * half[link, 2] + pad
                out[row, 0, i] = cw - hw
                out[row, 1, i] = cw + hw


class LinkBoxes:
    """Boxes of every arm link of ``scene``; ``available`` is False for chains it cannot do."""

    def __init__(self, scene: Scene) -> None:
        kin = Kinematics(scene)
        self.available = bool(kin._lean)
        pts = collision_points(resolve(scene.robot.urdf))
        lo = np.array([p.min(axis=0) if len(p) else np.zeros(3) for p in pts])
        hi = np.array([p.max(axis=0) if len(p) else np.zeros(3) for p in pts])
        self._centre = np.ascontiguousarray((lo + hi) / 2)
        self._half = np.ascontiguousarray((hi - lo) / 2)
        self._args = (kin.joints_per_arm, np.ascontiguousarray(kin._base_h), np.ascontiguousarray(kin._origin_h),
                      np.ascontiguousarray(kin._movable))
        self.n = kin.n_arms * kin.n_links

    def boxes(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Boxes (arms * links, 2, 3) metres, world frame, min and max corners, at q (dof,) radians."""
        out = np.empty((self.n, 2, 3))
        joints, base, origin, movable = self._args
        _link_boxes(np.ascontiguousarray(q, dtype=np.float64), joints, base, origin, movable,
                    self._centre, self._half, SHAPE_MARGIN, out)
        return out

