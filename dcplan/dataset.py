"""Labelled collision datasets: sampling, storage (one ``.npz``, written atomically), splits.

A dataset file holds:
- ``q``: (N, dof) float64 configurations, radians;
- ``collides``: (N,) bool ground-truth labels, True = in collision;
- ``fingerprint``: the scene fingerprint (str) the labels belong to;
- ``scene``: the scene name (str); ``source``: how the samples were drawn (str, e.g. "uniform");
- ``seed``: the sampling seed (int, -1 when not applicable);
- ``clearance``: metres (float, 0 when absent): with a clearance, ``collides`` is True also where a
  checked pair is closer than it (a safety margin, ``dcplan data --clearance``), and
  ``collides_exact`` (N,) bool keeps the exact labels for evaluation.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import DatasetError
from .groundtruth import label
from .files import atomic_write_bytes
from .scene import Scene

REQUIRED = ("q", "collides", "fingerprint")
#: Largest array a dataset file may hold, bytes uncompressed: 10 million configurations at 42 DoF
#: (3.4 GB) is far beyond the paper's 30,000; a small compressed file claiming more is refused
#: before numpy allocates it.
MAX_ARRAY_BYTES = 4 * 1024**3


@dataclass
class Dataset:
    """Configurations (N, dof) radians with labels (N,) bool, bound to a scene by fingerprint."""

    q: NDArray[np.float64]
    collides: NDArray[np.bool_]
    fingerprint: str
    scene: str = ""
    source: str = "uniform"
    seed: int = -1
    clearance: float = 0.0  # metres: the labels' safety margin (0: exact labels)
    collides_exact: NDArray[np.bool_] | None = None  # (N,) exact labels when clearance > 0

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=np.float64)
        self.collides = np.asarray(self.collides, dtype=bool)
        if self.q.ndim != 2 or self.collides.shape != (len(self.q),):
            raise DatasetError(
                f"q must be (N, dof) and collides (N,); got {self.q.shape} and {self.collides.shape}"
            )
        if self.collides_exact is not None:
            self.collides_exact = np.asarray(self.collides_exact, dtype=bool)
            if self.collides_exact.shape != self.collides.shape:
                raise DatasetError(f"collides_exact must be ({len(self.q)},); got {self.collides_exact.shape}")

    @property
    def exact(self) -> NDArray[np.bool_]:
        """Exact labels (N,) bool: ``collides_exact`` with a clearance, else ``collides``."""
        return self.collides if self.collides_exact is None else self.collides_exact

    def __len__(self) -> int:
        return len(self.q)

    @property
    def dof(self) -> int:
        return self.q.shape[1]

    @property
    def occupancy(self) -> float:
        """Fraction of samples in collision (NaN when empty)."""
        return float(self.collides.mean()) if len(self) else float("nan")

    def digest(self) -> str:
        """A digest of the samples (fingerprint, configurations, labels): 16 hex digits."""
        import hashlib

        h = hashlib.sha256(self.fingerprint.encode())
        h.update(np.ascontiguousarray(self.q).tobytes())
        h.update(np.ascontiguousarray(self.collides).tobytes())
        return h.hexdigest()[:16]

    def subset(self, index: NDArray[np.intp] | slice) -> "Dataset":
        """A new dataset holding the rows ``index``."""
        exact = None if self.collides_exact is None else self.collides_exact[index]
        return Dataset(self.q[index], self.collides[index], self.fingerprint, self.scene, self.source, self.seed,
                       self.clearance, exact)

    def split(self, fraction: float, seed: int = 0) -> tuple["Dataset", "Dataset"]:
        """Shuffle with ``seed`` and split into (first ``fraction``, rest)."""
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction: expected a number in (0, 1), got {fraction}")
        perm = np.random.default_rng(seed).permutation(len(self))
        cut = int(round(fraction * len(self)))
        return self.subset(perm[:cut]), self.subset(perm[cut:])

    def check_scene(self, scene: Scene, path: str | Path = "<dataset>") -> None:
        """Raise DatasetError unless this dataset was labelled for ``scene`` and every row lies
        within its joint limits (a row outside them is a configuration the scene cannot have)."""
        if self.fingerprint != scene.fingerprint:
            raise DatasetError(
                f"{path}: labelled for scene fingerprint {self.fingerprint} ({self.scene or 'unnamed'}), "
                f"not for scene {scene.name!r} (fingerprint {scene.fingerprint})"
            )
        if self.dof != scene.dof:
            raise DatasetError(f"{path}: configurations have {self.dof} values, scene {scene.name!r} has {scene.dof} DoF")
        check_rows(self.q, path)
        tol = 1e-9
        bad = (self.q < scene.lower - tol) | (self.q > scene.upper + tol)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise DatasetError(
                f"{path}: row {i}: joint {j} = {self.q[i, j]:.6g} rad is outside the joint limits "
                f"[{scene.lower[j]:.6g}, {scene.upper[j]:.6g}] of scene {scene.name!r}"
            )

    def save(self, path: str | Path) -> None:
        """Write to ``path`` as one .npz, through a temporary file and a rename."""
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            q=self.q,
            collides=self.collides,
            fingerprint=np.array(self.fingerprint),
            scene=np.array(self.scene),
            source=np.array(self.source),
            seed=np.array(self.seed, dtype=np.int64),
            **({} if not self.clearance else {"clearance": np.array(float(self.clearance)),
                                              "collides_exact": self.exact}),
        )
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path, scene: Scene | None = None) -> "Dataset":
        """Read a dataset file; with ``scene``, also check that it belongs to that scene."""
        path = Path(path)
        if not path.exists():
            raise DatasetError(f"{path}: no such dataset file")
        _check_archive(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in REQUIRED if k not in z.files]
                if missing:
                    raise DatasetError(f"{path}: not a dcplan dataset (missing {', '.join(missing)})")
                q, collides = z["q"], z["collides"]
                meta = {k: z[k] for k in ("fingerprint", "scene", "source", "seed", "clearance", "collides_exact")
                        if k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
            if isinstance(exc, DatasetError):
                raise
            raise DatasetError(f"{path}: not a readable .npz dataset ({' '.join(str(exc).split())})") from None
        if q.ndim != 2 or not np.issubdtype(q.dtype, np.floating):
            raise DatasetError(f"{path}: field q must be a float (N, dof) array, got {q.dtype} {q.shape}")
        if collides.shape != (len(q),) or collides.dtype != bool:
            raise DatasetError(f"{path}: field collides must be a bool ({len(q)},) array, got {collides.dtype} {collides.shape}")
        if len(q) == 0:
            raise DatasetError(f"{path}: the dataset holds no configurations")
        check_rows(q, path)
        ds = cls(
            q,
            collides,
            _meta_text(meta, "fingerprint", "", path),
            _meta_text(meta, "scene", "", path),
            _meta_text(meta, "source", "uniform", path),
            _meta_seed(meta, path),
            *_meta_clearance(meta, len(q), path),
        )
        if scene is not None:
            ds.check_scene(scene, path)
        return ds


def check_rows(q: NDArray[np.floating], path: str | Path = "<dataset>") -> None:
    """DatasetError naming ``path`` and the first row of ``q`` (N, dof) holding NaN or inf."""
    finite = np.isfinite(q).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise DatasetError(f"{path}: row {i}: configuration holds NaN or infinite values")


def concatenate(datasets: list[Dataset]) -> Dataset:
    """Join datasets of one scene (same fingerprint) into one; sources are joined with '+'."""
    if not datasets:
        raise DatasetError("no datasets to join")
    fps = {d.fingerprint for d in datasets}
    if len(fps) != 1:
        raise DatasetError(f"datasets belong to different scenes (fingerprints {sorted(fps)})")
    clearances = {d.clearance for d in datasets}
    if len(clearances) != 1:
        raise DatasetError(f"datasets have labels with different clearances ({sorted(clearances)} m); join like with like")
    sources = "+".join(dict.fromkeys(d.source for d in datasets))
    return Dataset(
        np.concatenate([d.q for d in datasets]),
        np.concatenate([d.collides for d in datasets]),
        datasets[0].fingerprint,
        datasets[0].scene,
        sources,
        datasets[0].seed if len(datasets) == 1 else -1,
        datasets[0].clearance,
        None if not datasets[0].clearance else np.concatenate([d.exact for d in datasets]),
    )


def uniform_samples(scene: Scene, n: int, seed: int) -> NDArray[np.float64]:
    """``n`` configurations (n, dof) drawn uniformly within the joint limits with ``seed``."""
    if n < 0:
        raise ValueError(f"n: expected a count >= 0, got {n}")
    rng = np.random.default_rng(seed)
    return rng.uniform(scene.lower, scene.upper, size=(n, scene.dof))


def sample_uniform(scene: Scene, n: int, seed: int = 0, workers: int | None = None, progress: bool = False,
                   clearance: float = 0.0, around: NDArray[np.float64] | None = None,
                   radius: float | None = None) -> Dataset:
    """Draw ``n`` uniform configurations and label them with ground truth on ``workers`` processes.

    ``clearance`` (metres, >= 0): also label colliding where a checked pair is closer than it,
    keeping the exact labels (``collides_exact``). ``around`` (dof,): draw in the joint-space
    ball of ``radius`` radians (default 0.3) around it instead (source "around")."""
    clearance = check_clearance(scene, clearance)
    if around is not None:
        from .planning.endpoints import samples_around

        q, source = samples_around(scene, around, 0.3 if radius is None else radius, n, seed), "around"
    else:
        q, source = uniform_samples(scene, n, seed), "uniform"
    y = label(scene, q, workers=workers, progress=progress, clearance=clearance)
    if clearance > 0:
        return Dataset(q, y[1], scene.fingerprint, scene.name, source, seed, clearance, y[0])
    return Dataset(q, y, scene.fingerprint, scene.name, source, seed)


#: An iiwa 7's reach from its base, metres (link lengths 0.36 + 0.42 + 0.40 + 0.126, rounded up).
ARM_REACH = 1.35


def scene_extent(scene: Scene) -> float:
    """The largest distance between two points the scene's arms or obstacles can occupy, metres
    (bases and obstacle centres, widened by an arm's reach at both ends): no clearance exceeds it."""
    pts = np.array([a.base for a in scene.arms] + [o.position for o in scene.obstacles], dtype=np.float64)
    span = float(np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1)).max()) if len(pts) else 0.0
    return span + 2 * ARM_REACH


