"""DeepCollide: the paper's network on FK features (facts section 5), trained on CPU.

Network, for FK features x (N, D) metres:

- encoding: sin(k sigma x), cos(k sigma x) for k = 1..L (linear multiples, raw x not included)
  -> E = 2 L D values;
- block 1: Linear(E, W), BN, ReLU, then twice Linear(W, W), BN, ReLU;
- skip: concatenate the encoding with block 1's output;
- block 2: Linear(E + W, W), BN, ReLU; Linear(W, W), BN, ReLU; Linear(W, 1); BatchNorm1d(1).

Targets +1 (collision) / -1 (free), L1 loss with the collision term weighted by ``beta``; Adam
with a cosine learning rate from ``lr`` at the first step to ``lr_min`` at the last step of epoch
``epochs`` (:func:`cosine_lr`); 95 / 5 fit / validation split; the epoch with the lowest
validation loss is kept; with ``patience`` > 0 training stops after that many epochs without
improvement (default 0: the whole schedule, measured better, see :data:`NAMED_SETTINGS`).
W (``width``) is 256 in the paper.

Inference folds every BatchNorm into the Linear before it (float32), so the batched path is five
GEMMs plus the encoding (no autograd: the folded tensors never require grad). Single states and
batches of up to ``TABULATED_MAX`` configurations (what a planner asks) run one compiled kernel
with the first layer tabulated per feature (:mod:`dcplan.models.tabulated`; scores within ~3e-3
of the exact network's); set ``exact_inference = True`` on a model to use the GEMM path always.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from ..errors import ModelError
from .base import CollisionModel, check_bounds, require_tensors

CHUNK = 8192  # configurations per inference chunk (bounds memory)
#: A fast DeepCollide setting for planning (the rest as the paper's): measured on paper/pareto-0
#: (30k uniform samples, 5k test; benchmarks/checker_cost.py) 83.6 % accuracy vs 85.0 % for the
#: paper's L 12 / W 256, with single-state checks ~3x and batched ones ~4x cheaper. L costs nothing
#: at inference (the tabulated first layer reads 2 rows per feature whatever L is); W does.
FAST_SETTING = {"L": 8, "width": 64}

#: The recommended setting: the paper's network trained on 10x the paper's uniform samples
#: (:data:`PLUS_TRAIN`) for 12 epochs (the same cosine schedule over 12 epochs: ~6,700 steps) with
#: the logistic loss. With the paper's L1 loss it measured, on paper/pareto-0..2 (seed 0, 5,000 test
#: samples each; benchmarks/paper_pareto.py), 92.1 % mean accuracy, TPR 93.9 %, against the paper
#: recipe's 87.3 % on 30k; on pareto-0, 100k samples x 20 epochs gave 88.5 %. The logistic loss
#: (scores that carry uncertainty, issue 12) is also more accurate: on paper/dof-5arms-0 (35 DoF,
#: 91.3 % occupied) 94.38 % against L1's 93.70 % (20 L1 epochs: 94.20 %), TNR 65.4 % against 53.8 %.
#: Labelling 300k takes ~30-80 s on 2 cores; training is ~3.4M sample-epochs, ~2 min at the
#: ~33 us per sample-epoch the paper network costs on 2 idle cores (far longer on a busy machine).
PLUS_SETTING: dict[str, Any] = {"epochs": 12, "loss": "logistic"}
PLUS_TRAIN = 300_000

#: The fast network (:data:`FAST_SETTING`) with the recommended setting's data, epochs and loss, at
#: the fast setting's single-state cost: measured on paper/pareto-0..2 (seed 0, 5,000 test samples)
#: 92.87 % mean accuracy (90.64 / 93.94 / 94.02) with the logistic loss against 90.45 % (87.78 /
#: 92.02 / 91.54) with L1; on paper/dof-2arms-0..2 (14 DoF) 95.33 % against 93.31 %. On pareto-0 the
#: fast setting gave 83.5 % on 30k and 86.2 % on 100k x 20 (L1).
FAST_PLUS_SETTING: dict[str, Any] = {**FAST_SETTING, "epochs": 12, "loss": "logistic"}

#: Named DeepCollide settings, selectable by name in ``dcplan train --model``, ``dcplan demo
#: --checker`` and ``dcplan plan --checker``: name -> (settings over the defaults, the number of
#: uniform training samples the setting is meant for). "deepcollide" is the paper's recipe (facts
#: section 5): at most 50 epochs, Adam, cosine 1e-3 -> 1e-7 at the last step of epoch 50, 95 / 5
#: split, best validation epoch kept, no early stopping (``patience`` 0; patience 20 is an option).
NAMED_SETTINGS: dict[str, tuple[dict[str, Any], int]] = {
    "deepcollide": ({}, 30_000),
    "deepcollide-fast": (FAST_SETTING, 30_000),
    "deepcollide-plus": (PLUS_SETTING, PLUS_TRAIN),
    "deepcollide-fast-plus": (FAST_PLUS_SETTING, PLUS_TRAIN),
}


def named_setting(name: str) -> dict[str, Any]:
    """The settings (over the defaults) of a name in :data:`NAMED_SETTINGS`; ModelError otherwise."""
    if name not in NAMED_SETTINGS:
        raise ModelError(f"deepcollide setting {name!r} is unknown; valid: {', '.join(NAMED_SETTINGS)}")
    return dict(NAMED_SETTINGS[name][0])

#: Batches up to this size (and single states) run the tabulated kernel
#: (:mod:`dcplan.models.tabulated`); larger ones the exact GEMM path. Measured on pareto-0 (one
#: thread, per state): W 256 tabulated 16 us on 35-state edges vs exact 26 us, equal near 200
#: random states, exact 10.3 vs 12.6 at 4096; W 96 tabulated faster at every size.
TABULATED_MAX = 128


@dataclass
class DeepCollideHyperparameters:
    """DeepCollide settings; defaults are the paper's recommended setting (L=12, beta=1, sigma=1)."""

    L: int = 12  # encoding frequencies k = 1..L
    sigma: float = 1.0  # frequency step, 1/m
    beta: float = 1.0  # weight of the collision samples' loss term
    width: int = 256  # hidden layer width (paper: 256)
    epochs: int = 50  # maximum number of epochs (cosine period)
    batch_size: int = 512
    lr: float = 1e-3
    lr_min: float = 1e-7
    weight_decay: float = 0.0
    validation_fraction: float = 0.05
    patience: int = 0  # epochs without a better validation loss before stopping (0: never, the whole schedule)
    threads: int = 0  # torch threads (0: all cores; -1: auto_threads, faster on a busy machine)
    seed: int = 0
    #: "l1": the paper's L1 on +-1 targets (scores saturate at +-1); "logistic": the logistic loss
    #: on the same targets (scores are logits, so a score carries the model's uncertainty and the
    #: calibration's threshold can trade free space for safety: dcplan.models.calibration).
    loss: str = "l1"

    def validate(self, owner: str) -> None:
        checks = [
            ("L", self.L >= 1, "an integer >= 1"),
            ("sigma", self.sigma > 0, "a number > 0"),
            ("beta", self.beta > 0, "a number > 0"),
            ("width", self.width >= 1, "an integer >= 1"),
            ("epochs", self.epochs >= 1, "an integer >= 1"),
            ("batch_size", self.batch_size >= 2, "an integer >= 2"),
            ("lr", self.lr > 0, "a number > 0"),
            ("lr_min", 0 <= self.lr_min <= self.lr, "a number in [0, lr]"),
            ("weight_decay", self.weight_decay >= 0, "a number >= 0"),
            ("validation_fraction", 0 < self.validation_fraction < 1, "a number in (0, 1)"),
            ("patience", self.patience >= 0, "an integer >= 0"),
            ("threads", self.threads >= -1, "an integer >= -1"),
            ("loss", self.loss in LOSSES, f"one of {', '.join(LOSSES)}"),
        ]
        for name, ok, expected in checks:
            if not ok:
                raise ModelError(f"{owner} hyperparameter {name}: expected {expected}, got {getattr(self, name)!r}")
        check_bounds(owner, self, DEEPCOLLIDE_BOUNDS)


