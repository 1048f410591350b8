"""Path files: a planned path as JSON, checked against the scene it is shown or replayed in.

A path file is either a bare list of configurations::

    [[q0_1, ..., q0_dof], [q1_1, ..., q1_dof], ...]

or an object with at least ``waypoints`` (that same list) and optionally the scene it was made
for; other keys (planner, timings, ...) are kept in :attr:`PathFile.extra` and otherwise ignored::

    {"scene": "demo", "fingerprint": "0123456789abcdef", "waypoints": [[...], ...], ...}

Waypoints are radians, arms in scene order, joints 1..7 per arm (the configuration contract).
The fingerprint decides whether a path belongs to a scene; ``scene`` (a short name or a file) is
used to find the scene when none is given, and, when the file has no fingerprint, to check it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import DcplanError
from .readers import FileFormatError, load_json
from .scene import Scene


class PathFileError(DcplanError, ValueError):
    """A path file is missing, malformed, or belongs to another scene.

    Attributes:
        source: the file (or "<data>") the path came from.
    """

    def __init__(self, source: str, message: str) -> None:
        self.source = source
        super().__init__(f"{source}: {message}")


@dataclass(frozen=True)
class PathFile:
    """A parsed path file, not yet checked against a scene (see :func:`load_path`).

    ``waypoints`` is (K, n) float64 radians, K >= 1; ``scene`` and ``fingerprint`` are None when
    the file does not say.
    """

    waypoints: NDArray[np.float64]
    scene: str | None = None
    fingerprint: str | None = None
    source: str = "<data>"
    extra: dict[str, Any] = field(default_factory=dict)

    def check(self, scene: Scene) -> NDArray[np.float64]:
        """The waypoints (K, dof) for ``scene``; raise if they belong to another scene or don't fit.

        Raises PathFileError for another scene's fingerprint or a wrong waypoint length, and
        ConfigurationError (naming waypoint and joint) for values outside the joint limits.
        """
        expected = self.fingerprint
        made_for = f"scene {self.scene!r}" if self.scene else "another scene"
        if expected is None and self.scene is not None and self.scene != scene.name:
            expected = _fingerprint_of(self.scene)
        if expected is not None and expected != scene.fingerprint:
            raise PathFileError(
                self.source,
                f"this path was made for {made_for} (fingerprint {expected}), not for scene "
                f"{scene.name!r} (fingerprint {scene.fingerprint}); view it with the scene it was planned in",
            )
        n = self.waypoints.shape[1]
        if n != scene.dof:
            raise PathFileError(
                self.source,
                f"waypoints have {n} values each, but scene {scene.name!r} has {scene.dof} joints "
                f"({len(scene.arms)} arms x {scene.robot.dof})",
            )
        return scene.validate_configurations(self.waypoints, f"{self.source}: waypoints")


def _fingerprint_of(name: str) -> str | None:
    """Fingerprint of the shipped scene a path file names, or None when it is not one (a name read
    from a file is never taken as a path, so it cannot reach a file outside the shipped scenes)."""
    from .scene import load_shipped_scene

    try:
        return load_shipped_scene(name, "<path file>", "scene").fingerprint
    except DcplanError:
        return None


def parse_path(data: Any, source: str = "<data>") -> PathFile:
    """Validate parsed JSON (a list of configurations, or an object with ``waypoints``)."""
    extra: dict[str, Any] = {}
    scene_name = fingerprint = None
    if isinstance(data, dict):
        if "waypoints" not in data:
            raise PathFileError(source, f"missing required key 'waypoints'; found keys {sorted(data)}")
        scene_name, fingerprint = data.get("scene"), data.get("fingerprint")
        if scene_name is not None and not isinstance(scene_name, str):
            raise PathFileError(source, f"scene: expected a scene name or file, got {scene_name!r}")
        if fingerprint is not None and not isinstance(fingerprint, str):
            raise PathFileError(source, f"fingerprint: expected a string of hex digits, got {fingerprint!r}")
        extra = {k: v for k, v in data.items() if k not in ("waypoints", "scene", "fingerprint")}
        rows, where = data["waypoints"], "waypoints"
    elif isinstance(data, list):
        rows, where = data, "the list of configurations"
    else:
        raise PathFileError(
            source, f"expected a list of configurations or an object with 'waypoints', got {type(data).__name__}"
        )
    if not isinstance(rows, list) or not rows:
        raise PathFileError(source, f"{where}: expected a non-empty list of configurations, got {rows!r:.60}")
    width = None
    for i, row in enumerate(rows):
        if not isinstance(row, list):
            raise PathFileError(source, f"waypoints[{i}]: expected a list of joint values, got {row!r:.60}")
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PathFileError(source, f"waypoints[{i}][{j}]: expected a finite number (radians), got {v!r}")
        if width is None:
            width = len(row)
        elif len(row) != width:
            raise PathFileError(
                source, f"waypoints[{i}] has {len(row)} values, but waypoints[0] has {width}; all must be equal"
            )
    if not width:
        raise PathFileError(source, "waypoints[0]: expected joint values, got an empty list")
    return PathFile(np.array(rows, dtype=np.float64), scene_name, fingerprint, source, extra)


def read_path(path: str | Path) -> PathFile:
    """Read a path file (JSON) without checking it against a scene."""
    path = Path(path)
    try:
        data = load_json(path, "JSON path")
    except FileNotFoundError:
        raise PathFileError(str(path), "no such file") from None
    except OSError as exc:
        raise PathFileError(str(path), f"cannot read ({exc.strerror})") from None
    except FileFormatError as exc:
        raise PathFileError(str(path), exc.detail) from None
    return parse_path(data, str(path))


def load_path(path: str | Path, scene: Scene) -> NDArray[np.float64]:
    """Waypoints (K, dof) radians of a path file, checked against ``scene`` (see :meth:`PathFile.check`)."""
    return read_path(path).check(scene)