def check_clearance(scene: Scene, clearance: float, name: str = "--clearance") -> float:
    """``clearance`` metres, finite, in [0, the scene's extent]; DatasetError naming ``name`` otherwise."""
    try:
        v = float(clearance)
    except (TypeError, ValueError):
        v = float("nan")
    ext = scene_extent(scene)
    if not (np.isfinite(v) and 0.0 <= v <= ext):
        raise DatasetError(f"{name}: expected a distance in metres in [0, {ext:.2f}] (the extent of scene "
                           f"{scene.name!r}), got {clearance!r}")
    return v


def _check_archive(path: Path) -> None:
    """DatasetError unless ``path`` is a zip archive (.npz) whose arrays' headers are plain
    (no pickled objects) and declare no more bytes than they hold, up to :data:`MAX_ARRAY_BYTES`."""
    try:
        with open(path, "rb") as fh:
            magic = fh.read(6)
        if not magic:
            raise DatasetError(f"{path}: empty file; expected a .npz dataset (write datasets with dcplan data)")
        if magic == b"\x93NUMPY":
            raise DatasetError(f"{path}: not a readable .npz dataset (a single .npy array; write datasets with dcplan data)")
        if not magic.startswith(b"PK"):
            raise DatasetError(f"{path}: not a readable .npz dataset (not a zip archive; write datasets with dcplan data)")
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if info.filename.endswith(".npy"):
                    _check_member(zf, info, path)
    except (OSError, zipfile.BadZipFile, EOFError, ValueError, zlib.error) as exc:
        if isinstance(exc, DatasetError):
            raise
        raise DatasetError(f"{path}: not a readable .npz dataset ({' '.join(str(exc).split())})") from None


