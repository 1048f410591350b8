"""Shared fixtures: shipped scenes are loaded once per session."""

from __future__ import annotations

import pytest

from dcplan.scene import Scene, load_scene


@pytest.fixture(scope="session")
def demo_scene() -> Scene:
    return load_scene("demo")


@pytest.fixture(scope="session")
def pareto0() -> Scene:
    return load_scene("paper/pareto-0")
