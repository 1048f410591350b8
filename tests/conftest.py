"""Shared fixtures: shipped scenes are loaded once per session."""

from __future__ import annotations

import pytest

from dcplan.groundtruth import GroundTruth
from dcplan.scene import Scene, load_scene


@pytest.fixture(scope="session")
def demo_scene() -> Scene:
    return load_scene("demo")


@pytest.fixture(scope="session")
def pareto0() -> Scene:
    return load_scene("paper/pareto-0")


@pytest.fixture(scope="module")
def gt(demo_scene: Scene):
    """Ground truth of the demo scene, one PyBullet client per test module."""
    checker = GroundTruth(demo_scene)
    yield checker
    checker.close()
