"""Planner presets in MoveIt's ``ompl_planning.yaml`` shape, mapped onto the OMPL wheel's classes.

A preset file (``planners/*.yaml``) looks like::

    planner_configs:
      RRTConnect:
        type: geometric::RRTConnect
        range: 0.0                             # OMPL parameter names, as MoveIt writes them
        longest_valid_segment_fraction: 0.005  # motion-check resolution (fraction of max extent)

Each parameter is applied through the wheel's typed setter (``setRange``, ...): the wheel does not
bind ``params()``. An unknown type or parameter is an error naming the file and the key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ompl import geometric as og

from ..errors import PlanningError
from ..readers import FileFormatError, load_yaml
from ..resources import shipped_dir
from .space import DEFAULT_SEGMENT_FRACTION, check_segment_fraction

PLANNERS_DIR = shipped_dir("planners")
DEFAULT_PRESET = "RRTConnect"

#: Keys MoveIt reads from a planner config that are not planner parameters.
CONTEXT_KEYS = ("type", "longest_valid_segment_fraction")


def _bool(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, int) and v in (0, 1):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("0", "1", "true", "false"):
        return v.strip().lower() in ("1", "true")
    raise TypeError("expected a boolean (true/false or 0/1)")


def _int(v: Any) -> int:
    if isinstance(v, bool):
        raise TypeError("expected an integer")
    f = float(v)
    if not math.isfinite(f) or f != int(f):
        raise ValueError("expected an integer")
    return int(f)


def _float(v: Any) -> float:
    if isinstance(v, bool):
        raise TypeError("expected a number")
    return float(v)


Param = tuple[str, Callable[[Any], Any]]  # (setter name, converter)

_RRTSTAR: dict[str, Param] = {
    "range": ("setRange", _float),
    "goal_bias": ("setGoalBias", _float),
    "rewire_factor": ("setRewireFactor", _float),
    "use_k_nearest": ("setKNearest", _bool),
    "delay_collision_checking": ("setDelayCC", _bool),
    "tree_pruning": ("setTreePruning", _bool),
    "prune_threshold": ("setPruneThreshold", _float),
    "pruned_measure": ("setPrunedMeasure", _bool),
    "informed_sampling": ("setInformedSampling", _bool),
    "sample_rejection": ("setSampleRejection", _bool),
    "new_state_rejection": ("setNewStateRejection", _bool),
    "use_admissible_heuristic": ("setAdmissibleCostToCome", _bool),
    "ordered_sampling": ("setOrderedSampling", _bool),
    "ordering_batch_size": ("setBatchSize", _int),
    "focus_search": ("setFocusSearch", _bool),
    "number_sampling_attempts": ("setNumSamplingAttempts", _int),
}
_KPIECE: dict[str, Param] = {
    "range": ("setRange", _float),
    "border_fraction": ("setBorderFraction", _float),
    "failed_expansion_score_factor": ("setFailedExpansionCellScoreFactor", _float),
    "min_valid_path_fraction": ("setMinValidPathFraction", _float),
}
_FMT: dict[str, Param] = {
    "num_samples": ("setNumSamples", _int),
    "nearest_k": ("setNearestK", _bool),
    "radius_multiplier": ("setRadiusMultiplier", _float),
    "free_space_volume": ("setFreeSpaceVolume", _float),
    "cache_cc": ("setCacheCC", _bool),
    "heuristics": ("setHeuristics", _bool),
    "extended_fmt": ("setExtendedFMT", _bool),
}

#: OMPL class name -> {parameter (OMPL/MoveIt name): (typed setter, converter)}.
PLANNERS: dict[str, dict[str, Param]] = {
    "RRTConnect": {
        "range": ("setRange", _float),
        "intermediate_states": ("setIntermediateStates", _bool),
    },
    "RRT": {
        "range": ("setRange", _float),
        "goal_bias": ("setGoalBias", _float),
        "intermediate_states": ("setIntermediateStates", _bool),
    },
    "PRM": {"max_nearest_neighbors": ("setMaxNearestNeighbors", _int)},
    "PRMstar": {},
    "RRTstar": _RRTSTAR,
    "InformedRRTstar": _RRTSTAR,
    "SORRTstar": _RRTSTAR,
    "BITstar": {
        "rewire_factor": ("setRewireFactor", _float),
        "samples_per_batch": ("setSamplesPerBatch", _int),
        "use_k_nearest": ("setUseKNearest", _bool),
        "use_graph_pruning": ("setPruning", _bool),
        "prune_threshold_as_fractional_cost_change": ("setPruneThresholdFraction", _float),
        "delay_rewiring_to_first_solution": ("setDelayRewiringUntilInitialSolution", _bool),
        "use_just_in_time_sampling": ("setJustInTimeSampling", _bool),
        "drop_unconnected_samples_on_prune": ("setDropSamplesOnPrune", _bool),
        "stop_on_each_solution_improvement": ("setStopOnSolnImprovement", _bool),
        "use_strict_queue_ordering": ("setStrictQueueOrdering", _bool),
        "find_approximate_solutions": ("setConsiderApproximateSolutions", _bool),
    },
    "KPIECE1": {"goal_bias": ("setGoalBias", _float), **_KPIECE},
    "BKPIECE1": dict(_KPIECE),
    "FMT": _FMT,
    "AORRTC": {"range": ("setRange", _float)},
}

#: Allowed values of parameters, by name for every planner: (low, high, low excluded). Fractions
#: and biases as OMPL documents them (KPIECE's setBorderFraction throws outside (0, 1] only when
#: the planner is made; a goal bias of 7 it takes silently); factors and volumes positive. Every
#: float must be finite.
RANGES: dict[str, tuple[float, float, bool]] = {
    "range": (0.0, math.inf, False), "goal_bias": (0.0, 1.0, False), "rewire_factor": (0.0, math.inf, True),
    "prune_threshold": (0.0, 1.0, False), "prune_threshold_as_fractional_cost_change": (0.0, 1.0, False),
    "border_fraction": (0.0, 1.0, True), "failed_expansion_score_factor": (0.0, 1.0, True),
    "min_valid_path_fraction": (0.0, 1.0, False), "radius_multiplier": (0.0, math.inf, True),
    "free_space_volume": (0.0, math.inf, True),
}
#: Integer parameters are counts OMPL takes as unsigned int; FMT* allocates ``num_samples`` states
#: up front and BIT* ``samples_per_batch`` per batch, so they are bounded at 1e6 (about 0.5 GB of
#: states and graph at 21 DoF).
INT_RANGE = (1, 1_000_000)

#: MoveIt's type names that differ from the OMPL class names.
ALIASES = {"KPIECE": "KPIECE1", "BKPIECE": "BKPIECE1"}

#: Planner types MoveIt offers (ompl_interface) that this OMPL wheel does not bind.
MOVEIT_ONLY = (
    "LazyPRM", "LazyPRMstar", "SPARS", "SPARStwo", "EST", "BiEST", "ProjEST", "SBL", "LBKPIECE",
    "STRIDE", "PDST", "LazyRRT", "TRRT", "BiTRRT", "LBTRRT", "LazyLBTRRT", "RRTXstatic",
    "ABITstar", "AITstar", "EITstar",
)


@dataclass(frozen=True)
class Preset:
    """A validated planner preset.

    Attributes:
        name: the key under ``planner_configs``.
        planner: OMPL class name in ``ompl.geometric``.
        parameters: parameter name -> converted value, applied through typed setters.
        segment_fraction: ``longest_valid_segment_fraction``.
        source: the file it came from.
    """

    name: str
    planner: str
    parameters: dict[str, Any] = field(default_factory=dict)
    segment_fraction: float = DEFAULT_SEGMENT_FRACTION
    source: str = "<dict>"

    def make(self, si: Any) -> Any:
        """A new OMPL planner on SpaceInformation ``si`` with this preset's parameters set."""
        planner = getattr(og, self.planner)(si)
        table = PLANNERS[self.planner]
        for key, value in self.parameters.items():
            getattr(planner, table[key][0])(value)
        return planner

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": f"geometric::{self.planner}",
            "parameters": dict(self.parameters),
            "longest_valid_segment_fraction": self.segment_fraction,
            "file": self.source,
        }


