"""The Policy GAN prior: a GAN over Q-tables whose discriminator scores how much a table looks learnt.

``PolicyGAN`` trains on the dataset's train split (thesis chapter 5), samples tables, scores them and
gives the gradient of the transfer loss ``L = (1 - D(Q))^2`` (the author's code) or ``1 - D(Q)`` (the
text) with respect to ``Q``. The affine map between Q values and the networks' ``[-1, 1]`` scale is
chosen once (by default the identity: real Q-values lie in about ``[-0.05, 1]``, which the tanh output
covers without saturating, and the thesis fed raw tables too), stored in the checkpoint and applied
inside every method: callers pass and get Q-scale arrays only.
"""

from __future__ import annotations

import importlib.resources
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gan_transfer.prior.base import TablePrior, _jsonable
from gan_transfer.prior.checkpoint import (
    TensorLayout,
    check_format,
    check_layout,
    checkpoint_paths,
    decode_ids,
    encode_ids,
    find_checkpoint,
    load_checkpoint,
    tensor_specs,
)
from gan_transfer.prior.defaults import POLICY_GAN_BATCH_SIZE
from gan_transfer.prior.device import resolve_device
from gan_transfer.prior.limits import (
    MAX_NETWORK_PARAMS,
    check_params,
    float_field,
    int_field,
    mlp_params,
    optional_bool,
    optional_dict,
    q_range_field,
    size_field,
    text_fields,
    widths_field,
)
from gan_transfer.prior.networks import (
    BN_MOMENTUM,
    DISCRIMINATOR_HIDDEN,
    GENERATOR_HIDDEN,
    LEAKY_SLOPE,
    N_ACTIONS,
    Z_DIM,
    Discriminator,
    Generator,
)
from gan_transfer.prior.trainer import Trainer, TrainingResult, TrainingTask
from gan_transfer.version import __version__

FORMAT = "gan_transfer.policy_gan"
FORMAT_VERSION = 1
LOSSES = ("squared", "linear")
DEFAULT_NAME = "policy_gan_4x4"
#: Batch size of :meth:`PolicyGAN.fit`. An epoch of ~3,060 tables costs about the same FLOPs at any
#: batch size, but on 2 CPU cores per-step overhead dominates below ~256 (batch 64 measured 1.8x slower
#: per epoch with one torch thread, up to 6x with two); above 256 an epoch gets no faster while the
#: number of Adam steps keeps shrinking. The shipped prior (batch 256) matches the prototype's batch-64
#: quality (mean D on test tables 0.88 vs 0.85; 69 % vs 70 % of samples reach 80 % of an optimum).
DEFAULT_BATCH_SIZE = POLICY_GAN_BATCH_SIZE
#: Sampling and scoring are chunked so memory stays bounded for any ``n``.
_CHUNK = 16_384


def _flushes_subnormals() -> bool:
    """Whether the CPU now flushes subnormal floats to zero (``torch.set_flush_denormal`` has no getter)."""
    return float(torch.full((1,), 2.0**-130) * 1.0) == 0.0


@contextmanager
def flush_subnormals(device: torch.device | str = "cpu") -> Iterator[None]:
    """Flush subnormal floats to zero on the CPU inside the block; the previous setting is restored after.

    A saturated discriminator's backward pass carries subnormal float32 values (below ``2**-126``, about
    1.2e-38), which x86 CPUs handle in microcode: the batched gradient of 765 tables took 7.0 ms on
    the trained prior against 3.6 ms for fresh weights, and 4.2 ms with flush-to-zero. Flushing changes
    only those tiny values (to 0) and the last digits of the sums they enter; the gradient's large
    entries are unchanged. A no-op on other devices, on CPUs without the mode, and when it is on already.

    :param device: the device the computation runs on.
    """
    if torch.device(device).type != "cpu" or _flushes_subnormals() or not torch.set_flush_denormal(True):
        yield
        return
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def _check_loss(loss: str) -> str:
    if loss not in LOSSES:
        raise ValueError(f"unknown prior loss {loss!r}; expected one of {LOSSES}")
    return loss


def _positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} is {value!r}; expected an integer >= {minimum}")
    return int(value)


