"""Batched forward kinematics of a scene's arms, computed from the URDF (no PyBullet calls).

For configurations Q (N, dof) radians it gives:
- :meth:`Kinematics.features`: world positions of the centres of mass of PyBullet links 0..6 of
  every arm (URDF links 1..7, the base excluded), shape (N, 21 x arms), metres, arms in scene
  order, then link, then x/y/z. These are the FK features ("FK kernel") of the paper.
- :meth:`Kinematics.link_poses`: world poses of every URDF link frame (root included),
  shape (N, arms, links, 4, 4).

Features of chains whose movable joints all turn about their z axis (the Kuka iiwa) come from
the compiled kernel of :mod:`dcplan.compiled_fk`, one configuration at a time in compiled code;
other chains, and link poses, from numpy: all arms of a scene share one chain, so the work is
vectorized over N and arms at once, the only Python loop over the joints of one arm.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .scene import Scene
from .transforms import axis_angle_matrix, homogeneous, matrix_from_quat, quat_from_euler
from .urdf import MOVABLE, load_chain

Z = np.array([0.0, 0.0, 1.0])
BLOCK = 512  # configurations per block in :meth:`Kinematics.features`


class Kinematics:
    """Forward kinematics for every arm of ``scene``; precomputes all constant transforms."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        chain = load_chain(scene.robot.urdf)
        self.chain = chain
        self.n_arms = len(scene.arms)
        self.joints_per_arm = chain.dof
        self.n_links = len(chain.links)  # including the root
        self.dof = scene.dof
        self.n_features = self.n_arms * (self.n_links - 1) * 3
        # Base frames of the arms: (A, 3, 3), (A, 3).
        self._base_r = matrix_from_quat(quat_from_euler([[0.0, 0.0, a.yaw] for a in scene.arms]))
        self._base_t = np.array([a.base for a in scene.arms], dtype=np.float64)
        self._origin_r = [j.origin_rotation for j in chain.joints]
        self._origin_t = [j.origin_translation for j in chain.joints]
        self._axis = [j.axis / np.linalg.norm(j.axis) for j in chain.joints]
        self._kind = [j.kind for j in chain.joints]
        self._z_axis = [bool(np.allclose(a, Z)) for a in self._axis]
        # Centre-of-mass offsets of the non-root links, in their link frames: (links-1, 3).
        self._com = np.array([link.com_xyz for link in chain.links[1:]], dtype=np.float64)
        # Compiled path (dcplan.compiled_fk) for chains of revolute-about-z and fixed joints:
        # homogeneous origins (J, 4, 4), base frames (A, 4, 4), movable flags (J,).
        self._lean = all(k != "prismatic" for k in self._kind) and all(
            z or k == "fixed" for z, k in zip(self._z_axis, self._kind)
        )
        self._origin_h = np.stack([homogeneous(r, t) for r, t in zip(self._origin_r, self._origin_t)])
        self._base_h = homogeneous(self._base_r, self._base_t)
        self._movable = np.array([k in MOVABLE for k in self._kind], dtype=np.float64)

    def _frames(self, q: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
        """World rotations (N*A, 3, 3) and origins (N*A, 3) of each link frame, root first.

        Rows are ordered configuration-major, arm-minor. Products with constant matrices are done
        as one (N*A*3, 3) GEMM, so the hot path stays in BLAS and elementwise numpy.
        """
        n = len(q)
        m = n * self.n_arms
        qa = q.reshape(m, self.joints_per_arm)
        cos, sin = np.cos(qa), np.sin(qa)
        r = np.tile(self._base_r, (n, 1, 1))
        t = np.tile(self._base_t, (n, 1))
        rs, ts = [r], [t]
        k = 0
        for j, kind in enumerate(self._kind):
            t = t + (r.reshape(-1, 3) @ self._origin_t[j]).reshape(m, 3)
            r = (r.reshape(-1, 3) @ self._origin_r[j]).reshape(m, 3, 3)
            if kind in MOVABLE:
                angle = qa[:, k]
                k += 1
                if kind == "prismatic":
                    t = t + (r.reshape(-1, 3) @ self._axis[j]).reshape(m, 3) * angle[:, None]
                elif self._z_axis[j]:
                    c, s = cos[:, k - 1, None], sin[:, k - 1, None]
                    c0, c1 = r[:, :, 0].copy(), r[:, :, 1].copy()
                    r[:, :, 0] = c * c0 + s * c1
                    r[:, :, 1] = c * c1 - s * c0
                else:
                    r = r @ axis_angle_matrix(self._axis[j], angle)
            rs.append(r)
            ts.append(t)
        return rs, ts

    def _check(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], bool]:
        q = np.asarray(q, dtype=np.float64)
        single = q.ndim == 1
        q = q.reshape(-1, self.dof)
        return q, single

    def features_one(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (21 x arms,) of one configuration (dof,) radians."""
        return self.features(np.asarray(q, dtype=np.float64).reshape(1, self.dof))[0]

    def features(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (N, 21 x arms) metres for configurations (N, dof) radians ((dof,) -> (21 x arms,)).

        Revolute-about-z chains (the Kuka iiwa) run the compiled kernel of :mod:`dcplan.compiled_fk`
        (0.5 us per 3-arm configuration here, at any batch size); others the blocked numpy path.
        """
        q, single = self._check(q)
        if self._lean:
            from .compiled_fk import com_features_batch

            out = np.empty((len(q), self.n_features))
            com_features_batch(np.ascontiguousarray(q), self.joints_per_arm, self._base_h, self._origin_h,
                               self._movable, self._com, out)
        else:
            out = self.features_numpy(q)
        return out[0] if single else out

    def features_numpy(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (N, F) of configurations (N, dof) by blocked numpy GEMMs (any chain)."""
        n = len(q)
        out = np.empty((n * self.n_arms, self.n_links - 1, 3))
        for lo in range(0, n, BLOCK):  # blocks keep the working set in cache
            rs, ts = self._frames(q[lo : lo + BLOCK])
            rows = slice(lo * self.n_arms, (lo + len(rs[0]) // self.n_arms) * self.n_arms)
            for i in range(1, self.n_links):
                out[rows, i - 1] = ts[i] + (rs[i].reshape(-1, 3) @ self._com[i - 1]).reshape(-1, 3)
        return out.reshape(n, self.n_features)

    def link_poses(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """World poses (N, arms, links, 4, 4) of every URDF link frame, root link first."""
        q, single = self._check(q)
        rs, ts = self._frames(q)
        n = len(q)
        out = np.zeros((n * self.n_arms, self.n_links, 4, 4))
        out[..., 3, 3] = 1.0
        for i in range(self.n_links):
            out[:, i, :3, :3] = rs[i]
            out[:, i, :3, 3] = ts[i]
        out = out.reshape(n, self.n_arms, self.n_links, 4, 4)
        return out[0] if single else out