#: Training losses (the ``loss`` setting).
LOSSES = ("l1", "logistic")

#: Upper bounds of the settings, checked before anything is allocated. Far above any useful value
#: (paper: L 12, width 256, 50 epochs, lr 1e-3, sigma 1 /m for features of a few metres), low
#: enough that a typo (``width=1e9``, ``threads=1e12``) is refused instead of exhausting memory,
#: overflowing torch or training a network whose encoding only aliases (sigma L x >> 1e4 rad).
DEEPCOLLIDE_BOUNDS: dict[str, tuple[float, float]] = {
    "L": (1, 64), "sigma": (0, 1e3), "beta": (0, 1e6), "width": (1, 4096), "epochs": (1, 100_000),
    "batch_size": (2, 1 << 20), "lr": (0, 1.0), "weight_decay": (0, 1.0), "patience": (0, 100_000),
    "threads": (-1, 1024), "seed": (0, 2**32 - 1),
}


def cosine_lr(step: int, total: int, lr: float, lr_min: float) -> float:
    """Learning rate of optimizer step ``step`` (0-based) of ``total``: a half cosine from ``lr``
    at step 0 to ``lr_min`` at step ``total - 1`` (the last step of the last epoch)."""
    if total <= 1:
        return lr
    return lr_min + 0.5 * (lr - lr_min) * (1.0 + math.cos(math.pi * min(step, total - 1) / (total - 1)))