class NumpyDiscriminator:
    """The discriminator for one table at a time in plain numpy (forward and hand-written backprop).

    A torch call costs tens of microseconds of dispatch per layer; an agent that asks for the prior's
    gradient on every environment step needs the single-table path in numpy instead. Weights are
    copied (float64) from the torch module, so later training does not change this object.

    :param weights: ``[(W, b), ...]`` of the linear layers, ``W`` of shape ``[out, in]``.
    :param leaky_slope: negative slope of the hidden LeakyReLUs.
    :param q_low: the Q value mapped to -1.
    :param q_high: the Q value mapped to +1.
    :param n_states: states of a table.
    """

    def __init__(
        self,
        weights: Sequence[tuple[np.ndarray, np.ndarray]],
        leaky_slope: float,
        q_low: float,
        q_high: float,
        n_states: int,
    ) -> None:
        self._weights = [np.ascontiguousarray(w, dtype=np.float64) for w, _ in weights]
        self._biases = [np.asarray(b, dtype=np.float64).reshape(-1) for _, b in weights]
        self._slope = float(leaky_slope)
        self._mid = 0.5 * (q_high + q_low)
        self._half = 0.5 * (q_high - q_low)
        self.n_states = int(n_states)
        self._shape = (self.n_states, N_ACTIONS)

    def _check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != self._shape:
            raise ValueError(f"NumpyDiscriminator takes one table of shape {self._shape}, got {q.shape}")
        return q

    def _forward(self, q: np.ndarray) -> tuple[float, list[np.ndarray]]:
        h = ((q - self._mid) / self._half).reshape(-1)
        masks = []
        last = len(self._weights) - 1
        for i, (w, b) in enumerate(zip(self._weights, self._biases)):
            h = w @ h + b
            if i < last:
                mask = np.where(h > 0.0, 1.0, self._slope)
                masks.append(mask)
                h = h * mask
        return float(h[0]), masks

    def logit(self, q: np.ndarray) -> float:
        """The discriminator's logit for one ``[n_states, 4]`` table in Q scale."""
        return self._forward(self._check(q))[0]

    def score(self, q: np.ndarray) -> float:
        """``D(Q)`` in ``[0, 1]`` for one table in Q scale."""
        z = self.logit(q)
        return float(1.0 / (1.0 + np.exp(-z))) if z >= 0 else float(np.exp(z) / (1.0 + np.exp(z)))

    def grad(self, q: np.ndarray, loss: str = "squared") -> np.ndarray:
        """``dL/dQ`` (Q scale) for ``L = (1 - D)^2`` (``"squared"``) or ``1 - D`` (``"linear"``).

        :param q: one ``[n_states, 4]`` table in Q scale.
        :param loss: the transfer loss.
        :return: ``[n_states, 4]`` float64.
        """
        _check_loss(loss)
        z, masks = self._forward(self._check(q))
        d = 1.0 / (1.0 + np.exp(-z)) if z >= 0 else np.exp(z) / (1.0 + np.exp(z))
        # dL/dlogit through the sigmoid: dD/dz = D (1 - D)
        dz = -2.0 * d * (1.0 - d) ** 2 if loss == "squared" else -d * (1.0 - d)
        delta = dz * self._weights[-1][0]
        for i in range(len(self._weights) - 2, -1, -1):
            delta = (delta * masks[i]) @ self._weights[i]
        return delta.reshape(self._shape) / self._half


