"""Batched FK from the URDF against PyBullet's getLinkState on a multi-arm scene with rotated bases."""

from __future__ import annotations

import numpy as np
import pybullet as p

from dcplan.dataset import uniform_samples
from dcplan.kinematics import Kinematics
from dcplan.world import World


def test_features_and_link_poses_match_pybullet(pareto0):
    assert len({round(a.yaw, 3) for a in pareto0.arms}) == 3  # rotated bases
    kin = Kinematics(pareto0)
    world = World.build(pareto0)
    q = uniform_samples(pareto0, 100, 0)
    feats = kin.features(q)
    poses = kin.link_poses(q)
    assert feats.shape == (100, 63) and poses.shape == (100, 3, 8, 4, 4)
    err_com = err_frame = err_rot = 0.0
    for n in range(len(q)):
        world.set_configuration(q[n])
        for a, body in enumerate(world.arms):
            for j in range(7):
                st = p.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=world.client)
                err_com = max(err_com, np.abs(np.array(st[0]) - feats[n, a * 21 + 3 * j : a * 21 + 3 * j + 3]).max())
                # link frames come back in float32 from PyBullet: compare at that precision
                err_frame = max(err_frame, np.abs(np.array(st[4]) - poses[n, a, j + 1, :3, 3]).max())
                rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
                err_rot = max(err_rot, np.abs(rot - poses[n, a, j + 1, :3, :3]).max())
    world.close()
    assert err_com < 1e-6, err_com
    assert err_frame < 1e-5 and err_rot < 1e-5, (err_frame, err_rot)


def test_batched_equals_single_and_root_is_base(pareto0):
    kin = Kinematics(pareto0)
    q = uniform_samples(pareto0, 1100, 1)  # more than one block
    feats = kin.features(q)
    np.testing.assert_allclose(kin.features(q[7]), feats[7], atol=1e-12)  # lean vs blocked path
    np.testing.assert_allclose(np.stack([kin.features(r) for r in q[:20]]), feats[:20], atol=1e-12)
    poses = kin.link_poses(q[:3])
    for a, arm in enumerate(pareto0.arms):
        np.testing.assert_allclose(poses[:, a, 0, :3, 3], np.broadcast_to(arm.base, (3, 3)), atol=1e-12)


def test_compiled_path_equals_numpy_path(pareto0):
    """The compiled FK (revolute-about-z chains) agrees with the blocked numpy path at every size."""
    kin = Kinematics(pareto0)
    assert kin._lean
    q = uniform_samples(pareto0, 600, 5)  # more than one numpy block
    ref = kin.features_numpy(q)
    np.testing.assert_allclose(kin.features(q), ref, atol=1e-12)
    for n in (1, 2, 7):
        np.testing.assert_allclose(kin.features(q[:n]), ref[:n], atol=1e-12)
    np.testing.assert_allclose(kin.features_one(q[9]), ref[9], atol=1e-12)
    np.testing.assert_allclose(kin.features(q[::2]), ref[::2], atol=1e-12)  # a strided view
