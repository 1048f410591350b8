"""Batched forward kinematics of a scene's arms, computed from the URDF (no PyBullet calls).

For configurations Q (N, dof) radians it gives:
- :meth:`Kinematics.features`: world positions of the centres of mass of PyBullet links 0..6 of
  every arm (URDF links 1..7, the base excluded), shape (N, 21 x arms), metres, arms in scene
  order, then link, then x/y/z. These are the FK features ("FK kernel") of the paper.
- :meth:`Kinematics.link_poses`: world poses of every URDF link frame (root included),
  shape (N, arms, links, 4, 4).

All arms of a scene share one chain, so the work is vectorized over N and arms at once; the only
Python loop is over the joints of one arm (7 for the Kuka iiwa).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .scene import Scene
from .transforms import axis_angle_matrix, homogeneous, matrix_from_quat, quat_from_euler
from .urdf import MOVABLE, load_chain

Z = np.array([0.0, 0.0, 1.0])
BLOCK = 512  # configurations per block in :meth:`Kinematics.features`
LEAN_MAX = 4  # up to this many configurations, :meth:`Kinematics.features` takes the lean path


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
        # Lean path for one configuration: homogeneous origins (J, 4, 4), base frames (A, 4, 4).
        self._lean = all(k != "prismatic" for k in self._kind) and all(
            z or k == "fixed" for z, k in zip(self._z_axis, self._kind)
        )
        self._origin_h = np.stack([homogeneous(r, t) for r, t in zip(self._origin_r, self._origin_t)])
        self._base_h = homogeneous(self._base_r, self._base_t)
        self._movable_idx = np.array([j for j, k in enumerate(self._kind) if k in MOVABLE], dtype=np.intp)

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

    def _features_lean(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (N, F) of a few configurations (N, dof): homogeneous 4x4 products, few numpy calls."""
        n = len(q)
        qa = q.reshape(n * self.n_arms, self.joints_per_arm)
        c = np.cos(qa)[:, :, None]
        s = np.sin(qa)[:, :, None]
        o = self._origin_h[self._movable_idx]  # (K, 4, 4)
        mv = np.empty((len(qa),) + o.shape)  # origin @ Rz(q) per movable joint: columns 0, 1 mix
        mv[..., 0] = c * o[:, :, 0] + s * o[:, :, 1]
        mv[..., 1] = c * o[:, :, 1] - s * o[:, :, 0]
        mv[..., 2:] = o[..., 2:]
        if len(self._movable_idx) == len(self._kind):
            m = mv
        else:
            m = np.broadcast_to(self._origin_h, (len(qa),) + self._origin_h.shape).copy()
            m[:, self._movable_idx] = mv
        t = np.tile(self._base_h, (n, 1, 1))
        frames = []
        for j in range(len(self._kind)):
            t = t @ m[:, j]
            frames.append(t)
        f = np.stack(frames, axis=1)  # (N*A, J, 4, 4): frames of links 1..J
        out = (f[..., :3, :3] @ self._com[:, :, None])[..., 0] + f[..., :3, 3]
        return out.reshape(n, self.n_features)

    def features_one(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (21 x arms,) of one configuration (dof,) radians, by the lean path."""
        return self.features(np.asarray(q, dtype=np.float64).reshape(1, self.dof))[0]

    def features(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """FK features (N, 21 x arms) metres for configurations (N, dof) radians ((dof,) -> (21 x arms,))."""
        q, single = self._check(q)
        n = len(q)
        if self._lean and n <= LEAN_MAX:
            out = self._features_lean(q)
            return out[0] if single else out
        out = np.empty((n * self.n_arms, self.n_links - 1, 3))
        for lo in range(0, n, BLOCK):  # blocks keep the working set in cache
            rs, ts = self._frames(q[lo : lo + BLOCK])
            rows = slice(lo * self.n_arms, (lo + len(rs[0]) // self.n_arms) * self.n_arms)
            for i in range(1, self.n_links):
                out[rows, i - 1] = ts[i] + (rs[i].reshape(-1, 3) @ self._com[i - 1]).reshape(-1, 3)
        out = out.reshape(n, self.n_features)
        return out[0] if single else out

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
