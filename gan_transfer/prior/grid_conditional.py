"""An experience-conditioned prior for maps of every size: a generator that plans, a discriminator that convolves.

The generator maps the agent's tile knowledge (learnt from its own transitions,
:mod:`gan_transfer.envs.knowledge`) and per-tile noise to a Q-table: a fully convolutional
:class:`~gan_transfer.prior.grid_networks.BeliefNet` says how likely each unknown tile is frozen, a hole
or the goal, and a :class:`~gan_transfer.prior.grid_networks.LearntPlanner` runs value iteration on that
belief with a learnt 3x3 transition kernel. The discriminator
(:class:`~gan_transfer.prior.grid_networks.GridDiscriminator`) scores ``(Q, knowledge)`` pairs. Nothing in
either network depends on the map's side, so one checkpoint serves 4x4 to 16x16 maps (the caps of
:mod:`gan_transfer.prior.limits` allow up to 64x64); :meth:`GridConditionalGAN.at_size` gives the view of
one size that the agents and the benchmark use (``size``, ``n_states`` and the table methods of the
other priors).

Training (:meth:`GridConditionalGAN.fit`, a conditional GAN with an L1 term as pix2pix, like
:class:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN`): real pairs are a training map's
discounted Q* under a knowledge mask of that map (simulated exploration or random reveals); fakes are
generated tables under the same mask, plus mismatched pairs (another map's table under a mask it
contradicts). The generator's loss adds ``l1_weight`` times the L1 distance to the mask's own map's
table. The training tables (:mod:`gan_transfer.prior.grid_data`) come from maps of several sizes;
the checkpoint records every training map's id, so ``prior.train_map_ids`` answers for any map.
"""

from __future__ import annotations

import copy
import importlib.resources
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gan_transfer.envs.knowledge import N_CODES, TILE_CODES, UNKNOWN, check_knowledge
from gan_transfer.prior.base import _jsonable
from gan_transfer.prior.checkpoint import (
    TensorLayout,
    check_format,
    check_layout,
    checkpoint_paths,
    decode_ids,
    encode_ids,
    find_checkpoint,
    ids_sha256,
    load_checkpoint,
    tensor_specs,
)
from gan_transfer.prior.conditional_base import ConditionalTablePrior
from gan_transfer.prior.conditional_gan import (
    EMPTY_MASK_SHARE,
    RANDOM_MASK_SHARE,
    _consistent,
    random_knowledge,
)
from gan_transfer.prior.device import resolve_device
from gan_transfer.prior.grid_networks import (
    N_BORDER,
    N_KINDS,
    BeliefNet,
    GridDiscriminator,
    LearntPlanner,
    conv_params,
    image_table,
    knowledge_image,
    table_image,
)
from gan_transfer.prior.limits import (
    MAX_MAP_ID_BYTES,
    MAX_MAP_SIZE,
    check_params,
    constant_field,
    float_field,
    get_field,
    int_field,
    optional_bool,
    optional_dict,
    q_range_field,
    text_fields,
    widths_field,
)
from gan_transfer.prior.trainer import Trainer, TrainingResult, TrainingTask
from gan_transfer.version import __version__

FORMAT = "gan_transfer.grid_conditional_policy_gan"
FORMAT_VERSION = 1
N_ACTIONS = 4
#: The shipped any-size prior's file stem (``prior="conditional"``).
GRID_NAME = "conditional_any_size"
BELIEF_HIDDEN = (32, 32, 32)
DISCRIMINATOR_HIDDEN = (32, 32)
NOISE_CHANNELS = 2
LEAKY_SLOPE = 0.2
#: Sweeps backpropagated through in training (after the graph-free sweeps have converged).
GRAD_SWEEPS = 12
#: The transition kernel's learning rate as a multiple of the networks'.
KERNEL_LR_FACTOR = 10.0
#: The map-id groups a checkpoint stores, per size.
ID_GROUPS = ("train", "val", "test")
_CHUNK = 4096


def _positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} is {value!r}; expected an integer >= {minimum}")
    return int(value)


def _side(n_states: int) -> int:
    side = int(round(np.sqrt(int(n_states))))
    if side * side != int(n_states) or not 2 <= side <= MAX_MAP_SIZE:
        raise ValueError(f"{n_states} states is not a square map of side 2..{MAX_MAP_SIZE}")
    return side