def _check_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> None:
    """DatasetError if the array ``info`` of a dataset archive is an object array or declares
    more bytes than the archive says it holds (or than :data:`MAX_ARRAY_BYTES`)."""
    name = info.filename[: -len(".npy")]
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = read(fh)  # the header only, no data (version 3.0 differs from 2.0 in encoding only)
    if dtype.hasobject:
        raise DatasetError(f"{path}: field {name} holds Python objects (pickled data), which dcplan never loads")
    nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if nbytes > min(info.file_size, MAX_ARRAY_BYTES):
        raise DatasetError(
            f"{path}: field {name} declares a {shape} {dtype} array ({nbytes:,} bytes) but the file holds "
            f"{info.file_size:,} bytes for it (limit {MAX_ARRAY_BYTES:,})"
        )


def _meta_text(meta: dict[str, np.ndarray], key: str, default: str, path: Path) -> str:
    """A string field of a dataset file (a 0-d str array); DatasetError naming it otherwise."""
    if key not in meta:
        return default
    v = meta[key]
    if v.shape != () or v.dtype.kind != "U":
        raise DatasetError(f"{path}: field {key} must be a string, got a {v.dtype} array of shape {v.shape}")
    return str(v)


def _meta_clearance(meta: dict[str, np.ndarray], n: int, path: Path) -> tuple[float, NDArray[np.bool_] | None]:
    """The ``clearance`` (metres, a 0-d float >= 0) and ``collides_exact`` ((n,) bool) fields."""
    if "clearance" not in meta:
        return 0.0, None
    v = meta["clearance"]
    if v.shape != () or v.dtype.kind != "f" or not (np.isfinite(v) and v >= 0):
        raise DatasetError(f"{path}: field clearance must be a distance in metres >= 0, got {v!r:.60}")
    exact = meta.get("collides_exact")
    if float(v) > 0 and (exact is None or exact.shape != (n,) or exact.dtype != bool):
        raise DatasetError(f"{path}: field collides_exact must be a bool ({n},) array when clearance > 0")
    return float(v), exact if float(v) > 0 else None


def _meta_seed(meta: dict[str, np.ndarray], path: Path) -> int:
    """The ``seed`` field of a dataset file (a 0-d integer array), -1 when absent."""
    if "seed" not in meta:
        return -1
    v = meta["seed"]
    if v.shape != () or v.dtype.kind not in "iu":
        raise DatasetError(f"{path}: field seed must be an integer, got a {v.dtype} array of shape {v.shape}")
    return int(v)
