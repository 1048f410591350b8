"""DeepCollide inference for one state and small batches: compiled FK and a tabulated first layer.

The folded network's first GEMM maps the encoding (2 L D values) to 2 W pre-activations. The
encoding of feature d is sin(k sigma x_d), cos(k sigma x_d) for k = 1..L, so the GEMM is a sum over
features of one-variable functions f_d(x_d) (2W,), each a trigonometric polynomial of degree L.
Every f_d is tabulated on a grid of ``step`` metres over the range feature d can reach (base
position +- the summed link offsets), stored as int16 with one scale per feature, and read by
linear interpolation: 2 table rows per feature instead of 2 L GEMM rows. The interpolation error
is at most step^2 / 8 * max|f_d''|, the rounding error half a scale step per feature; measured on
paper/pareto-0 (L 12, W 256, 5 mm grid): scores within 2.7e-3 of the exact network's (standard
deviation 0.93), no decision changed among 3,000 uniform states (``tests/test_tabulated.py`` checks
the bound on the demo scene). A cubic Hermite table (value and slope, 2 cm grid) was 10x more
accurate but reads 4 rows per feature and measured 10-20 % slower per state. The rest of the
network (four W x W layers and the output) is exact.

One numba kernel runs FK (revolute-about-z chains, as the Kuka iiwa's), the table lookup and the
MLP for each configuration, single-threaded, without Python overhead per layer. Large batches stay
on the exact torch GEMM path (:mod:`dcplan.models.deepcollide`).
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..compiled_fk import com_features as _features

STEP = 0.005  # table grid step, metres
#: Batches whose W x W layers need at least this many multiply-adds (N x W^2) run those layers as
#: torch GEMMs after the compiled lookup; smaller ones stay in the compiled matrix-vector loops.
#: Measured on pareto-0 edges (one thread): equal cost near N = 8 for W 256 and N = 35 for W 96.
GEMM_WORK = 400_000


@njit(cache=True, fastmath=True, nogil=True)
def _first_layer(x, lo, inv_step, table, scale, c_enc, z):  # type: ignore[no-untyped-def]
    """Pre-activations z (2W,) float32 of features x (F,): linear interpolation in the int16 table."""
    g_max = table.shape[1] - 2
    z[:] = c_enc
    for d in range(x.shape[0]):
        u = (x[d] - lo[d]) * inv_step
        i = min(max(int(np.floor(u)), 0), g_max)
        v = min(max(u - i, 0.0), 1.0)
        a0 = np.float32(scale[d] * (1.0 - v))
        a1 = np.float32(scale[d] * v)
        r0 = table[d, i]
        r1 = table[d, i + 1]
        for o in range(z.shape[0]):
            z[o] += a0 * np.float32(r0[o]) + a1 * np.float32(r1[o])


@njit(cache=True, fastmath=True, nogil=True)
def _affine_relu(x, w, c, out):  # type: ignore[no-untyped-def]
    """out = relu(out_init + x @ w) with out_init = c; x (n,), w (n, m) float32; zero inputs skipped."""
    out[:] = c
    _add_matvec_relu(x, w, out)


@njit(cache=True, fastmath=True, nogil=True)
def _add_matvec_relu(x, w, out):  # type: ignore[no-untyped-def]
    """out = relu(out + x @ w), in place."""
    for j in range(x.shape[0]):
        a = x[j]
        if a != 0.0:
            for o in range(out.shape[0]):
                out[o] += a * w[j, o]
    for o in range(out.shape[0]):
        out[o] = max(out[o], np.float32(0.0))


@njit(cache=True, fastmath=True, nogil=True)
def _rest(z, w2, c2, w3, c3, w4h, c4, w5, c5, w6, c6, h1, h2):  # type: ignore[no-untyped-def]
    """Score from the pre-activations z (2W,) (overwritten): block 1, then block 2 on [z's second half | h]."""
    w = w2.shape[0]
    h = z[:w]
    for o in range(w):
        h[o] = max(h[o], np.float32(0.0))
    _affine_relu(h, w2, c2, h1)
    _affine_relu(h1, w3, c3, h2)
    g = z[w:]
    for o in range(w):
        g[o] += c4[o]
    _add_matvec_relu(h2, w4h, g)
    _affine_relu(g, w5, c5, h1)
    acc = 0.0
    for o in range(w):
        acc += h1[o] * w6[o]
    return acc + c6


@njit(cache=True, fastmath=True, nogil=True)
def _unpack(dims, consts, weights):  # type: ignore[no-untyped-def]
    """Views of the packed constants (see :meth:`TabulatedNetwork._pack`)."""
    n_arms, n_joints, joints, n_feat, w = dims[0], dims[1], dims[2], dims[3], dims[4]
    base = consts[: n_arms * 16].reshape(n_arms, 4, 4)
    o = n_arms * 16
    origin = consts[o : o + n_joints * 16].reshape(n_joints, 4, 4)
    o += n_joints * 16
    com = consts[o : o + n_joints * 3].reshape(n_joints, 3)
    o += n_joints * 3
    movable = consts[o : o + n_joints]
    o += n_joints
    lo = consts[o : o + n_feat]
    o += n_feat
    scale = consts[o : o + n_feat]
    inv_step = consts[o + n_feat]
    ww = w * w
    c_enc = weights[: 2 * w]
    k = 2 * w
    w2, c2 = weights[k : k + ww].reshape(w, w), weights[k + ww : k + ww + w]
    k += ww + w
    w3, c3 = weights[k : k + ww].reshape(w, w), weights[k + ww : k + ww + w]
    k += ww + w
    w4h, c4 = weights[k : k + ww].reshape(w, w), weights[k + ww : k + ww + w]
    k += ww + w
    w5, c5 = weights[k : k + ww].reshape(w, w), weights[k + ww : k + ww + w]
    k += ww + w
    w6, c6 = weights[k : k + w], weights[k + w]
    fk = (joints, base, origin, movable, com)
    return fk, (lo, inv_step, scale, c_enc), (w2, c2, w3, c3, w4h, c4, w5, c5, w6, c6)


@njit(cache=True, fastmath=True, nogil=True)
def _scores(q, dims, consts, table, weights, out):  # type: ignore[no-untyped-def]
    """Scores out (N,) of configurations q (N, dof): FK, table lookup and the MLP, all compiled.

    The constants come packed in three arrays (dispatch cost grows with the argument count).
    """
    fk, (lo, inv_step, scale, c_enc), (w2, c2, w3, c3, w4h, c4, w5, c5, w6, c6) = _unpack(dims, consts, weights)
    w = w2.shape[0]
    x = np.empty(lo.shape[0])
    z = np.empty(2 * w, dtype=np.float32)
    h1 = np.empty(w, dtype=np.float32)
    h2 = np.empty(w, dtype=np.float32)
    for s in range(q.shape[0]):
        _features(q[s], *fk, x)
        _first_layer(x, lo, inv_step, table, scale, c_enc, z)
        out[s] = _rest(z, w2, c2, w3, c3, w4h, c4, w5, c5, w6, c6, h1, h2)


@njit(cache=True, fastmath=True, nogil=True)
def _first_layers(q, dims, consts, table, weights, out):  # type: ignore[no-untyped-def]
    """The first layer's pre-activations out (N, 2W) float32 of configurations q (N, dof)."""
    fk, (lo, inv_step, scale, c_enc), _ = _unpack(dims, consts, weights)
    x = np.empty(lo.shape[0])
    for s in range(q.shape[0]):
        _features(q[s], *fk, x)
        _first_layer(x, lo, inv_step, table, scale, c_enc, out[s])


def feature_ranges(kinematics: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lower and upper bounds (F,) metres every FK feature can take, over all configurations.

    A link's centre of mass lies within the summed joint-origin offsets up to it, plus its
    centre-of-mass offset, of its arm's base position.
    """
    reach = np.cumsum([np.linalg.norm(t) for t in kinematics._origin_t]) + np.linalg.norm(kinematics._com, axis=1)
    base = kinematics._base_t  # (A, 3)
    centre = np.repeat(base[:, None, :], len(reach), axis=1)  # (A, J, 3)
    r = np.broadcast_to(reach[None, :, None], centre.shape)
    return (centre - r).reshape(-1), (centre + r).reshape(-1)


def quantize(table: NDArray[np.float64]) -> tuple[NDArray[np.int16], NDArray[np.float64]]:
    """int16 table (F, G, M) and scales (F,) with ``table_int * scale ~= table`` (+-scale/2)."""
    peak = np.abs(table).max(axis=(1, 2))  # (F,)
    scale = np.where(peak > 0, peak / 32767.0, 1.0)
    q = np.rint(table / scale[:, None, None])
    return np.ascontiguousarray(q.astype(np.int16)), np.ascontiguousarray(scale)


class TabulatedNetwork:
    """One-state and small-batch scores of a folded DeepCollide network (see the module docstring).

    Args:
        folded: the folded network (:class:`dcplan.models.deepcollide._Folded`).
        kinematics: the model's :class:`dcplan.kinematics.Kinematics` (lean chain required:
            every movable joint revolute about its z axis; check :meth:`supports` first).
        step: table grid step, metres.
        gemm_context: a context-manager factory entered around the torch GEMMs of large batches
            (DeepCollide passes the one that sets its inference thread count).
    """

    def __init__(self, folded: Any, kinematics: Any, step: float = STEP, gemm_context: Any = None) -> None:
        if not self.supports(kinematics):
            raise ValueError("TabulatedNetwork: the chain has prismatic or non-z revolute joints")
        self.step = float(step)
        lo, hi = feature_ranges(kinematics)
        lo = lo - self.step
        n_grid = int(np.ceil((hi - lo).max() / self.step)) + 2
        self.lo = np.ascontiguousarray(lo)
        # (F, G, 2W) int16 and one scale per feature (F,): table x scale = f_d on the grid.
        self.table, self.scale = self._build(folded, lo, n_grid)
        self.width = int(folded.width)
        self._folded = folded
        self._gemm_context = gemm_context if gemm_context is not None else contextlib.nullcontext
        self._dims, self._consts, self._weights = self._pack(folded, kinematics)

    def _pack(self, folded: Any, kinematics: Any) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float32]]:
        """The kernel's constants in three flat arrays.

        dims: arms, joints per chain (fixed included), movable joints per arm, features, W;
        consts (float64): base frames (A, 4, 4), joint origins (J, 4, 4), centre-of-mass offsets
        (J, 3), movable flags (J,), feature lower bounds (F,), table scales (F,), 1 / step;
        weights (float32): c_enc (2W), then (matrix W x W, bias W) for w2, w3, w4h, w5, then w6 (W), c6.
        """
        kin = kinematics
        dims = np.array([kin.n_arms, len(kin._kind), kin.joints_per_arm, kin.n_features, self.width], dtype=np.int64)
        consts = np.concatenate([np.ravel(kin._base_h), np.ravel(kin._origin_h), np.ravel(kin._com), kin._movable,
                                 self.lo, np.ravel(self.scale), [1.0 / self.step]])
        parts = [folded.c_enc]
        for w, c in ((folded.w2, folded.c2), (folded.w3, folded.c3), (folded.w4h, folded.c4), (folded.w5, folded.c5)):
            parts += [w.reshape(-1), c]
        parts += [folded.w6, np.array([folded.c6])]
        weights = np.concatenate([np.asarray(p, dtype=np.float32).ravel() for p in parts])
        return dims, np.ascontiguousarray(consts), np.ascontiguousarray(weights)

    @staticmethod
    def supports(kinematics: Any) -> bool:
        """Whether the kernel's FK handles this chain (revolute-about-z and fixed joints only)."""
        return bool(kinematics._lean)

    @property
    def nbytes(self) -> int:
        """Memory held by the table, bytes."""
        return int(self.table.nbytes + self.scale.nbytes)

    def _build(self, folded: Any, lo: NDArray[np.float64], n_grid: int) -> tuple[NDArray[np.int16], NDArray[np.float64]]:
        """Each feature's first-layer contribution f_d on the grid, quantized: (F, G, 2W) and scales (F,)."""
        n_feat, n_freq = folded.n_features, folded.L
        freq = folded.freq.numpy().astype(np.float64)  # (L,)
        w_enc = folded.w_enc.numpy().astype(np.float64)  # (2 L F, 2W): sin rows (k, d), then cos rows
        half = n_freq * n_feat
        w_sin = w_enc[:half].reshape(n_freq, n_feat, -1)
        w_cos = w_enc[half:].reshape(n_freq, n_feat, -1)
        grid = lo[:, None] + self.step * np.arange(n_grid)[None, :]  # (F, G)
        table = np.empty((n_feat, n_grid, w_enc.shape[1]), dtype=np.int16)
        scale = np.empty(n_feat)
        for d in range(n_feat):  # one feature at a time: no (F, G, 2W) float64 temporary
            a = grid[d][:, None] * freq[None, :]  # (G, L)
            f = np.sin(a) @ w_sin[:, d] + np.cos(a) @ w_cos[:, d]
            q, sc = quantize(f[None])
            table[d], scale[d] = q[0], sc[0]
        return table, scale

    def score(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Scores (N,) float64 of configurations (N, dof) float64 radians.

        Batches with at least ``GEMM_WORK`` multiply-adds in the W x W layers run those layers as
        torch GEMMs (inside ``gemm_context``) after the compiled lookup; smaller ones run entirely
        in the compiled kernel.
        """
        q = np.ascontiguousarray(q, dtype=np.float64)
        if len(q) * self.width**2 >= GEMM_WORK:
            import torch

            z = np.empty((len(q), 2 * self.width), dtype=np.float32)
            _first_layers(q, self._dims, self._consts, self.table, self._weights, z)
            with self._gemm_context(), torch.inference_mode():
                return self._folded.rest(torch.from_numpy(z)).numpy().astype(np.float64)
        out = np.empty(len(q))
        _scores(q, self._dims, self._consts, self.table, self._weights, out)
        return out

    def score_one(self, q: NDArray[np.float64]) -> float:
        """Score of one configuration (dof,) radians, in the compiled kernel."""
        row = np.ascontiguousarray(q, dtype=np.float64).reshape(1, -1)  # a view when q already is one
        out = np.empty(1)  # per call: the kernel releases the GIL, so threads may share the model
        _scores(row, self._dims, self._consts, self.table, self._weights, out)
        return float(out[0])
