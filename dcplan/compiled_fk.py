"""Forward kinematics compiled with numba: the FK features of a chain of revolute-about-z joints.

The same features as :meth:`dcplan.kinematics.Kinematics.features` (every link's centre of mass,
ordered arm, link, xyz), for chains whose movable joints all turn about their own z axis (the Kuka
iiwa's); :meth:`Kinematics.features` uses it for such chains, and the one-state paths of the
learned checkers call it inside their own kernels. Compiled on first use, cached on disk.

numba's disk cache of a caller (:mod:`dcplan.models.tabulated`) does not notice edits to this
module: after changing it, delete the ``*.nbi`` / ``*.nbc`` files under ``dcplan/**/__pycache__``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=True, nogil=True)
def com_features(q, joints, base, origin, movable, com, x):  # type: ignore[no-untyped-def]
    """FK features x (F,) of one configuration q (dof,): every link's centre of mass (arm, link, xyz).

    The running frame's 3 x 4 rows live in scalars; each joint's origin (a rigid transform, last
    row 0 0 0 1) is rotated about its z axis by the joint angle when the joint moves.
    """
    n_joints = origin.shape[0]
    for a in range(base.shape[0]):
        t00, t01, t02, t03 = base[a, 0, 0], base[a, 0, 1], base[a, 0, 2], base[a, 0, 3]
        t10, t11, t12, t13 = base[a, 1, 0], base[a, 1, 1], base[a, 1, 2], base[a, 1, 3]
        t20, t21, t22, t23 = base[a, 2, 0], base[a, 2, 1], base[a, 2, 2], base[a, 2, 3]
        k = a * joints
        for j in range(n_joints):
            o = origin[j]
            m00, m01, m02, m03 = o[0, 0], o[0, 1], o[0, 2], o[0, 3]
            m10, m11, m12, m13 = o[1, 0], o[1, 1], o[1, 2], o[1, 3]
            m20, m21, m22, m23 = o[2, 0], o[2, 1], o[2, 2], o[2, 3]
            if movable[j]:  # origin @ Rz(q): columns 0 and 1 mix
                c, s = np.cos(q[k]), np.sin(q[k])
                k += 1
                m00, m01 = c * m00 + s * m01, c * m01 - s * m00
                m10, m11 = c * m10 + s * m11, c * m11 - s * m10
                m20, m21 = c * m20 + s * m21, c * m21 - s * m20
            t00, t01, t02, t03 = (t00 * m00 + t01 * m10 + t02 * m20, t00 * m01 + t01 * m11 + t02 * m21,
                                  t00 * m02 + t01 * m12 + t02 * m22, t00 * m03 + t01 * m13 + t02 * m23 + t03)
            t10, t11, t12, t13 = (t10 * m00 + t11 * m10 + t12 * m20, t10 * m01 + t11 * m11 + t12 * m21,
                                  t10 * m02 + t11 * m12 + t12 * m22, t10 * m03 + t11 * m13 + t12 * m23 + t13)
            t20, t21, t22, t23 = (t20 * m00 + t21 * m10 + t22 * m20, t20 * m01 + t21 * m11 + t22 * m21,
                                  t20 * m02 + t21 * m12 + t22 * m22, t20 * m03 + t21 * m13 + t22 * m23 + t23)
            cx, cy, cz = com[j, 0], com[j, 1], com[j, 2]
            f = (a * n_joints + j) * 3
            x[f] = t00 * cx + t01 * cy + t02 * cz + t03
            x[f + 1] = t10 * cx + t11 * cy + t12 * cz + t13
            x[f + 2] = t20 * cx + t21 * cy + t22 * cz + t23


@njit(cache=True, fastmath=True, nogil=True)
def com_features_batch(q, joints, base, origin, movable, com, out):  # type: ignore[no-untyped-def]
    """FK features out (N, F) of configurations q (N, dof)."""
    for s in range(q.shape[0]):
        com_features(q[s], joints, base, origin, movable, com, out[s])
