"""The learned-checker contract: :class:`CollisionModel`, its file format and :func:`load_model`.

A model maps configurations Q (N, dof) radians to scores (N,) float64; ``score > threshold``
means collision. FK features (:class:`dcplan.kinematics.Kinematics`) are computed inside, batched.
``check`` is ``collides``: the same contract as :meth:`dcplan.groundtruth.GroundTruth.check`, so
a planner never knows which checker it holds.

Estimators follow scikit-learn's habits: the constructor only stores hyperparameters (a typed
dataclass per kind; unknown keys are errors), :meth:`CollisionModel.fit` learns and sets
trailing-underscore attributes and returns ``self``.

Model file: safetensors (tensors only, never pickle), with one JSON header stored under the
metadata key ``"dcplan"``::

    {"format": "dcplan-model", "version": 1, "kind": "deepcollide", "code_version": 2,
     "hyperparameters": {...}, "threshold": 0.0,
     "features": {"type": "fk-com", "n_features": 63, "arms": 3, "robot": "kuka_iiwa/model.urdf"},
     "scene": {"name": "paper/pareto-0", "fingerprint": "...", "dof": 21},
     "training": {...}}

Loading reads the header and the tensors; it never executes anything from the file.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigurationError, ModelError
from ..files import atomic_write_bytes
from ..kinematics import Kinematics
from ..readers import FileFormatError, parse_json
from ..scene import Scene

FORMAT = "dcplan-model"
VERSION = 1
HEADER_KEY = "dcplan"
FEATURES = "fk-com"  # link centre-of-mass positions, facts section 4

#: kind name -> model class; filled by subclasses defining ``kind``.
MODEL_KINDS: dict[str, type[CollisionModel]] = {}


# --------------------------------------------------------------------------- hyperparameters


def _coerce(name: str, value: Any, typ: Any, owner: str) -> Any:
    """``value`` converted to the field type ``typ`` (strings like "1e-3" or "true" accepted)."""
    try:
        if typ is bool:
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError(value)
            if isinstance(value, (bool, np.bool_)) or value in (0, 1):
                return bool(value)
            raise ValueError(value)
        if typ is int:
            if isinstance(value, str):
                f = float(value)
            elif isinstance(value, (bool, np.bool_)):
                raise ValueError(value)
            else:
                f = float(value)
            if not np.isfinite(f) or f != int(f):
                raise ValueError(value)
            return int(f)
        if typ is float:
            if isinstance(value, (bool, np.bool_)):
                raise ValueError(value)
            f = float(value)
            if not np.isfinite(f):  # NaN or inf in a setting trains a model that answers nothing
                raise ModelError(f"{owner} hyperparameter {name}: expected a finite number, got {value!r}")
            return f
        if typ is str:
            return str(value)
    except ModelError:
        raise
    except (TypeError, ValueError, OverflowError):
        raise ModelError(
            f"{owner} hyperparameter {name}: expected {typ.__name__}, got {value!r}"
        ) from None
    return value


def check_bounds(owner: str, hp: Any, bounds: dict[str, tuple[float, float]]) -> None:
    """ModelError naming the first setting of ``hp`` outside its closed range ``bounds[name]``."""
    def text(x: float) -> str:
        return str(int(x)) if float(x).is_integer() else f"{x:g}"

    for name, (lo, hi) in bounds.items():
        v = getattr(hp, name)
        if not lo <= v <= hi:
            raise ModelError(f"{owner} hyperparameter {name}: expected a value in [{text(lo)}, {text(hi)}], got {v!r}")


def check_threshold(value: Any, name: str = "threshold") -> float:
    """``value`` as a finite float; ModelError otherwise. A NaN threshold would make
    ``score > threshold`` False everywhere: a checker that calls every state free."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{name}: expected a finite number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ModelError(f"{name}: expected a finite number, got {value!r}")
    return v


