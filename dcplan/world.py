"""A PyBullet DIRECT world built from a Scene: one body per arm and per obstacle.

Each World owns its own physics client, so several can live in one process and each worker
process builds its own. Nothing here is shared between clients.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .scene import Scene
from .transforms import quat_from_euler
from .urdf import resolve


def quiet_pybullet_import() -> None:
    """Import pybullet without its build-time banner on the terminal (it writes to fds 1 and 2)."""
    import os
    import sys

    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            os.dup2(devnull.fileno(), 2)
            import pybullet  # noqa: F401
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


@dataclass
class World:
    """PyBullet bodies for a scene. Create with :meth:`build`; call :meth:`close` when done."""

    scene: Scene
    client: int
    arms: list[int]  # body ids, scene order
    obstacles: list[int]  # body ids, scene order
    floor: int | None  # body id of the plane, or None when the scene ignores the floor
    joints: list[int]  # movable joint indices of one arm (same for every arm)

    @classmethod
    def build(cls, scene: Scene) -> World:
        quiet_pybullet_import()
        import pybullet as p
        import pybullet_data

        client = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        urdf = str(resolve(scene.robot.urdf))
        flags = p.URDF_USE_IMPLICIT_CYLINDER
        if scene.collision.self_collision:
            flags |= p.URDF_USE_SELF_COLLISION | p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        arms = [
            p.loadURDF(
                urdf,
                list(a.base),
                [float(v) for v in quat_from_euler([0.0, 0.0, a.yaw])],
                useFixedBase=True,
                flags=flags,
                physicsClientId=client,
            )
            for a in scene.arms
        ]
        joints = [
            j
            for j in range(p.getNumJoints(arms[0], physicsClientId=client))
            if p.getJointInfo(arms[0], j, physicsClientId=client)[2] != p.JOINT_FIXED
        ]
        obstacles = []
        for o in scene.obstacles:
            if o.shape == "box":
                shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(o.half_extents), physicsClientId=client)  # type: ignore[arg-type]
            else:
                shape = p.createCollisionShape(p.GEOM_SPHERE, radius=o.radius, physicsClientId=client)
            obstacles.append(
                p.createMultiBody(
                    baseMass=0.0,
                    baseCollisionShapeIndex=shape,
                    basePosition=list(o.position),
                    baseOrientation=list(o.orientation),
                    physicsClientId=client,
                )
            )
        floor = None
        if scene.collision.floor:
            floor = p.loadURDF("plane.urdf", useFixedBase=True, physicsClientId=client)
        return cls(scene, client, arms, obstacles, floor, joints)

    @property
    def n_links(self) -> int:
        """Links per arm, not counting the base (PyBullet link indices 0..n_links-1)."""
        import pybullet as p

        return p.getNumJoints(self.arms[0], physicsClientId=self.client)

    def set_configuration(self, q: NDArray[np.float64]) -> None:
        """Place every arm at ``q`` (dof,) radians, arms in scene order."""
        import pybullet as p

        k = len(self.joints)
        values = np.asarray(q, dtype=np.float64).reshape(len(self.arms), k).tolist()
        for body, row in zip(self.arms, values):
            # One call per arm (~3.5x faster than one resetJointState per joint).
            p.resetJointStatesMultiDof(body, self.joints, targetValues=[[v] for v in row], physicsClientId=self.client)

    def close(self) -> None:
        import pybullet as p

        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = -1