class _PolicyGANTask(TrainingTask):
    """The Policy GAN's part of the training loop: an epoch of shuffled batches, one GAN step per batch.

    The data stream (shuffles and noise) has its own generator seeded ``seed + 1`` (the weights used ``seed``).
    """

    label = "Policy GAN"
    keys = ("d_loss", "g_loss", "d_real", "d_fake")
    loss_keys = ("d_loss", "g_loss")
    unit_keys = ("d_test",)

    def __init__(self, prior: PolicyGAN, real_all: torch.Tensor, test_net: torch.Tensor | None, batch_size: int,
                 seed: int, learning_rate: float, betas: tuple[float, float]) -> None:
        super().__init__(prior)
        self.real_all, self.test_net, self.batch_size = real_all, test_net, batch_size
        self.gen = torch.Generator().manual_seed(seed + 1)
        self.G, self.D = prior.generator, prior.discriminator
        self.opt_g = torch.optim.Adam(self.G.parameters(), lr=learning_rate, betas=tuple(betas))
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=learning_rate, betas=tuple(betas))
        self.n = len(real_all)
        self.starts = [s for s in range(0, self.n, batch_size) if min(batch_size, self.n - s) >= 2]
        self.labels: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}

    def modules(self) -> Sequence[nn.Module]:
        return (self.G, self.D)

    def batches(self) -> Iterator[torch.Tensor]:
        perm = torch.randperm(self.n, generator=self.gen).to(self.prior.device)
        for s in self.starts:
            yield perm[s : s + self.batch_size]

    def step(self, rows: torch.Tensor) -> list[float]:
        dev, G, D = self.prior.device, self.G, self.D
        bce = nn.functional.binary_cross_entropy_with_logits
        real = self.real_all[rows]
        b = len(real)
        if b not in self.labels:
            self.labels[b] = (torch.cat([torch.ones(b, device=dev), torch.zeros(b, device=dev)]),
                              torch.ones(b, device=dev))
        y_d, y_g = self.labels[b]
        fake = G(torch.randn(b, self.prior.z_dim, generator=self.gen).to(dev))
        logits = D(torch.cat([real, fake.detach()]))
        d_loss = bce(logits, y_d)
        self.opt_d.zero_grad(set_to_none=True)
        d_loss.backward()
        self.opt_d.step()
        # the generator step needs gradients through D, not of D's weights
        D.requires_grad_(False)
        g_loss = bce(D(fake), y_g)
        self.opt_g.zero_grad(set_to_none=True)
        g_loss.backward()
        self.opt_g.step()
        D.requires_grad_(True)
        with torch.no_grad():
            p = torch.sigmoid(logits)
            return [d_loss.item(), g_loss.item(), p[:b].mean().item(), p[b:].mean().item()]

    def end_unit(self, means: dict[str, float]) -> list[float]:
        if self.test_net is None:
            return [float("nan")]
        with torch.no_grad():
            return [torch.sigmoid(self.D(self.test_net)).mean().item()]

    def postfix(self, record: dict[str, float]) -> dict[str, str]:
        return {"d_real": f"{record['d_real']:.3f}", "d_fake": f"{record['d_fake']:.3f}",
                "d_test": f"{record['d_test']:.3f}"}