def preset_from_dict(name: str, config: Any, source: str = "<dict>") -> Preset:
    """Validate one ``planner_configs`` entry; raise PlanningError naming ``source`` and the key."""
    where = f"{source}: planner_configs.{name}"
    if not isinstance(config, dict):
        raise PlanningError(f"{where}: expected a mapping, got {type(config).__name__}")
    if "type" not in config:
        raise PlanningError(f"{where}.type: missing (e.g. geometric::RRTConnect)")
    raw_type = str(config["type"])
    prefix, _, cls = raw_type.rpartition("::")
    if prefix not in ("geometric", ""):
        raise PlanningError(f"{where}.type: {raw_type!r}: only geometric:: planners are supported")
    cls = ALIASES.get(cls, cls)
    if cls not in PLANNERS:
        if cls in MOVEIT_ONLY or raw_type.rpartition("::")[2] in MOVEIT_ONLY:
            raise PlanningError(
                f"{where}.type: {raw_type!r} is a MoveIt planner type that this OMPL wheel does not "
                f"provide; available: {', '.join('geometric::' + p for p in PLANNERS)}"
            )
        if hasattr(og, cls):
            raise PlanningError(
                f"{where}.type: {raw_type!r} is in this OMPL wheel but dcplan has no parameter table "
                f"for it; supported: {', '.join('geometric::' + p for p in PLANNERS)}"
            )
        raise PlanningError(
            f"{where}.type: unknown planner type {raw_type!r}; "
            f"available: {', '.join('geometric::' + p for p in PLANNERS)}"
        )
    if not hasattr(og, cls):  # pragma: no cover - a wheel without a tabled planner
        raise PlanningError(f"{where}.type: {raw_type!r} is not provided by this OMPL wheel")
    table = PLANNERS[cls]
    params: dict[str, Any] = {}
    fraction = DEFAULT_SEGMENT_FRACTION
    for key, value in config.items():
        if key == "type":
            continue
        if key == "longest_valid_segment_fraction":
            fraction = check_segment_fraction(value, f"{where}.{key}")
            continue
        if key not in table:
            known = ", ".join(list(table) + ["longest_valid_segment_fraction"])
            raise PlanningError(f"{where}.{key}: unknown parameter for geometric::{cls}; known: {known}")
        try:
            params[key] = table[key][1](value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise PlanningError(f"{where}.{key}: {exc}, got {value!r:.60}") from None
        _check_range(f"{where}.{key}", key, params[key])
    return Preset(name, cls, params, fraction, source)


def _check_range(where: str, key: str, value: Any) -> None:
    """PlanningError naming ``where`` unless a converted parameter lies in its :data:`RANGES` entry."""
    if isinstance(value, bool):
        return
    lo, hi, open_lo = RANGES.get(key, (-math.inf, math.inf, False))
    if isinstance(value, int):
        lo, hi = INT_RANGE
        if not lo <= value <= hi:
            raise PlanningError(f"{where}: expected an integer in [{lo:,}, {hi:,}], got {value!r}")
        return
    if math.isfinite(value) and (lo < value if open_lo else lo <= value) and value <= hi:
        return
    if math.isfinite(hi):
        want = f"a number in {'(' if open_lo else '['}{lo:g}, {hi:g}]"
    else:
        want = f"a finite number {'>' if open_lo else '>='} {lo:g}"
    raise PlanningError(f"{where}: expected {want}, got {value!r}")


#: Parsed preset files by (path, modification time, size): a planner call loads its preset, and
#: parsing the shipped YAML files took ~4 ms a call (a learned roadmap plans many short growths).
_PARSED: dict[tuple[str, int, int], dict[str, Preset]] = {}


def load_preset_file(path: str | Path) -> dict[str, Preset]:
    """All presets of one file, by name (parsed once while the file is unchanged)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError as exc:
        raise PlanningError(f"{path}: cannot read preset file ({exc.strerror})") from None
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _PARSED:
        _PARSED[key] = _parse_preset_file(path)
    return dict(_PARSED[key])


def _parse_preset_file(path: Path) -> dict[str, Preset]:
    try:
        data = load_yaml(path, "YAML preset")
    except OSError as exc:
        raise PlanningError(f"{path}: cannot read preset file ({exc.strerror})") from None
    except FileFormatError as exc:
        raise PlanningError(f"{path}: {exc.detail}") from None
    if not isinstance(data, dict) or not isinstance(data.get("planner_configs"), dict):
        raise PlanningError(f"{path}: planner_configs: missing; expected a mapping of preset names")
    unknown = sorted(set(data) - {"planner_configs"})
    if unknown:
        raise PlanningError(f"{path}: {unknown[0]}: unknown top-level key; expected planner_configs")
    return {str(k): preset_from_dict(str(k), v, str(path)) for k, v in data["planner_configs"].items()}


def available_presets(directory: str | Path = PLANNERS_DIR) -> dict[str, Preset]:
    """Every preset in the ``*.yaml`` files of ``directory`` (the shipped ``planners/``)."""
    out: dict[str, Preset] = {}
    for f in sorted(Path(directory).glob("*.yaml")):
        for name, preset in load_preset_file(f).items():
            if name in out:
                raise PlanningError(f"{f}: planner_configs.{name}: also defined in {out[name].source}")
            out[name] = preset
    return out


def load_preset(name_or_path: str | Path | Preset = DEFAULT_PRESET) -> Preset:
    """A preset by name (searched in ``planners/``), or from a file holding exactly one preset.

    ``FILE.yaml:NAME`` picks one preset of a file with several.
    """
    if isinstance(name_or_path, Preset):
        return name_or_path
    text = str(name_or_path)
    file, _, pick = text.partition(":") if ".yaml:" in text or ".yml:" in text else (text, "", "")
    p = Path(file)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        presets = load_preset_file(p)
        if pick:
            if pick not in presets:
                raise PlanningError(f"{p}: no preset {pick!r}; it has {', '.join(presets)}")
            return presets[pick]
        if len(presets) != 1:
            raise PlanningError(f"{p}: holds {len(presets)} presets ({', '.join(presets)}); pick one as {p}:NAME")
        return next(iter(presets.values()))
    presets = available_presets()
    folded = {k.lower(): k for k in presets}
    if text not in presets and text.lower() in folded:
        text = folded[text.lower()]
    if text not in presets:
        raise PlanningError(f"unknown preset {text!r}; shipped presets: {', '.join(presets)} (or give a YAML file)")
    return presets[text]