def make_hyperparameters(cls: type[Any], values: dict[str, Any], owner: str) -> Any:
    """Build the dataclass ``cls`` from ``values``; unknown keys and bad types raise ModelError."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ModelError(
            f"{owner}: unknown hyperparameter {', '.join(unknown)}; valid: {', '.join(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(k, v, hints[k], owner) for k, v in values.items()}
    hp = cls(**kwargs)
    check = getattr(hp, "validate", None)
    if check is not None:
        check(owner)
    return hp


# --------------------------------------------------------------------------- the contract


class CollisionModel(ABC):
    """A learned collision checker for one scene.

    Args:
        scene: the scene the model is for (its fingerprint is checked on fit and load).
        threshold: decision threshold; ``score > threshold`` means collision.
        **hyperparameters: the kind's settings (see ``Hyperparameters`` of each subclass).

    Attributes set by :meth:`fit` (or :func:`load_model`): ``training_summary_`` (dict).
    """

    kind: ClassVar[str] = ""
    #: Version of the kind's training code; bumped when it changes what a fit learns (part of the
    #: model cache key, :func:`dcplan.cache.model_key`, and of the file's header).
    code_version: ClassVar[int] = 1
    Hyperparameters: ClassVar[type[Any]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.kind:
            MODEL_KINDS[cls.kind] = cls

    def __init__(self, scene: Scene, threshold: float = 0.0, **hyperparameters: Any) -> None:
        if not isinstance(scene, Scene):
            raise TypeError(f"scene: expected a dcplan Scene, got {type(scene).__name__}")
        self.scene = scene
        self.threshold = threshold
        self.hp = make_hyperparameters(self.Hyperparameters, hyperparameters, self.kind)
        self.kinematics = Kinematics(scene)
        self.training_summary_: dict[str, Any] = {}
        self.calibration_: Any = None  # a dcplan.models.calibration.Calibration, set by calibrate()
        self._fitted = False

    # ----------------------------------------------------------------- public API

    @property
    def threshold(self) -> float:
        """Decision threshold, a finite number: ``score > threshold`` means collision."""
        return self._threshold

    @threshold.setter
    def threshold(self, value: Any) -> None:
        self._threshold = check_threshold(value)

    @property
    def hyperparameters(self) -> dict[str, Any]:
        """The hyperparameters as a plain dict (JSON-friendly)."""
        return dataclasses.asdict(self.hp)

    @property
    def n_features(self) -> int:
        """Number of FK features per configuration (21 per arm)."""
        return int(self.kinematics.n_features)

    @property
    def fitted(self) -> bool:
        return self._fitted

    def fit(self, dataset: Any, **options: Any) -> CollisionModel:
        """Learn from ``dataset`` (a :class:`dcplan.dataset.Dataset` of this scene); returns self.

        ``options`` are passed to the kind's learner (e.g. ``progress=True``).
        """
        dataset.check_scene(self.scene)
        if len(dataset) < 2:
            raise ModelError(f"{self.kind}: need at least 2 training samples, got {len(dataset)}")
        x = self.kinematics.features(dataset.q)
        self.training_summary_ = dict(self._fit(x, dataset.collides, dataset, **options))
        self.training_summary_.setdefault("n_train", len(dataset))
        self.training_summary_.setdefault("occupancy", float(dataset.occupancy))
        self.training_summary_.setdefault("dataset_source", dataset.source)
        self.training_summary_.setdefault("data_digest", dataset.digest())
        self._fitted = True
        return self

    def features(self, q: Any) -> NDArray[np.float64]:
        """FK features (N, n_features) metres for configurations (N, dof) or (dof,) radians."""
        return self.kinematics.features(self._as_batch(q))

    def score(self, q: Any) -> NDArray[np.float64]:
        """Scores (N,) float64 for configurations (N, dof) radians; > threshold = collision.

        One configuration (dof,) gives a 0-d score, as :meth:`GroundTruth.check` gives one label.
        """
        self._require_fitted()
        q2 = self._as_batch(q)
        if len(q2) == 0:
            return np.zeros(0)
        out = self._score_configurations(q2)
        return out.reshape(()) if np.ndim(q) == 1 else out

    def score_features(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (N,) float64 for FK features (N, n_features) metres (FK excluded)."""
        self._require_fitted()
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ConfigurationError(f"features: expected shape (N, {self.n_features}), got {x.shape}")
        return self._score_features(x)

    def collides(self, q: Any) -> NDArray[np.bool_]:
        """Collision labels (N,) bool for configurations (N, dof) radians ((dof,) -> 0-d)."""
        return self.score(q) > self.threshold

    check = collides

    def __call__(self, q: Any) -> NDArray[np.bool_]:
        return self.collides(q)

    def score_one(self, q: Any) -> float:
        """Score of one configuration (dof,) radians; the lean single-state path."""
        self._require_fitted()
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.scene.dof,):
            raise ConfigurationError(f"q: expected shape ({self.scene.dof},), got {q.shape}")
        return self._score_configuration(q)

    def collides_one(self, q: Any) -> bool:
        """True if one configuration (dof,) radians is in collision."""
        return self.score_one(q) > self.threshold

    def threshold_for(self, eps: Any) -> float:
        """The threshold at which P(collides | the model says free) <= ``eps`` on the model's
        calibration data (:mod:`dcplan.models.calibration`); ModelError if it has none."""
        from .calibration import threshold_for

        return threshold_for(self, eps)

    def save(self, path: str | Path) -> None:
        """Write the model to ``path`` (safetensors + JSON header), atomically."""
        from safetensors.numpy import save as st_save

        self._require_fitted()
        tensors = {k: v if v.flags.c_contiguous else np.ascontiguousarray(v) for k, v in self._tensors().items()}
        header = {
            "format": FORMAT,
            "version": VERSION,
            "kind": self.kind,
            "code_version": self.code_version,
            "hyperparameters": self.hyperparameters,
            "threshold": self.threshold,
            "features": self._feature_definition(),
            "scene": {
                "name": self.scene.name,
                "fingerprint": self.scene.fingerprint,
                "dof": self.scene.dof,
            },
            "training": _jsonable(self.training_summary_),
        }
        if self.calibration_ is not None:
            header["calibration"] = self.calibration_.to_json()
        data = st_save(tensors, metadata={HEADER_KEY: json.dumps(header)})
        atomic_write_bytes(path, data)

    def identity(self) -> str:
        """A digest of what decides this model's answers (kind, threshold, scene, tensors): 16 hex digits."""
        import hashlib

        self._require_fitted()
        h = hashlib.sha256(f"{self.kind}|{self.threshold!r}|{self.scene.fingerprint}".encode())
        for k, v in sorted(self._tensors().items()):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v).tobytes())
        return h.hexdigest()[:16]

    def __repr__(self) -> str:
        hp = ", ".join(f"{k}={v!r}" for k, v in self.hyperparameters.items())
        return f"{type(self).__name__}(scene={self.scene.name!r}, threshold={self.threshold!r}, {hp})"

    # ----------------------------------------------------------------- for subclasses

    @abstractmethod
    def _fit(self, x: NDArray[np.float64], y: NDArray[np.bool_], dataset: Any, **options: Any) -> dict[str, Any]:
        """Learn from features x (N, F) and labels y (N,) bool; return a training summary."""

    @abstractmethod
    def _score_features(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (N,) float64 for features (N, F)."""

    def _score_configurations(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (N,) of validated configurations (N, dof), N >= 1: FK, then the features' scores."""
        return self.score_features(self.kinematics.features(q))

    def _score_configuration(self, q: NDArray[np.float64]) -> float:
        """Score of one validated configuration (dof,) float64: lean FK, then the one-state path."""
        return self._score_one(self.kinematics.features_one(q))

    def _score_one(self, x: NDArray[np.float64]) -> float:
        """Score of one feature vector (F,). Subclasses override with a lean path."""
        return float(self._score_features(x[None, :])[0])

    @abstractmethod
    def _tensors(self) -> dict[str, NDArray[Any]]:
        """The learned state as named numpy arrays (saved with safetensors)."""

    def _expected_tensors(self) -> dict[str, tuple[int | None, ...]] | None:
        """Shapes the model file's tensors must have for these hyperparameters (None in a shape:
        any length), computed without allocating them; None: :meth:`_load_tensors` checks."""
        return None

    @abstractmethod
    def _load_tensors(self, tensors: dict[str, NDArray[Any]], header: dict[str, Any], path: str) -> None:
        """Restore the learned state; raise ModelError naming ``path`` if tensors are wrong."""

    # ----------------------------------------------------------------- helpers

    def _feature_definition(self) -> dict[str, Any]:
        return {
            "type": FEATURES,
            "n_features": self.n_features,
            "arms": len(self.scene.arms),
            "robot": self.scene.robot.urdf,
        }

    def _as_batch(self, q: Any) -> NDArray[np.float64]:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.scene.dof:
            raise ConfigurationError(
                f"q: expected shape (N, {self.scene.dof}) for scene {self.scene.name!r}, got {np.shape(q)}"
            )
        return arr

    def _require_fitted(self) -> None:
        if not self._fitted:
            raise ModelError(f"{self.kind}: model is not fitted; call fit(dataset) or load_model(path, scene)")


def _jsonable(x: Any) -> Any:
    """``x`` with numpy scalars and arrays turned into plain Python (for the JSON header)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


# --------------------------------------------------------------------------- loading


def read_header(path: str | Path) -> dict[str, Any]:
    """The JSON header of a model file; ModelError if the file is not a readable dcplan model."""
    header, _ = _read(Path(path), tensors=False)
    return header


def _read(path: Path, tensors: bool) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    from safetensors import safe_open

    if not path.exists():
        raise ModelError(f"{path}: no such model file")
    if not path.is_file():
        raise ModelError(f"{path}: not a file")
    try:
        with safe_open(str(path), framework="numpy") as fh:
            meta = fh.metadata() or {}
            if tensors:
                arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118
            else:  # shapes only (what the header is checked against before anything is allocated)
                arrays = {k: _Shape(tuple(fh.get_slice(k).get_shape())) for k in fh.keys()}  # noqa: SIM118
    except ModelError:
        raise
    except Exception as exc:  # noqa: BLE001  (safetensors raises its own error types, and OSError)
        raise ModelError(
            f"{path}: not a readable model file (expected a dcplan safetensors model: {' '.join(str(exc).split())})"
        ) from None
    if HEADER_KEY not in meta:
        raise ModelError(f"{path}: not a dcplan model (safetensors file without a {HEADER_KEY!r} header)")
    try:
        header = parse_json(meta[HEADER_KEY])
    except FileFormatError as exc:
        raise ModelError(f"{path}: model header is {exc.detail}") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelError(f"{path}: not a dcplan model (header format is not {FORMAT!r})")
    if header.get("version") != VERSION:
        raise ModelError(f"{path}: model format version {header.get('version')!r:.40}, expected {VERSION}")
    _check_header(header, path)
    return header, arrays


@dataclasses.dataclass(frozen=True)
class _Shape:
    """A tensor's shape without its data (what :func:`require_tensors` reads)."""

    shape: tuple[int, ...]


#: Header fields and their JSON types; ``training`` may also be null or absent.
HEADER_FIELDS: dict[str, type] = {"kind": str, "hyperparameters": dict, "threshold": float, "features": dict,
                                  "scene": dict, "training": dict}


def _check_header(header: dict[str, Any], path: Path) -> None:
    """ModelError naming ``path`` and the field unless the header's fields have their types."""
    for key, typ in HEADER_FIELDS.items():
        if key not in header:
            if key == "training":
                continue
            raise ModelError(f"{path}: model header lacks field {key!r}")
        v = header[key]
        if key == "training" and v is None:
            continue
        if typ is float:
            ok = not isinstance(v, bool) and isinstance(v, (int, float)) and np.isfinite(v)
            want = "a finite number"
        else:
            ok, want = isinstance(v, typ), {str: "a string", dict: "an object"}[typ]
        if not ok:
            raise ModelError(f"{path}: model header field {key}: expected {want}, got {v!r:.60}")
    for key, sub, typ in (("scene", "name", str), ("scene", "fingerprint", str), ("features", "type", str),
                          ("features", "n_features", int)):
        v = header[key].get(sub)
        if isinstance(v, bool) or not isinstance(v, typ):
            want = "a string" if typ is str else "an integer"
            raise ModelError(f"{path}: model header field {key}.{sub}: expected {want}, got {v!r:.60}")


def load_model(path: str | Path, scene: Scene | str | Path) -> CollisionModel:
    """Load a model file for ``scene`` (a Scene, a short name or a scene file).

    Raises ModelError if the file is missing, truncated, not a dcplan model, of an unknown kind,
    or fitted on a scene with another fingerprint.
    """
    from . import deepcollide, fastron  # noqa: F401  (register the kinds)

    if not isinstance(scene, Scene):
        from ..scene import load_scene

        scene = load_scene(scene)
    path = Path(path)
    header, shapes = _read(path, tensors=False)
    kind = header["kind"]
    if kind not in MODEL_KINDS:
        raise ModelError(f"{path}: unknown model kind {kind!r}; known: {', '.join(sorted(MODEL_KINDS))}")
    fp = header["scene"]["fingerprint"]
    if fp != scene.fingerprint:
        raise ModelError(
            f"{path}: model was fitted on scene {header['scene'].get('name', '?')!r} (fingerprint {fp}), "
            f"expected scene {scene.name!r} (fingerprint {scene.fingerprint})"
        )
    feats = header["features"]
    if feats["type"] != FEATURES:
        raise ModelError(f"{path}: features {feats!r:.80}: expected type {FEATURES!r}")
    cls = MODEL_KINDS[kind]
    hp = header["hyperparameters"]
    try:
        model = cls(scene, threshold=header["threshold"], **hp)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise ModelError(f"{path}: {exc}") from None
        raise ModelError(f"{path}: bad header ({exc})") from None
    if feats.get("n_features") != model.n_features:
        raise ModelError(
            f"{path}: model has {feats.get('n_features')} features, scene {scene.name!r} gives {model.n_features}"
        )
    expected = model._expected_tensors()
    if expected is not None:  # shapes from the header, checked before the file's tensors are read
        require_tensors(shapes, expected, str(path))  # type: ignore[arg-type]
    _, tensors = _read(path, tensors=True)
    model._load_tensors(tensors, header, str(path))
    model.training_summary_ = dict(header.get("training") or {})
    from .calibration import from_json

    model.calibration_ = from_json(header.get("calibration"), str(path))
    model.path_ = str(path)
    model._fitted = True
    return model


def require_tensors(
    tensors: dict[str, NDArray[Any]], shapes: dict[str, tuple[int | None, ...]], path: str
) -> None:
    """Raise ModelError naming ``path`` unless each named tensor exists with the given shape
    (``None`` in a shape matches any length)."""
    for name, shape in shapes.items():
        if name not in tensors:
            raise ModelError(f"{path}: model tensor {name!r} is missing")
        got = tensors[name].shape
        if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
            raise ModelError(f"{path}: model tensor {name!r} has shape {got}, expected {shape}")


# --------------------------------------------------------------------------- building and training


def _register_kinds() -> None:
    from . import deepcollide, fastron  # noqa: F401


def model_class(kind: str) -> type[CollisionModel]:
    """The model class for ``kind`` ("deepcollide" or "fastron"); ModelError if unknown."""
    _register_kinds()
    if kind not in MODEL_KINDS:
        raise ModelError(f"model kind {kind!r} is unknown; valid: {', '.join(sorted(MODEL_KINDS))}")
    return MODEL_KINDS[kind]


def make_model(kind: str, scene: Scene, threshold: float = 0.0, **settings: Any) -> CollisionModel:
    """An unfitted model of ``kind`` with hyperparameters ``settings`` (strings are converted)."""
    return model_class(kind)(scene, threshold=threshold, **settings)


def train_model(
    kind: str,
    scene: Scene,
    dataset: Any,
    settings: dict[str, Any] | None = None,
    progress: bool = False,
    calibrate: bool = True,
    **fit_options: Any,
) -> CollisionModel:
    """Build a model of ``kind`` with ``settings`` and fit it on ``dataset``; the one place the
    CLI and the benchmarks share. ``fit_options`` go to ``fit`` (e.g. ``labeller=`` for Fastron).

    With ``calibrate`` the model's calibration (:mod:`dcplan.models.calibration`) is fitted on
    held-out rows: its own validation split (DeepCollide), else 5 % of ``dataset`` kept out of
    the fit (Fastron); not when that is under 20 rows (``calibrate(model, dataset)`` later)."""
    from .calibration import calibrate as fit_calibration
    from .calibration import held_out_rows

    model = make_model(kind, scene, **(settings or {}))
    if not calibrate:
        return model.fit(dataset, progress=progress, **fit_options)
    rows, hold_out = held_out_rows(model, len(dataset), seed=int(getattr(model.hp, "seed", 0)))
    if rows is None:  # too few samples to calibrate on: fit on all, calibrate later
        return model.fit(dataset, progress=progress, **fit_options)
    fit_on = dataset
    if hold_out:
        keep = np.ones(len(dataset), dtype=bool)
        keep[rows] = False
        fit_on = dataset.subset(np.flatnonzero(keep))
    model.fit(fit_on, progress=progress, **fit_options)
    what = "validation split" if not hold_out else "rows held out of the fit"
    fit_calibration(model, dataset.subset(rows), f"{len(rows)} {what} of {len(dataset)} {dataset.source} samples")
    return model