def auto_threads() -> int:
    """All cores, less those other processes keep busy (1-minute load average), at least 1.

    On a shared machine torch's threads wait on each other at every barrier while another
    process holds a core; one thread is then several times faster than two (measured here:
    2 epochs on 8,000 samples, 4-8 s on one thread vs 18-34 s on two at load average 8).
    """
    from ..groundtruth import default_workers

    cores = default_workers()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - not on Linux
        return cores
    return max(1, min(cores, int(round(cores - max(0.0, load - 1.0)))))


class DeepCollideNet(nn.Module):
    """The trainable network (features (N, D) float32 -> scores (N,))."""

    def __init__(self, n_features: int, L: int, sigma: float, width: int) -> None:
        super().__init__()
        self.register_buffer("freq", sigma * torch.arange(1, L + 1, dtype=torch.float32))
        e = 2 * L * n_features
        self.n_encoding = e

        def layer(n_in: int, n_out: int) -> list[nn.Module]:
            return [nn.Linear(n_in, n_out), nn.BatchNorm1d(n_out), nn.ReLU()]

        self.block1 = nn.Sequential(*layer(e, width), *layer(width, width), *layer(width, width))
        self.block2 = nn.Sequential(
            *layer(e + width, width), *layer(width, width), nn.Linear(width, 1), nn.BatchNorm1d(1)
        )

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Encoding (N, 2 L D): [sin(k sigma x) for k, d] then [cos(...)]."""
        a = (x[:, None, :] * self.freq[None, :, None]).reshape(len(x), -1)
        return torch.cat([torch.sin(a), torch.cos(a)], dim=1)

    def forward_encoded(self, enc: torch.Tensor) -> torch.Tensor:
        h = self.block1(enc)
        return self.block2(torch.cat([enc, h], dim=1))[:, 0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_encoded(self.encode(x))


def _fold(linear: nn.Linear, bn: nn.BatchNorm1d) -> tuple[torch.Tensor, torch.Tensor]:
    """(W^T (in, out), b (out,)) of ``bn(linear(x))`` in eval mode, float32, no grad."""
    with torch.no_grad():
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        w = (linear.weight * scale[:, None]).t().contiguous()
        b = (linear.bias - bn.running_mean) * scale + bn.bias
    return w.detach().float().contiguous(), b.detach().float().contiguous()


class _Folded:
    """Inference-time network: BatchNorm folded into the Linear layers, float32 plain tensors.

    The first Linear of block 1 and the encoding part of block 2's first Linear share one GEMM.
    """

    def __init__(self, net: DeepCollideNet) -> None:
        b1, b2 = net.block1, net.block2
        e = net.n_encoding
        w1, c1 = _fold(b1[0], b1[1])
        w2, c2 = _fold(b1[3], b1[4])
        w3, c3 = _fold(b1[6], b1[7])
        w4, c4 = _fold(b2[0], b2[1])
        w5, c5 = _fold(b2[3], b2[4])
        w6, c6 = _fold(b2[6], b2[7])
        width = w1.shape[1]
        self.width = width
        self.freq = net.freq.detach().clone()
        self.L = len(self.freq)
        # enc @ [w1 | w4_enc] in one GEMM.
        self.w_enc = torch.cat([w1, w4[:e]], dim=1).contiguous()  # (E, 2W)
        self.c_enc = torch.cat([c1, torch.zeros_like(c4)]).contiguous()
        self.w2, self.c2, self.w3, self.c3 = w2, c2, w3, c3
        self.w4h, self.c4 = w4[e:].contiguous(), c4  # (W, W)
        self.w5, self.c5 = w5, c5
        self.w6, self.c6 = w6[:, 0].contiguous(), float(c6[0])  # (W,)
        self.n_features = e // (2 * self.L)
        self._one: dict[str, torch.Tensor] | None = None

    def encode_into(self, x: torch.Tensor, out: torch.Tensor) -> None:
        """Write the encoding of x (n, D) into out (n, 2 L D)."""
        n = len(x)
        half = self.L * self.n_features
        a = out[:, half:].view(n, self.L, self.n_features)
        torch.mul(x[:, None, :], self.freq[None, :, None], out=a)
        torch.sin(a, out=out[:, :half].view(n, self.L, self.n_features))
        torch.cos_(a)

    def run(self, x: torch.Tensor) -> torch.Tensor:
        """Scores (n,) for features x (n, D) float32."""
        n = len(x)
        enc = torch.empty((n, 2 * self.L * self.n_features), dtype=torch.float32)
        self.encode_into(x, enc)
        z = torch.addmm(self.c_enc, enc, self.w_enc)  # (n, 2W)
        del enc
        return self.rest(z)

    def rest(self, z: torch.Tensor) -> torch.Tensor:
        """Scores (n,) from the first layer's pre-activations z (n, 2W) float32 (z is overwritten)."""
        w = self.width
        h = torch.relu_(z[:, :w])
        h = torch.relu_(torch.addmm(self.c2, h, self.w2))
        h = torch.relu_(torch.addmm(self.c3, h, self.w3))
        g = z[:, w:]
        g.add_(self.c4).addmm_(h, self.w4h).relu_()
        g = torch.relu_(torch.addmm(self.c5, g, self.w5))
        return torch.mv(g, self.w6).add_(self.c6)

    def run_one(self, x: NDArray[np.float64]) -> float:
        """Score of one feature vector (D,) float64, through preallocated buffers, on one thread."""
        b = self._one
        if b is None:
            w, e = self.width, 2 * self.L * self.n_features
            b = self._one = {
                "x": torch.empty((1, self.n_features)),
                "enc": torch.empty((1, e)),
                "z": torch.empty((1, 2 * w)),
                "h1": torch.empty((1, w)),
                "h2": torch.empty((1, w)),
                "o": torch.empty((1,)),
            }
        threads = torch.get_num_threads()
        if threads != 1:  # one row: threads only wait on each other (and stall on a busy machine)
            torch.set_num_threads(1)
        try:
            return self._run_one(b, x)
        finally:
            if threads != 1:
                torch.set_num_threads(threads)

    def _run_one(self, b: dict[str, torch.Tensor], x: NDArray[np.float64]) -> float:
        xb = b["x"]
        xb.numpy()[0] = x
        enc, z, h1, h2 = b["enc"], b["z"], b["h1"], b["h2"]
        self.encode_into(xb, enc)
        torch.addmm(self.c_enc, enc, self.w_enc, out=z)
        w = self.width
        h = z[:, :w].relu_()
        torch.addmm(self.c2, h, self.w2, out=h1).relu_()
        torch.addmm(self.c3, h1, self.w3, out=h2).relu_()
        g = z[:, w:]
        g.add_(self.c4).addmm_(h2, self.w4h).relu_()
        torch.addmm(self.c5, g, self.w5, out=h1).relu_()
        torch.mv(h1, self.w6, out=b["o"])
        return float(b["o"][0]) + self.c6


