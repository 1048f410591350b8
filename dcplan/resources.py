"""Where the shipped data lies: the scenes (``scenes/``) and the planner presets (``planners/``).

The repository keeps them as top-level folders (their source of truth). A wheel (``pip install .``,
``pip wheel .``) carries them inside the package as ``dcplan/scenes`` and ``dcplan/planners``
(``pyproject.toml`` maps the top-level folders there); a source checkout or an editable install
(``pip install -e .``) reads the top-level folders themselves.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def shipped_dir(name: str) -> Path:
    """The folder of shipped data ``name`` ("scenes" or "planners"): in the package, else in the checkout."""
    inside = PACKAGE_DIR / name
    return inside if inside.is_dir() else PACKAGE_DIR.parent / name