class _GridTask(TrainingTask):
    """The any-size prior's part of the training loop: each unit one step on one size's batch.

    Each step draws, from a numpy generator seeded ``[seed, 202]``, the size (uniform over the set's
    sizes), its maps and their masks (simulated, random or empty) and the mismatched maps; the noise comes
    from a torch generator seeded ``seed + 1``.
    """

    label = "any-size conditional prior"
    keys = ("d_loss", "g_loss", "l1", "d_real", "d_fake", "size")
    loss_keys = ("d_loss", "g_loss", "l1")

    def __init__(self, prior: GridConditionalGAN, data: Any, batch_size: int, seed: int, learning_rate: float,
                 betas: tuple[float, float], grad_sweeps: int) -> None:
        super().__init__(prior)
        self.data, self.batch_size, self.grad_sweeps = data, batch_size, grad_sweeps
        self.rng = np.random.default_rng([seed, 202])
        self.gen = torch.Generator().manual_seed(seed + 1)
        # the kernel's 36 logits move faster than the belief's convolutions
        self.opt_g = torch.optim.Adam([{"params": list(prior.belief.parameters())},
                                       {"params": list(prior.planner.parameters()),
                                        "lr": KERNEL_LR_FACTOR * learning_rate}],
                                      lr=learning_rate, betas=tuple(betas))
        self.opt_d = torch.optim.Adam(prior.discriminator.parameters(), lr=learning_rate, betas=tuple(betas))
        self.eye = torch.eye(N_CODES)
        self.sizes = data.sizes
        self.real = {n: torch.as_tensor(data.tables[n], dtype=torch.float32) for n in self.sizes}

    def modules(self) -> Sequence[nn.Module]:
        return (self.prior.belief, self.prior.planner, self.prior.discriminator)

    def batches(self) -> list[None]:
        return [None]

    def step(self, batch: None) -> list[float]:
        prior, rng, data, dev = self.prior, self.rng, self.data, self.prior.device
        bce = nn.functional.binary_cross_entropy_with_logits
        sizes = self.sizes
        n = int(sizes[rng.integers(len(sizes))])
        view = prior if n == prior.size else prior.at_size(n)
        n_maps = len(data.tables[n])
        b = min(self.batch_size, n_maps)
        idx = rng.choice(n_maps, b, replace=False)
        pool = data.masks[n]
        codes = pool[idx, rng.integers(0, pool.shape[1], b)]
        truth = data.truth[n]
        rand = rng.random(b) < RANDOM_MASK_SHARE
        if rand.any():
            codes[rand] = random_knowledge(truth[idx[rand]], rng, True)
        codes[rng.random(b) < EMPTY_MASK_SHARE] = UNKNOWN
        other = rng.integers(0, n_maps, b)
        mismatch = np.flatnonzero(~_consistent(codes, truth[other]))
        c = self.eye[torch.from_numpy(codes.astype(np.int64))].to(dev)  # [b, S, 4]
        target = self.real[n][torch.from_numpy(idx)].to(dev)
        fake = view.generate_torch(view._noise(b, self.gen), c, self.grad_sweeps)
        logit_real = view.logit_torch(target, c)
        logit_fake = view.logit_torch(fake.detach(), c)
        d_loss = bce(logit_real, torch.ones(b, device=dev)) + bce(logit_fake, torch.zeros(b, device=dev))
        if len(mismatch):
            mm = torch.from_numpy(mismatch)
            logit_mm = view.logit_torch(self.real[n][torch.from_numpy(other[mismatch])].to(dev), c[mm])
            d_loss = d_loss + 0.5 * bce(logit_mm, torch.zeros(len(mm), device=dev))
        self.opt_d.zero_grad(set_to_none=True)
        d_loss.backward()
        self.opt_d.step()
        prior.discriminator.requires_grad_(False)
        adv = bce(view.logit_torch(fake, c), torch.ones(b, device=dev))
        l1 = (fake - target).abs().mean()
        g_loss = adv + prior.l1_weight * l1
        self.opt_g.zero_grad(set_to_none=True)
        g_loss.backward()
        self.opt_g.step()
        prior.discriminator.requires_grad_(True)
        with torch.no_grad():
            return [d_loss.item(), g_loss.item(), l1.item(), torch.sigmoid(logit_real).mean().item(),
                    torch.sigmoid(logit_fake).mean().item(), float(n)]

    def postfix(self, record: dict[str, float]) -> dict[str, Any]:
        return {"size": int(record["size"]), "l1": f"{record['l1']:.4f}"}