class PolicyGAN(TablePrior):
    """A GAN over Q-tables of one map size: generator, discriminator, Q scaling and the mean table.

    :param size: side of the maps (the tables have ``size * size`` states).
    :param generator_hidden: hidden layer sizes of the generator (thesis: 256, 512, 1024).
    :param discriminator_hidden: hidden layer sizes of the discriminator (thesis: 512, 256).
    :param z_dim: size of the generator's noise (thesis: 100).
    :param bn_momentum: the generator's BatchNorm momentum, PyTorch convention (thesis: Keras 0.8 = 0.2).
    :param leaky_slope: LeakyReLU negative slope (thesis: 0.2).
    :param q_range: ``(low, high)``: the Q values mapped to the networks' -1 and +1 (default the
        identity), or ``"auto"``: the train tables' range widened by 5 % on each side, fixed at ``fit``.
    :param seed: seed of the initial weights (``fit`` re-initialises from its own seed).
    :param device: torch device of the networks (``"cpu"``, ``"cuda[:i]"``, ``"auto"``; a missing GPU is a
        ValueError).
    """

    _stem_prefix = "policy_gan"

    def __init__(
        self,
        size: int = 4,
        generator_hidden: Sequence[int] = GENERATOR_HIDDEN,
        discriminator_hidden: Sequence[int] = DISCRIMINATOR_HIDDEN,
        z_dim: int = Z_DIM,
        bn_momentum: float = BN_MOMENTUM,
        leaky_slope: float = LEAKY_SLOPE,
        q_range: tuple[float, float] | str = (-1.0, 1.0),
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.size = _positive_int("size", size, minimum=2)
        self.n_states = self.size * self.size
        self.generator_hidden = tuple(int(h) for h in generator_hidden)
        self.discriminator_hidden = tuple(int(h) for h in discriminator_hidden)
        self.z_dim = _positive_int("z_dim", z_dim)
        self.bn_momentum = float(bn_momentum)
        self.leaky_slope = float(leaky_slope)
        if isinstance(q_range, str):
            if q_range != "auto":
                raise ValueError(f"q_range is {q_range!r}; expected (low, high) or 'auto'")
            self.q_low = self.q_high = None
        else:
            self._set_q_range(*q_range)
        self.device = resolve_device(device)
        self._build(int(seed))
        self.mean_table = np.zeros((self.n_states, N_ACTIONS))
        self.train_map_ids: list[str] = []
        self.test_map_ids: list[str] = []
        self.dataset_info: dict[str, Any] = {}
        self.training_info: dict[str, Any] = {}
        self.untrained = True
        self.history: dict[str, list[float]] = {}

    # ----------------------------------------------------------------------------------- set-up
    def _set_q_range(self, low: float, high: float) -> None:
        low, high = float(low), float(high)
        if not (np.isfinite(low) and np.isfinite(high) and high > low):
            raise ValueError(f"q_range is ({low}, {high}); expected finite low < high")
        self.q_low, self.q_high = low, high

    def _build(self, seed: int) -> None:
        gen = torch.Generator().manual_seed(seed)
        self.generator = Generator(
            self.n_states, self.generator_hidden, self.z_dim, self.bn_momentum, self.leaky_slope, generator=gen
        ).to(self.device)
        self.discriminator = Discriminator(
            self.n_states, self.discriminator_hidden, self.leaky_slope, generator=gen
        ).to(self.device)
        self.generator.eval()
        self.discriminator.eval()

    def _require_scale(self) -> tuple[float, float]:
        if self.q_low is None or self.q_high is None:
            raise ValueError("this PolicyGAN has q_range='auto' and has not been fitted yet; call fit first")
        return 0.5 * (self.q_high + self.q_low), 0.5 * (self.q_high - self.q_low)

    @property
    def q_scale(self) -> dict[str, Any]:
        """The stored Q scaling: ``x = 2 (q - low) / (high - low) - 1`` maps Q values to the networks' scale."""
        return {"low": self.q_low, "high": self.q_high, "mapping": "x = 2 * (q - low) / (high - low) - 1"}

    def to(self, device: str | torch.device) -> PolicyGAN:
        """Move both networks to ``device``; returns ``self``."""
        self.device = resolve_device(device)
        self.generator.to(self.device)
        self.discriminator.to(self.device)
        return self



    # -------------------------------------------------------------------------------- training
    def fit(
        self,
        data: Any,
        epochs: int = 1000,
        batch_size: int = DEFAULT_BATCH_SIZE,
        seed: int = 0,
        test_tables: np.ndarray | None = None,
        train_map_ids: Sequence[str] | None = None,
        test_map_ids: Sequence[str] | None = None,
        log_dir: str | os.PathLike | None = None,
        progress_bar: bool = False,
        learning_rate: float = 2e-4,
        betas: tuple[float, float] = (0.5, 0.999),
        command: str | None = None,
        max_seconds: float | None = None,
        checkpoint: str | os.PathLike | None = None,
    ) -> PolicyGAN:
        """Train both networks from fresh weights (thesis: Adam 2e-4, betas (0.5, 0.999), ~1,000 epochs).

        Each step: a batch of real tables and as many generated ones update the discriminator (binary
        cross-entropy, real 1, fake 0), then the same generated batch, scored by the updated
        discriminator, updates the generator (non-saturating loss). The last batch of an epoch is kept
        unless it holds a single table (BatchNorm needs two). The loop, its log and the checkpoint are
        :class:`~gan_transfer.prior.trainer.Trainer`'s.

        :param data: a ``Dataset`` (``load_dataset``; its train split is used, its test split scores
            ``prior/d_test``) or an array ``[n, n_states, 4]`` of train tables.
        :param epochs: passes over the train tables.
        :param batch_size: real tables per step (the same number of generated ones).
        :param seed: seed of the initial weights, the shuffling and the noise.
        :param test_tables: held-out tables for ``prior/d_test`` when ``data`` is an array.
        :param train_map_ids: ids of the train tables' maps when ``data`` is an array (recorded for
            :func:`check_disjoint`).
        :param test_map_ids: ids of the held-out maps when ``data`` is an array.
        :param log_dir: TensorBoard folder for ``prior/d_loss``, ``g_loss``, ``d_real``, ``d_fake``,
            ``d_test`` per epoch (``None``: no logging).
        :param progress_bar: show a tqdm bar over epochs.
        :param learning_rate: Adam step size of both networks.
        :param betas: Adam betas of both networks.
        :param command: the command line that ran this, recorded in the checkpoint.
        :param max_seconds: stop before the next epoch after this long (``None``: every epoch; when set,
            ``training_info`` records it and the epochs done).
        :param checkpoint: save the trained prior at this stem once training has finished (``None``: no file).
        :return: ``self``.
        :raises ValueError: bad settings or data, or a loss that turned NaN or infinite (training diverged).
        """
        epochs = _positive_int("epochs", epochs)
        batch_size = _positive_int("batch_size", batch_size, minimum=2)
        seed = int(seed)
        train, test, dataset_info = self._resolve_data(data, test_tables, train_map_ids, test_map_ids)
        if self.q_low is None:
            lo, hi = float(train.min()), float(train.max())
            pad = 0.05 * max(hi - lo, 1e-6)
            self._set_q_range(lo - pad, hi + pad)
        if train.min() < self.q_low or train.max() > self.q_high:
            raise ValueError(
                f"train tables span [{train.min():.4g}, {train.max():.4g}], outside q_range "
                f"[{self.q_low}, {self.q_high}] that the generator's tanh can reach; pass q_range='auto'"
            )
        self._build(seed)
        self.mean_table = train.mean(axis=0)
        self.dataset_info = dataset_info
        self.untrained = False
        mid, half = self._require_scale()
        dev = self.device
        real_all = torch.as_tensor((train - mid) / half, dtype=torch.float32).reshape(len(train), -1).to(dev)
        test_net = None
        if test is not None and len(test):
            test_net = torch.as_tensor((test - mid) / half, dtype=torch.float32).reshape(len(test), -1).to(dev)
        task = _PolicyGANTask(self, real_all, test_net, batch_size, seed, learning_rate, betas)
        trainer = Trainer(epochs, "epoch", max_seconds=max_seconds, log_dir=log_dir, progress_bar=progress_bar,
                          description="train-prior", checkpoint=checkpoint)

        def finish(result: TrainingResult) -> None:
            self.history = result.history
            self.training_info = {
                "epochs": epochs,
                "batch_size": batch_size,
                "seed": seed,
                "learning_rate": float(learning_rate),
                "betas": [float(b) for b in betas],
                "optimizer": "Adam",
                "steps_per_epoch": len(task.starts),
                "torch_threads": torch.get_num_threads(),
                "device": str(dev),
                "seconds": round(result.seconds, 2),
                "final": {k: (v[-1] if v and not np.isnan(v[-1]) else None) for k, v in result.history.items()},
                "command": command,
            }
            if max_seconds is not None:
                self.training_info.update(max_seconds=float(max_seconds), epochs_done=result.units_done)

        trainer.run(task, finish)
        return self

    # ------------------------------------------------------------------------------ inference
    def sample(self, n: int, seed: int = 0) -> np.ndarray:
        """Generate ``n`` tables (generator in eval mode: BatchNorm uses its running statistics).

        :param n: number of tables.
        :param seed: seed of the noise (drawn on the CPU, so a seed gives the same noise on any device).
        :return: ``[n, n_states, 4]`` float64 in Q scale.
        """
        n = _positive_int("n", n)
        mid, half = self._require_scale()
        gen = torch.Generator().manual_seed(int(seed))
        out = np.empty((n, self.n_states, N_ACTIONS))
        self.generator.eval()
        with torch.no_grad():
            for lo in range(0, n, _CHUNK):
                m = min(_CHUNK, n - lo)
                z = torch.randn(m, self.z_dim, generator=gen).to(self.device)
                x = self.generator(z).double().cpu().numpy()
                out[lo : lo + m] = (x * half + mid).reshape(m, self.n_states, N_ACTIONS)
        return out

    def logit_torch(self, q: torch.Tensor) -> torch.Tensor:
        """Discriminator logits of tables ``[..., n_states, 4]`` (a tensor in Q scale on the prior's device)."""
        mid, half = self._require_scale()
        lead = q.shape[:-2]
        x = ((q.to(torch.float32) - mid) / half).reshape(-1, self.n_states * N_ACTIONS)
        return self.discriminator(x).reshape(lead)

    def score(self, q: np.ndarray) -> np.ndarray:
        """``D(Q)`` in ``[0, 1]``.

        :param q: ``[n_states, 4]`` or ``[..., n_states, 4]`` in Q scale.
        :return: float64 of shape ``q.shape[:-2]``.
        """
        q = self._check_tables(q)
        flat = q.reshape(-1, self.n_states, N_ACTIONS)
        out = np.empty(len(flat))
        with torch.no_grad():
            for lo in range(0, len(flat), _CHUNK):
                t = torch.as_tensor(flat[lo : lo + _CHUNK], dtype=torch.float32, device=self.device)
                out[lo : lo + len(t)] = torch.sigmoid(self.logit_torch(t)).double().cpu().numpy()
        return out.reshape(q.shape[:-2])

    def grad_torch(self, q: torch.Tensor, loss: str = "squared") -> torch.Tensor:
        """``dL/dQ`` by autograd for a tensor of tables in Q scale (no validation: the fast path).

        On the CPU subnormal floats are flushed to zero during the call (:func:`flush_subnormals`): a
        saturated discriminator's backward pass is otherwise about twice as slow; entries below
        ``2**-126`` come out as 0.

        :param q: ``[..., n_states, 4]`` tensor on the prior's device.
        :param loss: ``"squared"``: ``L = (1 - D)^2`` (the author's code); ``"linear"``: ``L = 1 - D``.
        :return: float32 tensor of ``q``'s shape, in Q scale (the chain rule through the scaling included).
        """
        _check_loss(loss)
        q = q.detach().to(torch.float32).requires_grad_(True)
        with flush_subnormals(q.device):
            d = torch.sigmoid(self.logit_torch(q))
            loss_value = (1.0 - d).square() if loss == "squared" else 1.0 - d
            (g,) = torch.autograd.grad(loss_value.sum(), q)
        return g

    def grad(self, q: np.ndarray, loss: str = "squared") -> np.ndarray:
        """``dL/dQ`` in Q scale, batched (one autograd call).

        :param q: ``[n_states, 4]`` or ``[..., n_states, 4]`` in Q scale.
        :param loss: ``"squared"`` (``(1 - D)^2``) or ``"linear"`` (``1 - D``).
        :return: float64 array of ``q``'s shape.
        """
        _check_loss(loss)
        q = self._check_tables(q)
        t = torch.as_tensor(q, dtype=torch.float32, device=self.device)
        return self.grad_torch(t, loss).double().cpu().numpy()

    def numpy_discriminator(self) -> NumpyDiscriminator:
        """A numpy copy of the discriminator for single-table ``score``/``grad`` in a per-step loop."""
        self._require_scale()
        weights = [
            (lin.weight.detach().cpu().double().numpy(), lin.bias.detach().cpu().double().numpy())
            for lin in self.discriminator.linear_layers()
        ]
        return NumpyDiscriminator(weights, self.leaky_slope, self.q_low, self.q_high, self.n_states)

    # ---------------------------------------------------------------------------- persistence
    def metadata(self) -> dict[str, Any]:
        """Everything but the tensors, as a JSON-able dict (what the checkpoint's JSON holds)."""
        self._require_scale()
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "package_version": __version__,
            "size": self.size,
            "n_states": self.n_states,
            "n_actions": N_ACTIONS,
            "architecture": {
                "generator_hidden": list(self.generator_hidden),
                "discriminator_hidden": list(self.discriminator_hidden),
                "z_dim": self.z_dim,
                "bn_momentum": self.bn_momentum,
                "bn_momentum_convention": "pytorch (weight of the new batch; Keras momentum = 1 - this)",
                "leaky_slope": self.leaky_slope,
            },
            "q_scale": self.q_scale,
            "untrained": self.untrained,
            "dataset": _jsonable(self.dataset_info),
            "training": _jsonable(self.training_info),
        }

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """All tensors (weights, BatchNorm statistics, mean table, map ids), on the CPU."""
        tensors = {f"generator.{k}": v.detach().cpu() for k, v in self.generator.state_dict().items()}
        tensors.update({f"discriminator.{k}": v.detach().cpu() for k, v in self.discriminator.state_dict().items()})
        tensors["mean_table"] = torch.from_numpy(np.ascontiguousarray(self.mean_table, dtype=np.float64))
        tensors["train_map_ids"] = encode_ids(self.train_map_ids)
        tensors["test_map_ids"] = encode_ids(self.test_map_ids)
        return tensors

    @staticmethod
    def _fields(metadata: Any, source: str) -> dict[str, Any]:
        """The constructor's arguments from checkpoint metadata, every field's type and range checked and
        both networks' parameter counts capped (:mod:`gan_transfer.prior.limits`), before anything is built."""
        check_format(metadata, FORMAT, FORMAT_VERSION, "Policy GAN", source)
        size, n_states = size_field(metadata, source)
        text_fields(metadata, source, "package_version", "q_scale.mapping", "architecture.bn_momentum_convention")
        fields = {
            "size": size,
            "generator_hidden": widths_field(metadata, "architecture.generator_hidden", source),
            "discriminator_hidden": widths_field(metadata, "architecture.discriminator_hidden", source),
            "z_dim": int_field(metadata, "architecture.z_dim", source, 1, MAX_NETWORK_PARAMS),
            "bn_momentum": float_field(metadata, "architecture.bn_momentum", source, 0.0, 1.0, low_open=True),
            "leaky_slope": float_field(metadata, "architecture.leaky_slope", source),
            "q_range": q_range_field(metadata, source),
        }
        out, g_hidden = n_states * N_ACTIONS, fields["generator_hidden"]
        # each BatchNorm holds weight, bias, running mean and variance per unit, plus one step counter
        g_params = mlp_params([fields["z_dim"], *g_hidden, out]) + sum(4 * h + 1 for h in g_hidden)
        check_params(g_params, "architecture.generator_hidden", source, what="generator")
        d_params = mlp_params([out, *fields["discriminator_hidden"], 1])
        check_params(d_params, "architecture.discriminator_hidden", source, what="discriminator")
        return fields

    @staticmethod
    def _layout(fields: dict[str, Any]) -> TensorLayout:
        """The tensors a prior of these (checked) fields saves: the names and shapes of :meth:`to_tensors`."""
        n_states = fields["size"] ** 2
        out = n_states * N_ACTIONS
        specs: dict[str, tuple[str, tuple[int, ...]]] = {}
        width = fields["z_dim"]
        hidden = fields["generator_hidden"]
        for i, h in enumerate(hidden):  # Sequential: Linear, LeakyReLU, BatchNorm per hidden layer
            specs[f"generator.net.{3 * i}.weight"] = ("F32", (h, width))
            specs[f"generator.net.{3 * i}.bias"] = ("F32", (h,))
            for stat in ("weight", "bias", "running_mean", "running_var"):
                specs[f"generator.net.{3 * i + 2}.{stat}"] = ("F32", (h,))
            specs[f"generator.net.{3 * i + 2}.num_batches_tracked"] = ("I64", ())
            width = h
        specs[f"generator.net.{3 * len(hidden)}.weight"] = ("F32", (out, width))
        specs[f"generator.net.{3 * len(hidden)}.bias"] = ("F32", (out,))
        width = out
        hidden = fields["discriminator_hidden"]
        for i, h in enumerate(hidden):  # Sequential: Linear, LeakyReLU per hidden layer
            specs[f"discriminator.net.{2 * i}.weight"] = ("F32", (h, width))
            specs[f"discriminator.net.{2 * i}.bias"] = ("F32", (h,))
            width = h
        specs[f"discriminator.net.{2 * len(hidden)}.weight"] = ("F32", (1, width))
        specs[f"discriminator.net.{2 * len(hidden)}.bias"] = ("F32", (1,))
        specs["mean_table"] = ("F64", (n_states, N_ACTIONS))
        return TensorLayout(specs, ("train_map_ids", "test_map_ids"), n_states)

    @classmethod
    def from_tensors(
        cls,
        tensors: dict[str, torch.Tensor],
        metadata: dict[str, Any],
        device: str | torch.device = "cpu",
        source: str = "prior metadata",
    ) -> PolicyGAN:
        """Rebuild a prior from :meth:`to_tensors` and :meth:`metadata`, checking every field, name and shape
        before the networks are built.

        :param source: where the metadata came from (a file name), named in every error.
        :raises ValueError: naming the first field, tensor or shape that does not fit.
        """
        fields = cls._fields(metadata, source)
        check_layout(cls._layout(fields), tensor_specs(tensors), source)
        for name, t in tensors.items():
            if t.is_floating_point() and not torch.all(torch.isfinite(t)):
                raise ValueError(f"{source}: tensor {name!r} contains NaN or infinite values")
        dataset_info = optional_dict(metadata, "dataset", source)
        training_info = optional_dict(metadata, "training", source)
        untrained = optional_bool(metadata, "untrained", source)
        prior = cls(**fields, device=device)
        for net, prefix in ((prior.generator, "generator."), (prior.discriminator, "discriminator.")):
            net.load_state_dict({k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}, strict=True)
        prior.mean_table = tensors["mean_table"].numpy().astype(np.float64, copy=True)
        for key in ("train_map_ids", "test_map_ids"):
            setattr(prior, key, decode_ids(tensors[key], f"{source}: tensor {key!r}")
                    if key in tensors and tensors[key].numel() else [])
        prior.dataset_info = dataset_info
        prior._check_recorded_ids()
        prior.training_info = training_info
        prior.untrained = untrained
        return prior

    @classmethod
    def untrained_like(cls, prior: PolicyGAN, seed: int = 0) -> PolicyGAN:
        """The same architecture, Q scale, mean table and split as ``prior``, with fresh random weights.

        The benchmark's control: transfer through an untrained discriminator.
        """
        other = cls(
            size=prior.size,
            generator_hidden=prior.generator_hidden,
            discriminator_hidden=prior.discriminator_hidden,
            z_dim=prior.z_dim,
            bn_momentum=prior.bn_momentum,
            leaky_slope=prior.leaky_slope,
            q_range=(prior.q_low, prior.q_high) if prior.q_low is not None else "auto",
            seed=seed,
            device=prior.device,
        )
        other.mean_table = prior.mean_table.copy()
        other.train_map_ids = list(prior.train_map_ids)
        other.test_map_ids = list(prior.test_map_ids)
        other.dataset_info = dict(prior.dataset_info)
        other.training_info = {"untrained_seed": int(seed), "like": dict(prior.training_info)}
        return other

    def __repr__(self) -> str:
        state = "untrained" if self.untrained else f"trained {self.training_info.get('epochs')} epochs"
        return f"PolicyGAN(size={self.size}, {state}, q_scale=[{self.q_low}, {self.q_high}])"


