"""Planning with a learned (or exact) collision checker in OMPL.

- :mod:`.space`: the joint-limit state space (:class:`JointSpace`);
- :mod:`.checkers`: the validity checker and the batched motion validator;
- :mod:`.presets`: planner presets in MoveIt's ``ompl_planning.yaml`` shape;
- :mod:`.plan`: :func:`plan` -> :class:`PlanResult`;
- :mod:`.verify`: dense ground-truth verification and repair;
- :mod:`.exact`: exact certification of a path (clearances and a motion bound);
- :mod:`.harvest`: the states a planner checked, saved as a labelled dataset.

Importing this package imports OMPL (not PyBullet or torch).
"""

from .checkers import BatchedMotionValidator, CheckCounts, CheckerValidity, Recorder, install
from .harvest import HarvestReport, harvest, harvested_dataset
from .plan import (
    PlanResult,
    checker_name,
    plan,
    random_free_configuration,
    random_query,
    seed_ompl,
    set_ompl_log_level,
    straight_line_collides,
)
from .presets import DEFAULT_PRESET, PLANNERS, Preset, available_presets, load_preset
from .space import JointSpace, interpolate_edge, segment_count
from .exact import Certification, ExactCertifier, certify_path
from .verify import (
    DEFAULT_VERIFY_FACTOR,
    Checked,
    RepairReport,
    Verification,
    check_path,
    repair,
    verify_and_repair,
    verify_path,
)

__all__ = [
    "DEFAULT_PRESET",
    "DEFAULT_VERIFY_FACTOR",
    "PLANNERS",
    "BatchedMotionValidator",
    "Certification",
    "CheckCounts",
    "Checked",
    "CheckerValidity",
    "ExactCertifier",
    "HarvestReport",
    "JointSpace",
    "PlanResult",
    "Preset",
    "Recorder",
    "RepairReport",
    "Verification",
    "available_presets",
    "certify_path",
    "check_path",
    "checker_name",
    "harvest",
    "harvested_dataset",
    "install",
    "interpolate_edge",
    "load_preset",
    "plan",
    "random_free_configuration",
    "random_query",
    "repair",
    "seed_ompl",
    "segment_count",
    "set_ompl_log_level",
    "straight_line_collides",
    "verify_and_repair",
    "verify_path",
]
