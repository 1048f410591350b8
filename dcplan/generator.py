"""The paper's scene generator, reproducing the accompanying code's draw order exactly.

Seeding numpy's legacy global generator with ``seed`` and drawing bases, base orientations,
obstacle centres and obstacle orientations in that order gives the paper's own scenes
(see ``shared/reference/facts.md`` section 2). The global generator's state is saved and restored,
so calling this does not disturb the caller's ``np.random`` stream.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import DcplanError
from .scene import DEFAULT_URDF, Arm, CollisionRules, Obstacle, Robot, Scene
from .transforms import quat_from_euler

#: Base distance rules (d_min, d_max) in metres per arrangement.
ARRANGEMENTS: dict[str, tuple[float, float]] = {
    "default": (0.5, 5.0),
    "close": (0.5, 2.0),
    "far": (2.0, 5.0),
}
#: Joint limits of the paper (degrees), joints 1..7 of the Kuka iiwa.
PAPER_LIMITS_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
OBSTACLE_SIZE = 0.1  # cube half-extent and sphere radius, metres
MAX_DRAWS = 1_000_000


def generate(
    arms: int,
    obstacles: int,
    arrangement: str = "default",
    seed: int = 0,
    name: str | None = None,
) -> Scene:
    """Generate a paper-style scene: ``arms`` Kuka iiwa arms and ``obstacles`` cubes/spheres.

    Raises DcplanError for a bad argument or when rejection sampling cannot place everything.
    """
    if isinstance(arms, bool) or not isinstance(arms, int) or arms < 1:
        raise DcplanError(f"arms: expected an integer >= 1, got {arms!r}")
    if isinstance(obstacles, bool) or not isinstance(obstacles, int) or obstacles < 0:
        raise DcplanError(f"obstacles: expected an integer >= 0, got {obstacles!r}")
    if arrangement not in ARRANGEMENTS:
        raise DcplanError(f"arrangement: expected one of {list(ARRANGEMENTS)}, got {arrangement!r}")
    d_min, d_max = ARRANGEMENTS[arrangement]
    saved = np.random.get_state()
    try:
        np.random.seed(seed)
        bases = _bases(arms, d_min, d_max)
        base_rpy = 2 * math.pi * np.random.rand(arms, 3)
        base_rpy[:, :2] = 0.0
        centres = _obstacle_centres(obstacles, bases)
        obstacle_rpy = 2 * math.pi * np.random.rand(obstacles, 3)
    finally:
        np.random.set_state(saved)

    limits = tuple((-math.radians(d), math.radians(d)) for d in PAPER_LIMITS_DEG)
    obs = []
    for i, (c, rpy) in enumerate(zip(centres, obstacle_rpy)):
        quat = tuple(float(v) for v in quat_from_euler(rpy))
        pos = tuple(float(v) for v in c)
        if i % 2 == 0:
            obs.append(Obstacle("box", pos, quat, half_extents=(OBSTACLE_SIZE,) * 3))  # type: ignore[arg-type]
        else:
            obs.append(Obstacle("sphere", pos, quat, radius=OBSTACLE_SIZE))  # type: ignore[arg-type]
    provenance = {
        "generator": "paper",
        "arms": arms,
        "obstacles": obstacles,
        "arrangement": arrangement,
        "d_min": d_min,
        "d_max": d_max,
        "seed": seed,
        "obstacle_euler": [[float(v) for v in rpy] for rpy in obstacle_rpy],
    }
    return Scene(
        name or f"generated-{arms}arms-{obstacles}obs-{arrangement}-{seed}",
        Robot(DEFAULT_URDF, limits),  # type: ignore[arg-type]
        tuple(Arm((float(b[0]), float(b[1]), 0.0), float(rpy[2])) for b, rpy in zip(bases, base_rpy)),
        tuple(obs),
        CollisionRules(self_collision=False, floor=False),
        provenance,
    )


def _bases(n: int, d_min: float, d_max: float) -> np.ndarray:
    bases: list[np.ndarray] = []
    for _ in range(MAX_DRAWS):
        if len(bases) == n:
            break
        cand = np.array([np.random.uniform(-1.5, 1.5), np.random.uniform(-1.5, 1.5), 0.0])
        if not bases:
            bases.append(cand)
            continue
        d = np.linalg.norm(np.array(bases) - cand, axis=1)
        if np.all(d >= d_min) and np.any(d <= d_max):
            bases.append(cand)
    else:
        raise DcplanError(f"could not place {n} arm bases with distances in [{d_min}, {d_max}] m")
    return np.array(bases)


def _obstacle_centres(m: int, bases: np.ndarray) -> np.ndarray:
    centres: list[np.ndarray] = []
    for _ in range(MAX_DRAWS):
        if len(centres) == m:
            break
        cand = np.array(
            [np.random.uniform(-2, 2), np.random.uniform(-2, 2), np.random.uniform(0.1, 1.75)]
        )
        d_base = np.linalg.norm(bases - cand, axis=1)
        if not (np.all(d_base >= 0.5) and np.any(d_base <= 1.25)):
            continue
        if centres:
            d_obs = np.linalg.norm(np.array(centres) - cand, axis=1)
            if not (np.all(d_obs >= 0.1) and np.any(d_obs <= 10.0)):
                continue
        centres.append(cand)
    else:
        raise DcplanError(f"could not place {m} obstacles within the generator's distance rules")
    return np.array(centres).reshape(-1, 3)


def paper_families() -> list[tuple[str, int, int, str, int]]:
    """The paper's scene families as (short name, arms, obstacles, arrangement, seed) rows."""
    rows = [(f"paper/pareto-{s}", 3, 25, "default", s) for s in range(3)]
    rows += [(f"paper/dof-{a}arms-{s}", a, 25, "default", s) for a in range(1, 7) for s in range(3)]
    rows += [
        (f"paper/density-{arr}-{m}obs-{s}", 3, m, arr, s)
        for arr in ("close", "far")
        for m in range(10, 61, 10)
        for s in range(3)
    ]
    return rows


#: The small scene shipped for tests and demos: (short name, arms, obstacles, arrangement, seed).
DEMO = ("demo", 2, 8, "close", 3)


def shipped_scenes() -> list[Scene]:
    """Every scene shipped under ``scenes/``: the paper's families and the demo scene."""
    return [generate(a, m, arr, s, name=name) for name, a, m, arr, s in paper_families() + [DEMO]]


if __name__ == "__main__":  # python -m dcplan.generator [FOLDER]: rewrite the shipped scene files
    import sys
    from pathlib import Path

    from .scene import save_scene

    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "scenes")
    for scene in shipped_scenes():
        save_scene(scene, folder / f"{scene.name}.yaml")
    print(f"wrote {len(shipped_scenes())} scenes under {folder}")