def default_prior_path() -> Path:
    """Stem of the shipped 4x4 prior inside the installed package."""
    return Path(str(importlib.resources.files("gan_transfer.prior").joinpath("pretrained", DEFAULT_NAME)))


def load_prior(
    path: str | os.PathLike = "default",
    expected_n_states: int | None = None,
    device: str | torch.device = "cpu",
) -> PolicyGAN:
    """Load a prior from its safetensors + JSON pair, validating everything and unpickling nothing.

    :param path: ``"default"`` (the shipped 4x4 prior), a checkpoint stem, either of its files, or a
        folder holding exactly one checkpoint.
    :param expected_n_states: refuse a prior for another number of states (e.g. the env's).
    :param device: torch device of the networks.
    :return: the prior.
    :raises ValueError: a pickle or other non-checkpoint file, a truncated or edited file, sizes that
        do not fit, an architecture over the caps of :mod:`gan_transfer.prior.limits` (checked before
        anything is allocated); :class:`FileNotFoundError` when a file is missing.
    """
    if isinstance(path, str) and path == "default":
        stem = default_prior_path()
        if not checkpoint_paths(stem)[0].is_file():
            raise FileNotFoundError(f"the shipped default prior is missing from the installation ({stem})")
    else:
        stem = Path(path)
        if stem.is_dir():
            stem = find_checkpoint(stem)
    tensors, metadata = load_checkpoint(stem, PolicyGAN.tensor_layout)
    prior = PolicyGAN.from_tensors(tensors, metadata, device=device, source=str(checkpoint_paths(stem)[1]))
    if expected_n_states is not None:
        prior.check_fits(expected_n_states)
    return prior


def check_disjoint(prior: PolicyGAN, test_map_ids: Sequence[str]) -> None:
    """Raise a ValueError if any of ``test_map_ids`` was among the prior's training maps.

    :param prior: a prior whose checkpoint recorded its training map ids.
    :param test_map_ids: the maps a benchmark evaluates on.
    """
    if not prior.train_map_ids:
        raise ValueError("the prior records no training map ids, so its disjointness from the test maps is unknown")
    overlap = sorted(set(prior.train_map_ids) & {str(i) for i in test_map_ids})
    if overlap:
        raise ValueError(
            f"{len(overlap)} of the {len(test_map_ids)} test maps were in the prior's training set "
            f"(e.g. {overlap[0]}); use a prior trained on a split that holds them out"
        )