class GridConditionalGAN(ConditionalTablePrior):
    """A conditional Policy GAN over Q-tables of any square map, conditioned on tile knowledge.

    :param size: the side this object answers for (:meth:`at_size` gives other sides; the weights are shared).
    :param belief_hidden: channels of the belief network's hidden 3x3 convolutions.
    :param discriminator_hidden: channels of the discriminator's hidden 3x3 convolutions.
    :param noise_channels: per-tile noise channels of the generator.
    :param leaky_slope: LeakyReLU slope.
    :param gamma: discount of the tables it generates (its training tables').
    :param l1_weight: weight of the generator's L1 term.
    :param seed: seed of the initial weights.
    :param device: torch device.
    """

    _stem_prefix = "conditional_grid"
    _label = "any-size conditional prior"
    score_chunk = 4096
    #: one set of weights for every map side
    any_size = True

    def __init__(
        self,
        size: int = 4,
        belief_hidden: Sequence[int] = BELIEF_HIDDEN,
        discriminator_hidden: Sequence[int] = DISCRIMINATOR_HIDDEN,
        noise_channels: int = NOISE_CHANNELS,
        leaky_slope: float = LEAKY_SLOPE,
        gamma: float = 0.99,
        l1_weight: float = 1000.0,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.size = _positive_int("size", size, minimum=2)
        if self.size > MAX_MAP_SIZE:
            raise ValueError(f"size is {self.size}; the largest supported map side is {MAX_MAP_SIZE}")
        self.n_states = self.size * self.size
        self.belief_hidden = tuple(_positive_int("belief hidden channels", h) for h in belief_hidden)
        self.discriminator_hidden = tuple(_positive_int("discriminator hidden channels", h)
                                          for h in discriminator_hidden)
        if not self.belief_hidden or not self.discriminator_hidden:
            raise ValueError("hidden layer lists must not be empty")
        self.noise_channels = _positive_int("noise_channels", noise_channels)
        self.leaky_slope = float(leaky_slope)
        if not 0.0 < float(gamma) < 1.0:
            raise ValueError(f"gamma is {gamma}; expected a discount in (0, 1)")
        self.gamma = float(gamma)
        if not float(l1_weight) >= 0.0:
            raise ValueError(f"l1_weight is {l1_weight}; expected a value >= 0")
        self.l1_weight = float(l1_weight)
        self.q_low, self.q_high = 0.0, 1.0  # sparse-reward discounted values lie in [0, 1]
        self.device = resolve_device(device)
        self._build(int(seed))
        self.map_ids: dict[str, dict[int, list[str]]] = {g: {} for g in ID_GROUPS}
        self.dataset_info: dict[str, Any] = {}
        self.training_info: dict[str, Any] = {}
        self.untrained = True
        self.history: dict[str, list[float]] = {}

    # ----------------------------------------------------------------------------------- set-up
    def _build(self, seed: int) -> None:
        gen = torch.Generator().manual_seed(seed)
        self.belief = BeliefNet(self.belief_hidden, self.noise_channels, self.leaky_slope, gen).to(self.device)
        self.planner = LearntPlanner(self.gamma, gen).to(self.device)
        self.discriminator = GridDiscriminator(self.discriminator_hidden, self.leaky_slope, gen).to(self.device)
        for net in (self.belief, self.planner, self.discriminator):
            net.eval()

    def at_size(self, size: int) -> GridConditionalGAN:
        """The same prior (shared weights) answering for ``size x size`` maps.

        :param size: map side, 2 to :data:`~gan_transfer.prior.limits.MAX_MAP_SIZE`.
        :return: a view whose ``size``, ``n_states`` and ``mean_table`` are that side's.
        """
        size = _positive_int("size", size, minimum=2)
        if size > MAX_MAP_SIZE:
            raise ValueError(f"size is {size}; the largest supported map side is {MAX_MAP_SIZE}")
        view = copy.copy(self)
        view.size, view.n_states = size, size * size
        return view

    def to(self, device: str | torch.device) -> GridConditionalGAN:
        """Move the networks to ``device`` (``"cpu"``, ``"cuda"``, ...); returns ``self``."""
        self.device = resolve_device(device)
        for net in (self.belief, self.planner, self.discriminator):
            net.to(self.device)
        return self

    def check_fits(self, n_states: int) -> None:
        """Any square map fits (2x2 to 64x64); raise a ValueError otherwise."""
        _side(n_states)

    @property
    def sizes_trained(self) -> list[int]:
        """Map sides of the training maps."""
        return sorted(self.map_ids["train"])

    @property
    def train_map_ids(self) -> list[str]:
        """Ids of every training map, of every size (sorted)."""
        return sorted(i for ids in self.map_ids["train"].values() for i in ids)

    @property
    def val_map_ids(self) -> list[str]:
        """Ids of the validation maps held out of training (sorted)."""
        return sorted(i for ids in self.map_ids["val"].values() for i in ids)

    @property
    def test_map_ids(self) -> list[str]:
        """Ids of the test maps the training data named (the 4x4 test split; sorted)."""
        return sorted(i for ids in self.map_ids["test"].values() for i in ids)

    @property
    def mean_table(self) -> np.ndarray:
        """The table generated with nothing known, at this view's size (a stand-in for the mean table)."""
        return self.sample(1, seed=0)[0]

    @property
    def q_scale(self) -> dict[str, Any]:
        """The Q scaling of the discriminator's input."""
        return {"low": self.q_low, "high": self.q_high, "mapping": "x = 2 * (q - low) / (high - low) - 1"}

    # -------------------------------------------------------------------------------- torch core
    def generate_torch(self, noise: torch.Tensor, knowledge: torch.Tensor, grad_sweeps: int = 0,
                       warm_start: torch.Tensor | None = None) -> torch.Tensor:
        """Tables in Q scale ``[B, S, 4]`` from noise ``[B, noise_channels, n, n]`` and knowledge ``[B, S, 4]``.

        :param warm_start: ``[B, S, 4]`` tables whose values start the value iteration (e.g. the previous
            proposals: a table's row maximum is the planner's value), else zeros. The fixed point is the same;
            only the sweeps to reach it are fewer.
        """
        belief = self.belief(knowledge_image(knowledge.to(torch.float32), self.size), noise)
        value = None
        if warm_start is not None:
            value = warm_start.to(torch.float32).amax(dim=-1).reshape(len(warm_start), self.size, self.size)
        q, _ = self.planner(belief, grad_sweeps, value)
        return image_table(q)

    def logit_torch(self, q: torch.Tensor, knowledge: torch.Tensor) -> torch.Tensor:
        """Discriminator logits of tables ``[..., S, 4]`` (Q scale) under knowledge ``[..., S, 4]``."""
        lead = q.shape[:-2]
        x = 2.0 * (q.to(torch.float32).reshape(-1, self.n_states, N_ACTIONS) - self.q_low) / (self.q_high - self.q_low)
        c = knowledge.to(torch.float32).reshape(-1, self.n_states, N_CODES)
        logit = self.discriminator(table_image(x - 1.0, self.size), knowledge_image(c, self.size))
        return logit.reshape(lead)

    def _noise(self, n: int, gen: torch.Generator) -> torch.Tensor:
        return torch.randn(n, self.noise_channels, self.size, self.size, generator=gen).to(self.device)

    # ---------------------------------------------------------------------------- inference
    def sample(self, n: int, seed: int = 0, knowledge: np.ndarray | None = None) -> np.ndarray:
        """Generate ``n`` tables given knowledge (one mask for all, or one per table; ``None``: nothing known).

        :return: ``[n, S, 4]`` float64 in Q scale.
        """
        n = _positive_int("n", n)
        k = self.knowledge(knowledge, (n,))
        gen = torch.Generator().manual_seed(int(seed))
        out = np.empty((n, self.n_states, N_ACTIONS))
        with torch.no_grad():
            for lo in range(0, n, _CHUNK):
                m = min(_CHUNK, n - lo)
                c = torch.as_tensor(np.ascontiguousarray(k[lo : lo + m]), device=self.device)
                out[lo : lo + m] = self.generate_torch(self._noise(m, gen), c).double().cpu().numpy()
        return out

    def propose(self, knowledge: np.ndarray | None, n_samples: int, seed: int = 0,
                warm_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Best of ``n_samples`` generated tables for each mask, scored by the discriminator.

        :param knowledge: codes ``[R, S]`` (or one-hot ``[R, S, 4]``, or one mask ``[S]``).
        :param n_samples: tables generated per mask.
        :param seed: seed of the noise.
        :param warm_start: ``[R, S, 4]`` each mask's previous proposal, to start the planning from (fewer
            sweeps to the same fixed point, within the planner's tolerance).
        :return: ``(tables [R, S, 4], scores [R])``.
        """
        n_samples = _positive_int("n_samples", n_samples)
        k = check_knowledge(knowledge if knowledge is not None else np.full(self.n_states, UNKNOWN, np.int8),
                            self.n_states).reshape(-1, self.n_states, N_CODES)
        r = len(k)
        gen = torch.Generator().manual_seed(int(seed))
        with torch.no_grad():
            c = torch.as_tensor(np.repeat(k, n_samples, axis=0), device=self.device)
            warm = None
            if warm_start is not None:
                w = self._check_tables(warm_start, "warm-start tables").reshape(-1, self.n_states, N_ACTIONS)
                if len(w) != r:
                    raise ValueError(f"{len(w)} warm-start tables for {r} knowledge masks")
                warm = torch.as_tensor(np.repeat(w, n_samples, axis=0), device=self.device)
            tables = self.generate_torch(self._noise(r * n_samples, gen), c, warm_start=warm)
            scores = torch.sigmoid(self.logit_torch(tables, c)).reshape(r, n_samples)
            best = torch.argmax(scores, dim=1)
            rows = torch.arange(r, device=self.device)
            out = tables.reshape(r, n_samples, self.n_states, N_ACTIONS)[rows, best]
            return out.double().cpu().numpy(), scores[rows, best].double().cpu().numpy()

    def numpy_discriminator(self, knowledge: np.ndarray | None = None) -> _OneTableDiscriminator:
        """The discriminator for one table under fixed knowledge (``score(q)``, ``grad(q, loss)``).

        A convolutional discriminator has no numpy twin: each call is one small torch call.
        """
        return _OneTableDiscriminator(self, self.knowledge(knowledge, ()))

    # -------------------------------------------------------------------------------- training
    def fit(
        self,
        data: Any,
        steps: int = 3000,
        batch_size: int = 64,
        seed: int = 0,
        learning_rate: float = 2e-3,
        betas: tuple[float, float] = (0.5, 0.999),
        grad_sweeps: int = GRAD_SWEEPS,
        max_seconds: float | None = None,
        progress_bar: bool = False,
        command: str | None = None,
        log_dir: str | os.PathLike | None = None,
        log_every: int = 100,
        checkpoint: str | os.PathLike | None = None,
    ) -> GridConditionalGAN:
        """Train on a :class:`~gan_transfer.prior.grid_data.GridTrainingSet` (tables and knowledge masks per size).

        Each step draws one size (uniformly over the set's sizes, so large maps are not drowned by many
        small ones), ``batch_size`` of its maps and a mask of each (simulated exploration, or with
        probability :data:`~gan_transfer.prior.conditional_gan.RANDOM_MASK_SHARE` random reveals, or with
        :data:`~gan_transfer.prior.conditional_gan.EMPTY_MASK_SHARE` nothing known). The loop, its log and the
        checkpoint are :class:`~gan_transfer.prior.trainer.Trainer`'s.

        :param data: the training set.
        :param steps: optimiser steps of each network.
        :param batch_size: real pairs per step.
        :param seed: seed of the weights, the batches, the masks and the noise.
        :param learning_rate: Adam step size of both networks.
        :param betas: Adam betas.
        :param grad_sweeps: value-iteration sweeps backpropagated through.
        :param max_seconds: stop early after this long (recorded; ``None``: run every step).
        :param progress_bar: tqdm bar over steps.
        :param command: the command line that ran this, recorded in the checkpoint.
        :param log_dir: TensorBoard folder for ``prior/<key>`` (the keys of :attr:`history`; ``None``: no
            logging).
        :param log_every: steps between two logged points (the last step is logged too).
        :param checkpoint: save the trained prior at this stem once training has finished (``None``: no file).
        :return: ``self``.
        :raises ValueError: bad settings or data, or a loss that turned NaN or infinite (training diverged).
        """
        from gan_transfer.prior.grid_data import GridTrainingSet

        if not isinstance(data, GridTrainingSet):
            raise ValueError("data must be a GridTrainingSet (gan_transfer.prior.grid_data.build_training_set)")
        steps = _positive_int("steps", steps)
        batch_size = _positive_int("batch_size", batch_size, minimum=2)
        grad_sweeps = _positive_int("grad_sweeps", grad_sweeps)
        if abs(float(data.gamma) - self.gamma) > 1e-12:
            raise ValueError(f"the training tables have gamma {data.gamma}; this prior generates gamma {self.gamma}")
        seed = int(seed)
        self._build(seed)
        self.untrained = False
        self.map_ids = {g: {int(n): sorted(ids) for n, ids in data.ids(g).items()} for g in ID_GROUPS}
        self.dataset_info = data.info()
        dev = self.device
        task = _GridTask(self, data, batch_size, seed, learning_rate, betas, grad_sweeps)
        trainer = Trainer(steps, "step", max_seconds=max_seconds, log_every=log_every, log_dir=log_dir,
                          progress_bar=progress_bar, description="train-any-size-prior", bar_interval=2.0,
                          checkpoint=checkpoint)

        def finish(result: TrainingResult) -> None:
            history, done = result.history, result.units_done
            self.history = history
            tail = max(1, min(200, done))
            self.training_info = {
                "steps": done, "steps_asked": steps, "batch_size": batch_size, "seed": seed,
                "learning_rate": float(learning_rate), "betas": [float(b) for b in betas], "optimizer": "Adam",
                "l1_weight": self.l1_weight, "grad_sweeps": grad_sweeps, "max_seconds": max_seconds,
                "random_mask_share": RANDOM_MASK_SHARE, "empty_mask_share": EMPTY_MASK_SHARE,
                "size_sampling": "uniform over the training sizes",
                "torch_threads": torch.get_num_threads(), "device": str(dev),
                "seconds": round(result.seconds, 2),
                "final_l1_mean_last_steps": float(np.mean(history["l1"][-tail:])) if done else None,
                "learnt_kernel": self.planner.kernel().detach().cpu().reshape(N_ACTIONS, 3, 3).tolist(),
                "command": command,
            }

        trainer.run(task, finish)
        return self

    # ---------------------------------------------------------------------------- persistence
    def metadata(self) -> dict[str, Any]:
        """Everything but the tensors, as a JSON-able dict (what the checkpoint's JSON holds)."""
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "conditional": True,
            "any_size": True,
            "knowledge_codes": list(TILE_CODES),
            "package_version": __version__,
            "n_actions": N_ACTIONS,
            "architecture": {
                "belief_hidden": list(self.belief_hidden),
                "discriminator_hidden": list(self.discriminator_hidden),
                "noise_channels": self.noise_channels,
                "leaky_slope": self.leaky_slope,
                "generator": "belief = conv3x3 stack(one-hot knowledge, border, noise) -> softmax(frozen, hole, "
                             "goal), known tiles kept; Q = value iteration on the belief with a learnt 3x3 kernel",
                "discriminator": "conv3x3 stack(Q in network scale, one-hot knowledge, border) -> mean tile logit",
            },
            "gamma": self.gamma,
            "l1_weight": self.l1_weight,
            "q_scale": self.q_scale,
            "map_id_counts": {g: {str(n): len(ids) for n, ids in sorted(self.map_ids[g].items())} for g in ID_GROUPS},
            "untrained": self.untrained,
            "dataset": _jsonable(self.dataset_info),
            "training": _jsonable(self.training_info),
        }

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """All tensors (weights and the map ids of every group and size), on the CPU."""
        tensors = {f"belief.{k}": v.detach().cpu() for k, v in self.belief.state_dict().items()}
        tensors.update({f"planner.{k}": v.detach().cpu() for k, v in self.planner.state_dict().items()})
        tensors.update({f"discriminator.{k}": v.detach().cpu() for k, v in self.discriminator.state_dict().items()})
        for group in ID_GROUPS:
            for n, ids in self.map_ids[group].items():
                tensors[f"{group}_map_ids_{n}"] = encode_ids(ids)
        return tensors

    @staticmethod
    def _fields(metadata: Any, source: str) -> dict[str, Any]:
        """The constructor's arguments and the map-id counts from checkpoint metadata, each checked."""
        check_format(metadata, FORMAT, FORMAT_VERSION, "any-size conditional Policy GAN", source)
        for field, value in (("conditional", True), ("any_size", True), ("knowledge_codes", list(TILE_CODES)),
                             ("n_actions", N_ACTIONS)):
            constant_field(metadata, field, source, value)
        if "q_scale" in metadata:  # the scale is fixed (sparse-reward values lie in [0, 1]); a stored one must say so
            q_range = q_range_field(metadata, source)
            if q_range != (0.0, 1.0):
                raise ValueError(f"{source}: field 'q_scale' is {list(q_range)}; this format's scale is [0.0, 1.0]")
        text_fields(metadata, source, "package_version", "q_scale.mapping", "architecture.generator",
                    "architecture.discriminator")
        fields: dict[str, Any] = {
            "belief_hidden": widths_field(metadata, "architecture.belief_hidden", source),
            "discriminator_hidden": widths_field(metadata, "architecture.discriminator_hidden", source),
            "noise_channels": int_field(metadata, "architecture.noise_channels", source, 1, 1024),
            "leaky_slope": float_field(metadata, "architecture.leaky_slope", source),
            "gamma": float_field(metadata, "gamma", source, 0.0, 1.0),
            "l1_weight": float_field(metadata, "l1_weight", source, 0.0),
        }
        if not 0.0 < fields["gamma"] < 1.0:
            raise ValueError(f"{source}: field 'gamma' is {fields['gamma']}; expected a discount in (0, 1)")
        b_in = N_CODES + N_BORDER + fields["noise_channels"]
        check_params(conv_params([b_in, *fields["belief_hidden"], N_KINDS]), "architecture.belief_hidden", source,
                     what="belief network")
        check_params(conv_params([N_ACTIONS + N_CODES + N_BORDER, *fields["discriminator_hidden"], 1]),
                     "architecture.discriminator_hidden", source, what="discriminator")
        counts = get_field(metadata, "map_id_counts", source)
        if not isinstance(counts, dict) or set(counts) != set(ID_GROUPS):
            raise ValueError(f"{source}: field 'map_id_counts' must map each of {list(ID_GROUPS)} to counts by size")
        checked: dict[str, dict[int, int]] = {}
        total = 0
        for group in ID_GROUPS:
            per = counts[group]
            if not isinstance(per, dict) or len(per) > MAX_MAP_SIZE:
                raise ValueError(f"{source}: field 'map_id_counts.{group}' must map sizes to counts")
            checked[group] = {}
            for key, value in per.items():
                if not (isinstance(key, str) and key.isdigit() and 2 <= int(key) <= MAX_MAP_SIZE):
                    raise ValueError(f"{source}: field 'map_id_counts.{group}' has size {key!r}; expected "
                                     f"2..{MAX_MAP_SIZE}")
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"{source}: field 'map_id_counts.{group}.{key}' is {value!r}; expected a "
                                     "count >= 1")
                total += value * int(key) ** 2
                checked[group][int(key)] = value
        if total > MAX_MAP_ID_BYTES:
            raise ValueError(f"{source}: field 'map_id_counts' declares {total:,} bytes of map ids, over the "
                             f"{MAX_MAP_ID_BYTES:,}-byte cap")
        fields["map_id_counts"] = checked
        return fields

    @staticmethod
    def _layout(fields: dict[str, Any]) -> TensorLayout:
        """The tensors a prior of these (checked) fields saves."""
        specs: dict[str, tuple[str, tuple[int, ...]]] = {}
        for net, channels in (
            ("belief.net", [N_CODES + N_BORDER + fields["noise_channels"], *fields["belief_hidden"], N_KINDS]),
            ("discriminator.net", [N_ACTIONS + N_CODES + N_BORDER, *fields["discriminator_hidden"], 1]),
        ):
            for i in range(len(channels) - 1):  # Sequential: Conv2d, LeakyReLU, ..., Conv2d
                specs[f"{net}.{2 * i}.weight"] = ("F32", (channels[i + 1], channels[i], 3, 3))
                specs[f"{net}.{2 * i}.bias"] = ("F32", (channels[i + 1],))
        specs["planner.kernel_logits"] = ("F32", (N_ACTIONS, 9))
        for group, per in fields["map_id_counts"].items():
            for n, count in per.items():
                specs[f"{group}_map_ids_{n}"] = ("U8", (count, n * n))
        return TensorLayout(specs)

    @classmethod
    def from_tensors(
        cls,
        tensors: dict[str, torch.Tensor],
        metadata: dict[str, Any],
        device: str | torch.device = "cpu",
        source: str = "prior metadata",
        size: int = 4,
    ) -> GridConditionalGAN:
        """Rebuild a prior from :meth:`to_tensors` and :meth:`metadata`, every field, name and shape checked first.

        :param size: the side the returned object answers for.
        """
        fields = cls._fields(metadata, source)
        check_layout(cls._layout(fields), tensor_specs(tensors), source)
        for name, t in tensors.items():
            if t.is_floating_point() and not torch.all(torch.isfinite(t)):
                raise ValueError(f"{source}: tensor {name!r} contains NaN or infinite values")
        counts = fields.pop("map_id_counts")
        prior = cls(size=size, **fields, device=device)
        for net, prefix in ((prior.belief, "belief."), (prior.planner, "planner."),
                            (prior.discriminator, "discriminator.")):
            net.load_state_dict({k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}, strict=True)
        prior.map_ids = {g: {n: decode_ids(tensors[f"{g}_map_ids_{n}"], f"{source}: tensor '{g}_map_ids_{n}'")
                             for n in counts[g]} for g in ID_GROUPS}
        prior.dataset_info = optional_dict(metadata, "dataset", source)
        prior.training_info = optional_dict(metadata, "training", source)
        prior.untrained = optional_bool(metadata, "untrained", source)
        recorded = prior.dataset_info.get("train_ids_sha256")
        if recorded is not None and recorded != ids_sha256(prior.train_map_ids):
            raise ValueError(f"{source}: the stored training map ids do not match the metadata's train_ids_sha256")
        return prior

    def __repr__(self) -> str:
        state = "untrained" if self.untrained else f"trained on sizes {self.sizes_trained}"
        return f"GridConditionalGAN(size={self.size}, {state}, gamma={self.gamma})"


class _OneTableDiscriminator:
    """``score(q)`` and ``grad(q, loss)`` of one table ``[S, 4]`` under fixed knowledge (torch underneath)."""

    def __init__(self, prior: GridConditionalGAN, knowledge: np.ndarray) -> None:
        self.prior = prior
        self.knowledge = torch.as_tensor(knowledge[None], device=prior.device)

    def score(self, q: np.ndarray) -> float:
        with torch.no_grad():
            t = torch.as_tensor(np.asarray(q, dtype=np.float32)[None], device=self.prior.device)
            return float(torch.sigmoid(self.prior.logit_torch(t, self.knowledge))[0])

    def grad(self, q: np.ndarray, loss: str = "squared") -> np.ndarray:
        t = torch.as_tensor(np.asarray(q, dtype=np.float32)[None], device=self.prior.device)
        return self.prior.grad_torch(t, self.knowledge, loss)[0].double().cpu().numpy()


def default_grid_path() -> Path:
    """Stem of the shipped any-size conditional prior inside the installed package."""
    return Path(str(importlib.resources.files("gan_transfer.prior").joinpath("pretrained", GRID_NAME)))


def load_grid_prior(
    path: str | os.PathLike = "conditional", expected_n_states: int | None = None, device: str | torch.device = "cpu"
) -> GridConditionalGAN:
    """Load an any-size conditional prior (``"conditional"``: the shipped one), checked before any allocation.

    :param path: ``"conditional"``, a checkpoint stem, either of its files, or a folder holding one checkpoint.
    :param expected_n_states: the env's states: the returned view answers for that side.
    :param device: torch device of the networks.
    :return: the prior (a view of ``expected_n_states``'s side, else 4x4); nothing is unpickled.
    """
    shipped = isinstance(path, str) and path == "conditional"
    stem = default_grid_path() if shipped else Path(path)
    if shipped and not checkpoint_paths(stem)[0].is_file():
        raise FileNotFoundError(f"the shipped any-size conditional prior is missing from the installation ({stem})")
    if stem.is_dir():
        stem = find_checkpoint(stem, what="any-size conditional prior")
    tensors, metadata = load_checkpoint(stem, GridConditionalGAN.tensor_layout)
    size = 4 if expected_n_states is None else _side(expected_n_states)
    return GridConditionalGAN.from_tensors(tensors, metadata, device=device, source=str(checkpoint_paths(stem)[1]),
                                           size=size)


def fit_size(prior: Any, n_states: int) -> Any:
    """``prior`` answering for a map of ``n_states`` states: an any-size prior's view of that side, else ``prior``."""
    if getattr(prior, "any_size", False):
        return prior.at_size(_side(n_states))
    return prior