class DeepCollide(CollisionModel):
    """The DeepCollide network on FK features (see the module docstring).

    Hyperparameters: :class:`DeepCollideHyperparameters`. ``fit(dataset, progress=False)``.
    """

    kind = "deepcollide"
    #: 2: the learning rate reaches ``lr_min`` at the last step (was one step after it), patience 0.
    code_version = 2
    Hyperparameters = DeepCollideHyperparameters

    def __init__(self, scene: Any, threshold: float = 0.0, **hyperparameters: Any) -> None:
        super().__init__(scene, threshold=threshold, **hyperparameters)
        self.net_: DeepCollideNet | None = None
        self._folded: _Folded | None = None
        self._tab: Any = None  # TabulatedNetwork of _folded, built on first small-batch use
        self.exact_inference = False
        self._auto, self._threads_at = 1, -math.inf
        self._one_shape = (scene.dof,)

    def _new_net(self) -> DeepCollideNet:
        hp = self.hp
        return DeepCollideNet(self.n_features, hp.L, hp.sigma, hp.width)

    def validation_index(self, n: int) -> NDArray[np.intp]:
        """Rows of an ``n``-sample training set that training holds out for validation (the
        split ``_train`` draws from ``seed``); the calibration's data (:mod:`.calibration`)."""
        perm = np.random.default_rng(self.hp.seed).permutation(n)
        return perm[: max(1, int(round(self.hp.validation_fraction * n)))]

    # ----------------------------------------------------------------- training

    def _fit(self, x: NDArray[np.float64], y: NDArray[np.bool_], dataset: Any, progress: bool = False,
             on_epoch: Callable[[int, DeepCollideNet], None] | None = None) -> dict[str, Any]:
        """``on_epoch(epoch, net)``, if given, is called after each epoch's validation with the
        network in eval mode (epoch counts from 1), e.g. to follow held-out accuracy."""
        threads_before = torch.get_num_threads()
        torch.set_num_threads(self._threads())
        try:
            return self._train(x, y, progress, on_epoch)
        finally:
            torch.set_num_threads(threads_before)

    def _train(self, x: NDArray[np.float64], y: NDArray[np.bool_], progress: bool,
               on_epoch: Callable[[int, DeepCollideNet], None] | None = None) -> dict[str, Any]:
        hp = self.hp
        t0 = time.perf_counter()
        torch.manual_seed(hp.seed)
        gen = torch.Generator().manual_seed(hp.seed)
        perm = np.random.default_rng(hp.seed).permutation(len(x))
        n_val = max(1, int(round(hp.validation_fraction * len(x))))
        if len(x) - n_val < 2:
            raise ModelError(f"deepcollide: need at least {n_val + 2} samples for a validation split, got {len(x)}")
        val_idx, fit_idx = perm[:n_val], perm[n_val:]
        net = self._new_net()
        xt = torch.from_numpy(x.astype(np.float32))
        yt = torch.from_numpy(np.where(y, 1.0, -1.0).astype(np.float32))
        with torch.no_grad():
            enc = net.encode(xt)  # (N, E), computed once
        enc_fit, y_fit = enc[fit_idx], yt[fit_idx]
        enc_val, y_val = enc[val_idx], yt[val_idx]
        del enc
        n_fit = len(fit_idx)
        bs = min(hp.batch_size, n_fit)
        steps = n_fit // bs if n_fit % bs < 2 else n_fit // bs + 1  # no batch of 1 for BatchNorm
        opt = torch.optim.Adam(net.parameters(), lr=hp.lr, betas=(0.9, 0.999), weight_decay=hp.weight_decay)
        total = hp.epochs * steps

        def weighted_l1(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:  # or logistic: hp.loss
            w = torch.where(target > 0, hp.beta, 1.0)
            if hp.loss == "logistic":
                return (w * nn.functional.softplus(-target * out)).mean()
            return (w * (out - target).abs()).mean()

        best_loss, best_epoch, best_state = math.inf, -1, None
        history: list[dict[str, float]] = []
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=hp.epochs, desc="deepcollide", unit="epoch", leave=False)
        try:
            for epoch in range(hp.epochs):
                net.train()
                order = torch.randperm(n_fit, generator=gen)
                run_loss = 0.0
                for s in range(steps):
                    idx = order[s * bs : (s + 1) * bs] if s < steps - 1 else order[s * bs :]
                    lr = cosine_lr(epoch * steps + s, total, hp.lr, hp.lr_min)
                    for group in opt.param_groups:
                        group["lr"] = lr
                    out = net.forward_encoded(enc_fit[idx])
                    loss = weighted_l1(out, y_fit[idx])
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    run_loss += loss.item() * len(idx)
                net.eval()
                with torch.inference_mode():
                    out_val = net.forward_encoded(enc_val)
                    val_loss = float(weighted_l1(out_val, y_val))
                    val_acc = float(((out_val > 0) == (y_val > 0)).float().mean())
                rec = {"epoch": epoch + 1, "loss": run_loss / n_fit, "val_loss": val_loss, "val_accuracy": val_acc,
                       "lr_last": lr}  # lr of the epoch's last step
                history.append(rec)
                if on_epoch is not None:
                    on_epoch(epoch + 1, net)
                if val_loss < best_loss:
                    best_loss, best_epoch = val_loss, epoch + 1
                    best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
                if bar is not None:
                    bar.set_postfix(loss=f"{rec['loss']:.4f}", val_loss=f"{val_loss:.4f}", val_acc=f"{100 * val_acc:.1f}%")
                    bar.update(1)
                if hp.patience and epoch + 1 - best_epoch >= hp.patience:
                    break
        finally:
            if bar is not None:
                bar.close()
        assert best_state is not None
        net.load_state_dict(best_state)
        net.eval()
        self.net_ = net
        self._folded, self._tab = _Folded(net), None
        best = history[best_epoch - 1]
        return {
            "n_fit": n_fit,
            "n_validation": n_val,
            "steps_per_epoch": steps,
            "epochs_run": len(history),
            "best_epoch": best_epoch,
            "best_validation_loss": best_loss,
            "best_validation_accuracy": best["val_accuracy"],
            "train_seconds": time.perf_counter() - t0,
            "threads": torch.get_num_threads(),
            "history": history,
        }

    # ----------------------------------------------------------------- inference

    def _threads(self) -> int:
        """Torch threads: ``threads``; 0: all cores; -1: :func:`auto_threads` (re-read each second).

        Training is bitwise reproducible for a given seed and thread count; -1 makes the count
        depend on the machine's load.
        """
        if self.hp.threads > 0:
            return self.hp.threads
        if self.hp.threads == 0:
            from ..groundtruth import default_workers

            return default_workers()
        now = time.monotonic()
        if now - self._threads_at > 1.0:
            self._auto, self._threads_at = auto_threads(), now
        return self._auto

    @contextmanager
    def _inference_threads(self) -> Iterator[None]:
        """Torch runs on :meth:`_threads` threads inside the block."""
        before, want = torch.get_num_threads(), self._threads()
        if want != before:
            torch.set_num_threads(want)
        try:
            yield
        finally:
            if want != before:
                torch.set_num_threads(before)

    def _score_features(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        assert self._folded is not None
        xt = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        out = np.empty(len(x), dtype=np.float64)
        with self._inference_threads(), torch.inference_mode():
            for lo in range(0, len(x), CHUNK):
                out[lo : lo + CHUNK] = self._folded.run(xt[lo : lo + CHUNK]).numpy()
        return out

    def _score_one(self, x: NDArray[np.float64]) -> float:
        assert self._folded is not None
        return self._folded.run_one(x)

    def tabulated(self) -> Any:
        """The model's :class:`~dcplan.models.tabulated.TabulatedNetwork` (built once), or None
        when ``exact_inference`` is set or the robot's chain is not one the kernel handles."""
        if self.exact_inference:
            return None
        if self._tab is None:
            from .tabulated import TabulatedNetwork

            assert self._folded is not None
            if not TabulatedNetwork.supports(self.kinematics):
                return None
            self._tab = TabulatedNetwork(self._folded, self.kinematics, gemm_context=self._inference_threads)
        return self._tab

    def _score_configurations(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        tab = self.tabulated() if len(q) <= TABULATED_MAX else None
        return tab.score(q) if tab is not None else super()._score_configurations(q)

    def _score_configuration(self, q: NDArray[np.float64]) -> float:
        tab = self.tabulated()
        return tab.score_one(q) if tab is not None else super()._score_configuration(q)

    def score_one(self, q: Any) -> float:
        """Score of one configuration (dof,) radians. A float64 array of that shape goes straight to
        the built tabulated kernel (a planner asks ~10^5 times a query; the checks below cost ~2 us
        of the fast setting's ~7); anything else takes the checked path."""
        tab = self._tab
        if tab is not None and type(q) is np.ndarray and q.dtype == np.float64 and q.shape == self._one_shape \
                and not self.exact_inference:
            return tab.score_one(q)
        return super().score_one(q)

    # ----------------------------------------------------------------- files

    def _tensors(self) -> dict[str, NDArray[Any]]:
        assert self.net_ is not None
        return {k: v.detach().cpu().numpy() for k, v in self.net_.state_dict().items()}

    def _expected_tensors(self) -> dict[str, tuple[int | None, ...]]:
        """The state dict's shapes, from a network on torch's meta device (nothing allocated)."""
        with torch.device("meta"):
            net = self._new_net()
        return {k: tuple(v.shape) for k, v in net.state_dict().items()}

    def _load_tensors(self, tensors: dict[str, NDArray[Any]], header: dict[str, Any], path: str) -> None:
        net = self._new_net()
        expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
        require_tensors(tensors, expected, path)  # type: ignore[arg-type]
        extra = sorted(set(tensors) - set(expected))
        if extra:
            raise ModelError(f"{path}: unexpected tensors {', '.join(extra)} for a deepcollide model")
        state = {}
        for k, v in tensors.items():
            ref = net.state_dict()[k]
            if not np.all(np.isfinite(v)) and ref.is_floating_point():
                raise ModelError(f"{path}: model tensor {k!r} holds NaN or infinite values")
            state[k] = torch.from_numpy(np.array(v)).to(ref.dtype)
        net.load_state_dict(state)
        net.eval()
        self.net_ = net
        self._folded, self._tab = _Folded(net), None
