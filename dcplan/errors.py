"""Exceptions raised by dcplan. Every error a user can cause derives from :class:`DcplanError`."""

from __future__ import annotations


class DcplanError(Exception):
    """Root of all dcplan errors: bad input, mismatched files, unsolvable requests."""


class SceneError(DcplanError, ValueError):
    """A scene file or scene description is invalid.

    Attributes:
        source: the file (or "<dict>") the scene came from.
        field: dotted path of the offending field, e.g. ``obstacles[3].radius``.
    """

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {message}")


class DatasetError(DcplanError, ValueError):
    """A dataset file is missing, malformed, or belongs to another scene."""


class ConfigurationError(DcplanError, ValueError):
    """Configurations have the wrong shape or lie outside the joint limits."""


class ModelError(DcplanError, ValueError):
    """A model file is missing, malformed, not a dcplan model, or fitted on another scene; or a
    model's hyperparameters are invalid."""


class PlanningError(DcplanError, ValueError):
    """A planning request is invalid (bad start or goal, bad preset) or a planner cannot run."""


class OutputError(DcplanError):
    """An output path cannot be written: it is a folder (or a file where a folder is needed), its
    folder cannot be created, or the file system refuses the write."""


class CollidingEndpointError(PlanningError):
    """The start or goal of one query is in collision (per the checker or ground truth).

    A property of that query alone: a benchmark records it for the run and goes on, while any
    other :class:`PlanningError` (a bad time limit, a bad preset) stops the whole request.
    """
