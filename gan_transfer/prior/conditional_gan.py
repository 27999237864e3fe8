"""An experience-conditioned Policy GAN: tables generated and scored given what the agent knows of its map.

Both networks read the agent's knowledge of every tile, one-hot ``[n_states, 4]`` in the order frozen,
hole, goal, unknown (:mod:`gan_transfer.agents.knowledge`). The generator maps ``(z, knowledge)`` to a
Q-table; the discriminator scores ``(Q, knowledge)`` pairs. Training (a conditional GAN with an L1
term, as pix2pix): real pairs are a training map's table with a knowledge mask of that map; fakes are
generated tables with the same mask, plus *mismatched* pairs (another training map's table under a
mask that this other map contradicts), so that the discriminator's score says whether a table fits
what is known. The generator's loss adds ``l1_weight * |G(z, c) - Q|`` toward the table of the map
the mask came from, which keeps the proposals close to the solved table of a map consistent with the
knowledge.

Knowledge masks are drawn the way an exploring agent reveals tiles: epsilon-greedy episodes (random,
or greedy on the map's own table with a random epsilon) on the training map with the exact model's
outcomes, stopped after a log-uniform number of timesteps, tiles revealed by the agent's own
:class:`~gan_transfer.envs.knowledge.KnowledgeTracker`; and random masks (each tile revealed with a
random probability). With nothing known (every tile unknown) the prior is an unconditional one.

The checkpoint is the package's safetensors + JSON pair (:mod:`gan_transfer.prior.checkpoint`); its
JSON says ``"conditional": true`` and its ``format`` is :data:`FORMAT`. :func:`load_any_prior` loads a
conditional or an unconditional checkpoint by what its JSON says.
"""

from __future__ import annotations

import importlib.resources
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from gan_transfer.envs.knowledge import (
    N_CODES,
    TILE_CODES,
    UNKNOWN,
    KnowledgeTracker,
    check_knowledge,
)
from gan_transfer.envs.model import build_model
from gan_transfer.prior.base import _jsonable, data_sha256, dataset_family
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
from gan_transfer.prior.defaults import (
    CONDITIONAL_DISCRIMINATOR_HIDDEN,
    CONDITIONAL_GENERATOR_HIDDEN,
    CONDITIONAL_Z_DIM,
)
from gan_transfer.prior.limits import (
    MAX_NETWORK_PARAMS,
    check_params,
    constant_field,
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
from gan_transfer.prior.policy_gan import NumpyDiscriminator
from gan_transfer.prior.trainer import Trainer, TrainingResult, TrainingTask
from gan_transfer.version import __version__

FORMAT = "gan_transfer.conditional_policy_gan"
FORMAT_VERSION = 1
N_ACTIONS = 4
CONDITIONAL_NAME = "conditional_4x4"
GENERATOR_HIDDEN = CONDITIONAL_GENERATOR_HIDDEN
DISCRIMINATOR_HIDDEN = CONDITIONAL_DISCRIMINATOR_HIDDEN
Z_DIM = CONDITIONAL_Z_DIM
LEAKY_SLOPE = 0.2
#: Share of training masks drawn at random (each tile revealed with a random probability); the rest
#: come from simulated exploration.
RANDOM_MASK_SHARE = 0.3
#: Share of masks with nothing known at all (not even the assumed goal): the unconditional case.
EMPTY_MASK_SHARE = 0.05
_CHUNK = 16_384


def _positive_int(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} is {value!r}; expected an integer >= {minimum}")
    return int(value)


def _mlp(sizes: Sequence[int], slope: float, generator: torch.Generator) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        lin = nn.Linear(sizes[i], sizes[i + 1])
        nn.init.xavier_uniform_(lin.weight, generator=generator)
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if i < len(sizes) - 2:
            layers.append(nn.LeakyReLU(slope))
    return nn.Sequential(*layers)


def true_codes(maps: Sequence[Sequence[str]]) -> np.ndarray:
    """Tile codes a fully informed agent would hold: ``[n_maps, n_states]`` (S and F frozen, H hole, G goal)."""
    letters = np.array([list("".join(m)) for m in maps])
    return np.where(letters == "H", 1, np.where(letters == "G", 2, 0)).astype(np.int8)


def simulate_knowledge(
    maps: Sequence[Sequence[str]],
    q_tables: np.ndarray,
    per_map: int,
    seed: int,
    max_timesteps: int = 5000,
    assume_goal: bool = True,
    max_steps: int = 100,
) -> tuple[np.ndarray, np.ndarray]:
    """Knowledge masks of exploring agents: ``per_map`` simulated agents on every map.

    Each agent acts epsilon-greedily (half of them uniformly at random, half greedy on the map's own
    table with epsilon uniform in [0.05, 1]) for a log-uniform number of timesteps in
    ``[0, max_timesteps]``, on the exact model's outcomes, and learns tiles with the
    :class:`~gan_transfer.envs.knowledge.KnowledgeTracker` (the rules an agent uses).

    :param maps: the maps.
    :param q_tables: ``[n_maps, n_states, 4]`` their tables (the greedy half's policy).
    :param per_map: agents per map.
    :param seed: seed of every draw.
    :param max_timesteps: the longest exploration.
    :param assume_goal: the tracker's goal assumption.
    :param max_steps: episode step limit.
    :return: ``(codes [n_maps * per_map, n_states] int8, map_index [n_maps * per_map])``.
    """
    per_map = _positive_int("per_map", per_map)
    model = build_model(maps)
    q = np.asarray(q_tables, dtype=np.float64)
    if q.shape != (model.n_maps, model.n_states, N_ACTIONS):
        raise ValueError(f"q_tables have shape {q.shape}; expected {(model.n_maps, model.n_states, N_ACTIONS)}")
    rng = np.random.default_rng([int(seed), 4242])
    n = model.n_maps * per_map
    m_idx = np.repeat(np.arange(model.n_maps), per_map)
    eps = np.where(rng.random(n) < 0.5, 1.0, rng.uniform(0.05, 1.0, n))
    budget = np.floor(np.exp(rng.uniform(0.0, np.log(max_timesteps + 1.0), n))).astype(np.int64) - 1
    tracker = KnowledgeTracker(model.n_states, n, assume_goal=assume_goal, start=None)
    tracker.codes[np.arange(n), model.start[m_idx]] = 0
    state = model.start[m_idx].copy()
    ep_t = np.zeros(n, dtype=np.int64)
    greedy_pol = np.argmax(q, axis=-1)[m_idx]  # [n, S]
    for t in range(int(budget.max(initial=0))):
        act = np.flatnonzero(budget > t)
        if act.size == 0:
            break
        s, m = state[act], m_idx[act]
        a = np.where(rng.random(act.size) < eps[act], rng.integers(0, N_ACTIONS, act.size), greedy_pol[act, s])
        nxt = model.outcomes[m, s, a, rng.integers(0, 3, act.size)]
        term = model.terminal[m, nxt]
        tracker.observe(s, nxt, model.goal[m, nxt].astype(np.float64), term, runs=act)
        ep_t[act] += 1
        ended = term | (ep_t[act] >= max_steps)
        nxt = np.where(ended, model.start[m], nxt)
        ep_t[act[ended]] = 0
        state[act] = nxt
    return tracker.codes.copy(), m_idx


def random_knowledge(truth: np.ndarray, rng: np.random.Generator, assume_goal: bool = True) -> np.ndarray:
    """Random masks: each tile of each map's true codes revealed with a per-mask probability uniform in [0, 1].

    :param truth: ``[n, n_states]`` true codes.
    :return: ``[n, n_states]`` codes (unrevealed tiles unknown; the start frozen, the goal known if assumed).
    """
    n, s = truth.shape
    p = rng.random((n, 1))
    codes = np.where(rng.random((n, s)) < p, truth, UNKNOWN).astype(np.int8)
    codes[:, 0] = 0
    if assume_goal:
        codes[:, s - 1] = 2
    return codes


def _consistent(codes: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Whether each map's true codes agree with each mask on every known tile: ``[n]`` bool."""
    known = codes != UNKNOWN
    return np.all(~known | (codes == truth), axis=-1)


def _check_selection_record(training: dict[str, Any], source: str) -> None:
    """A remade prior's ``training.selection_record`` (a path relative to the repository root, at most 1,000
    characters, no ``..``) and ``training.selection_record_sha256`` (64 hex digits): both or neither."""
    keys = ("selection_record", "selection_record_sha256")
    present = [k for k in keys if training.get(k) is not None]
    if not present:
        return
    if len(present) == 1:
        missing = next(k for k in keys if k not in present)
        raise ValueError(f"{source}: field 'training.{missing}' is missing (a selection record is named with its "
                         "sha256)")
    path, digest = training["selection_record"], training["selection_record_sha256"]
    if (not isinstance(path, str) or not path or len(path) > 1000 or path.startswith(("/", "\\"))
            or ".." in path.replace("\\", "/").split("/")):
        raise ValueError(f"{source}: field 'training.selection_record' is {path!r:.80}; expected a relative path "
                         "of a file in the repository")
    if not isinstance(digest, str) or len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
        raise ValueError(f"{source}: field 'training.selection_record_sha256' is {digest!r:.80}; expected 64 "
                         "lower-case hex digits")


class _ConditionalTask(TrainingTask):
    """The conditional Policy GAN's part of the training loop: an epoch of shuffled maps, a mask for each.

    Each step draws every map's mask (simulated, random or empty) and a mismatched map from ``rng`` (the
    generator that drew the validation split), and the noise from a torch generator seeded ``seed + 1``.
    """

    label = "conditional Policy GAN"
    keys = ("d_loss", "g_loss", "l1", "d_real", "d_fake", "d_mismatch")
    loss_keys = ("d_loss", "g_loss", "l1")

    def __init__(self, prior: ConditionalPolicyGAN, real_all: torch.Tensor, pool: np.ndarray, truth: np.ndarray,
                 rng: np.random.Generator, batch_size: int, seed: int, learning_rate: float,
                 betas: tuple[float, float], assume_goal: bool) -> None:
        super().__init__(prior)
        self.real_all, self.pool, self.truth, self.rng = real_all, pool, truth, rng
        self.batch_size, self.assume_goal = batch_size, assume_goal
        self.eye = torch.eye(N_CODES)
        self.gen = torch.Generator().manual_seed(seed + 1)
        self.G, self.D = prior.generator, prior.discriminator
        self.opt_g = torch.optim.Adam(self.G.parameters(), lr=learning_rate, betas=tuple(betas))
        self.opt_d = torch.optim.Adam(self.D.parameters(), lr=learning_rate, betas=tuple(betas))
        self.n = len(real_all)
        self.starts = [s for s in range(0, self.n, batch_size) if min(batch_size, self.n - s) >= 2]

    def modules(self) -> Sequence[nn.Module]:
        return (self.G, self.D)

    def batches(self) -> Iterator[np.ndarray]:
        order = self.rng.permutation(self.n)
        for s in self.starts:
            yield order[s : s + self.batch_size]

    def step(self, idx: np.ndarray) -> list[float]:
        prior, rng, dev, G, D = self.prior, self.rng, self.prior.device, self.G, self.D
        bce = nn.functional.binary_cross_entropy_with_logits
        real_all, truth = self.real_all, self.truth
        b = len(idx)
        codes = self.pool[idx, rng.integers(0, self.pool.shape[1], b)]
        rand = rng.random(b) < RANDOM_MASK_SHARE
        if rand.any():
            codes[rand] = random_knowledge(truth[idx[rand]], rng, self.assume_goal)
        empty = rng.random(b) < EMPTY_MASK_SHARE
        codes[empty] = UNKNOWN
        other = rng.integers(0, self.n, b)
        mismatch = ~_consistent(codes, truth[other])
        c = self.eye[torch.from_numpy(codes.astype(np.int64))].reshape(b, -1).to(dev)
        real = real_all[torch.from_numpy(idx)]
        fake = G(torch.cat([torch.randn(b, prior.z_dim, generator=self.gen).to(dev), c], dim=1))
        fake = torch.tanh(fake)
        logit_real = D(torch.cat([real, c], 1)).squeeze(-1)
        logit_fake = D(torch.cat([fake.detach(), c], 1)).squeeze(-1)
        d_loss = bce(logit_real, torch.ones(b, device=dev)) + bce(logit_fake, torch.zeros(b, device=dev))
        mm = torch.from_numpy(np.flatnonzero(mismatch))
        logit_mm = None
        if len(mm):
            logit_mm = D(torch.cat([real_all[torch.from_numpy(other[mismatch])], c[mm]], 1)).squeeze(-1)
            d_loss = d_loss + 0.5 * bce(logit_mm, torch.zeros(len(mm), device=dev))
        self.opt_d.zero_grad(set_to_none=True)
        d_loss.backward()
        self.opt_d.step()
        D.requires_grad_(False)
        adv = bce(D(torch.cat([fake, c], 1)).squeeze(-1), torch.ones(b, device=dev))
        l1 = (fake - real).abs().mean()
        g_loss = adv + prior.l1_weight * l1
        self.opt_g.zero_grad(set_to_none=True)
        g_loss.backward()
        self.opt_g.step()
        D.requires_grad_(True)
        with torch.no_grad():
            pm = torch.sigmoid(logit_mm).mean().item() if logit_mm is not None else float("nan")
            return [d_loss.item(), adv.item(), l1.item() * prior._mid_half[1], torch.sigmoid(logit_real).mean().item(),
                    torch.sigmoid(logit_fake).mean().item(), pm]

    def postfix(self, record: dict[str, float]) -> dict[str, str]:
        return {"d_real": f"{record['d_real']:.3f}", "d_fake": f"{record['d_fake']:.3f}", "l1": f"{record['l1']:.4f}"}


class ConditionalPolicyGAN(ConditionalTablePrior):
    """A GAN over Q-tables conditioned on tile knowledge ``[n_states, 4]`` (frozen, hole, goal, unknown).

    :param size: side of the maps.
    :param generator_hidden: hidden layer sizes of the generator (input ``z_dim + 4 * n_states``).
    :param discriminator_hidden: hidden layer sizes of the discriminator (input ``8 * n_states``).
    :param z_dim: size of the generator's noise.
    :param leaky_slope: LeakyReLU negative slope.
    :param q_range: ``(low, high)``, the Q values mapped to the networks' -1 and +1 (default the identity).
    :param l1_weight: weight of the generator's L1 term toward the table of the mask's map.
    :param seed: seed of the initial weights (``fit`` re-initialises from its own seed).
    :param device: torch device.
    """

    _stem_prefix = "conditional"

    def __init__(
        self,
        size: int = 4,
        generator_hidden: Sequence[int] = GENERATOR_HIDDEN,
        discriminator_hidden: Sequence[int] = DISCRIMINATOR_HIDDEN,
        z_dim: int = Z_DIM,
        leaky_slope: float = LEAKY_SLOPE,
        q_range: tuple[float, float] = (-1.0, 1.0),
        l1_weight: float = 100.0,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.size = _positive_int("size", size, minimum=2)
        self.n_states = self.size * self.size
        self.generator_hidden = tuple(_positive_int("generator hidden size", h) for h in generator_hidden)
        self.discriminator_hidden = tuple(_positive_int("discriminator hidden size", h) for h in discriminator_hidden)
        if not self.generator_hidden or not self.discriminator_hidden:
            raise ValueError("hidden layer lists must not be empty")
        self.z_dim = _positive_int("z_dim", z_dim)
        self.leaky_slope = float(leaky_slope)
        low, high = float(q_range[0]), float(q_range[1])
        if not (np.isfinite(low) and np.isfinite(high) and high > low):
            raise ValueError(f"q_range is ({low}, {high}); expected finite low < high")
        self.q_low, self.q_high = low, high
        if not (float(l1_weight) >= 0.0):
            raise ValueError(f"l1_weight is {l1_weight}; expected a value >= 0")
        self.l1_weight = float(l1_weight)
        self.device = torch.device(device)
        self._build(int(seed))
        self.mean_table = np.zeros((self.n_states, N_ACTIONS))
        self.train_map_ids: list[str] = []
        self.test_map_ids: list[str] = []
        self.val_map_ids: list[str] = []
        self.dataset_info: dict[str, Any] = {}
        self.training_info: dict[str, Any] = {}
        self.untrained = True
        self.history: dict[str, list[float]] = {}

    # ----------------------------------------------------------------------------------- set-up
    def _build(self, seed: int) -> None:
        gen = torch.Generator().manual_seed(seed)
        s4 = self.n_states * N_ACTIONS
        self.generator = _mlp([self.z_dim + s4, *self.generator_hidden, s4], self.leaky_slope, gen).to(self.device)
        self.discriminator = _mlp([2 * s4, *self.discriminator_hidden, 1], self.leaky_slope, gen).to(self.device)
        self.generator.eval()
        self.discriminator.eval()

    @property
    def _mid_half(self) -> tuple[float, float]:
        return 0.5 * (self.q_high + self.q_low), 0.5 * (self.q_high - self.q_low)

    @property
    def q_scale(self) -> dict[str, Any]:
        """The stored Q scaling (as :attr:`PolicyGAN.q_scale`)."""
        return {"low": self.q_low, "high": self.q_high, "mapping": "x = 2 * (q - low) / (high - low) - 1"}

    # -------------------------------------------------------------------------------- torch core
    def generate_torch(self, z: torch.Tensor, knowledge: torch.Tensor) -> torch.Tensor:
        """Tables in Q scale ``[n, S, 4]`` from noise ``[n, z_dim]`` and one-hot knowledge ``[n, S, 4]``."""
        mid, half = self._mid_half
        x = torch.tanh(self.generator(torch.cat([z, knowledge.reshape(len(z), -1)], dim=1)))
        return (x * half + mid).reshape(-1, self.n_states, N_ACTIONS)

    def logit_torch(self, q: torch.Tensor, knowledge: torch.Tensor) -> torch.Tensor:
        """Discriminator logits of tables ``[..., S, 4]`` (Q scale) under knowledge ``[..., S, 4]``."""
        mid, half = self._mid_half
        lead = q.shape[:-2]
        x = ((q.to(torch.float32) - mid) / half).reshape(-1, self.n_states * N_ACTIONS)
        c = knowledge.to(torch.float32).reshape(-1, self.n_states * N_CODES)
        return self.discriminator(torch.cat([x, c], dim=1)).reshape(lead)

    # ---------------------------------------------------------------------------- inference
    def sample(self, n: int, seed: int = 0, knowledge: np.ndarray | None = None) -> np.ndarray:
        """Generate ``n`` tables given knowledge (one mask for all, or one per table; ``None``: nothing known).

        :param n: number of tables.
        :param seed: seed of the noise (drawn on the CPU).
        :param knowledge: codes ``[S]`` / ``[n, S]`` or one-hot ``[S, 4]`` / ``[n, S, 4]``.
        :return: ``[n, S, 4]`` float64 in Q scale.
        """
        n = _positive_int("n", n)
        k = self.knowledge(knowledge, (n,))
        gen = torch.Generator().manual_seed(int(seed))
        out = np.empty((n, self.n_states, N_ACTIONS))
        with torch.no_grad():
            for lo in range(0, n, _CHUNK):
                m = min(_CHUNK, n - lo)
                z = torch.randn(m, self.z_dim, generator=gen).to(self.device)
                c = torch.as_tensor(np.ascontiguousarray(k[lo : lo + m]), device=self.device)
                out[lo : lo + m] = self.generate_torch(z, c).double().cpu().numpy()
        return out

    def propose(self, knowledge: np.ndarray | None, n_samples: int, seed: int = 0,
                warm_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Best of ``n_samples`` generated tables for each mask, scored by the conditional discriminator.

        :param knowledge: codes ``[R, S]`` (or one-hot ``[R, S, 4]``, or one mask ``[S]``).
        :param n_samples: tables generated per mask.
        :param seed: seed of the noise.
        :param warm_start: the masks' previous proposals; unused (this generator does not plan), taken so that
            every conditional prior answers the same call.
        :return: ``(tables [R, S, 4], scores [R])``.
        """
        n_samples = _positive_int("n_samples", n_samples)
        k = check_knowledge(knowledge if knowledge is not None else np.full(self.n_states, UNKNOWN), self.n_states)
        k = k.reshape(-1, self.n_states, N_CODES)
        r = len(k)
        kk = np.repeat(k, n_samples, axis=0)
        gen = torch.Generator().manual_seed(int(seed))
        with torch.no_grad():
            z = torch.randn(r * n_samples, self.z_dim, generator=gen).to(self.device)
            c = torch.as_tensor(kk, device=self.device)
            tables = self.generate_torch(z, c)
            scores = torch.sigmoid(self.logit_torch(tables, c)).reshape(r, n_samples)
            best = torch.argmax(scores, dim=1)  # first index among ties
            rows = torch.arange(r, device=self.device)
            out = tables.reshape(r, n_samples, self.n_states, N_ACTIONS)[rows, best]
            return out.double().cpu().numpy(), scores[rows, best].double().cpu().numpy()

    def numpy_discriminator(self, knowledge: np.ndarray | None = None) -> NumpyDiscriminator:
        """A numpy discriminator for one table under fixed knowledge (the knowledge folded into the first bias).

        :param knowledge: codes ``[S]`` or one-hot ``[S, 4]`` (``None``: nothing known).
        """
        k = self.knowledge(knowledge, ()).reshape(-1).astype(np.float64)
        lins = [m for m in self.discriminator if isinstance(m, nn.Linear)]
        weights = [(m.weight.detach().cpu().double().numpy(), m.bias.detach().cpu().double().numpy()) for m in lins]
        s4 = self.n_states * N_ACTIONS
        w0, b0 = weights[0]
        weights[0] = (w0[:, :s4], b0 + w0[:, s4:] @ k)
        return NumpyDiscriminator(weights, self.leaky_slope, self.q_low, self.q_high, self.n_states)

    # -------------------------------------------------------------------------------- training
    def fit(
        self,
        data: Any,
        epochs: int = 300,
        batch_size: int = 256,
        seed: int = 0,
        val_fraction: float = 0.1,
        masks_per_map: int = 16,
        max_explore_timesteps: int = 5000,
        assume_goal: bool = True,
        learning_rate: float = 1e-3,
        betas: tuple[float, float] = (0.5, 0.999),
        progress_bar: bool = False,
        command: str | None = None,
        max_seconds: float | None = None,
        log_dir: str | os.PathLike | None = None,
        checkpoint: str | os.PathLike | None = None,
    ) -> ConditionalPolicyGAN:
        """Train on a dataset's train split, minus a validation split carved from it (never the test maps).

        The loop, its log and the checkpoint are :class:`~gan_transfer.prior.trainer.Trainer`'s.

        :param data: a ``Dataset`` (``load_dataset``).
        :param epochs: passes over the fitted maps (one mask per map per pass).
        :param batch_size: real pairs per step.
        :param seed: seed of the weights, the validation split, the masks and the noise.
        :param val_fraction: share of the train maps held out for validation (recorded in the checkpoint).
        :param masks_per_map: simulated exploration masks per map (a random mask is drawn instead with
            probability :data:`RANDOM_MASK_SHARE`).
        :param max_explore_timesteps: longest simulated exploration.
        :param assume_goal: masks know the goal (bottom-right) as the agents' tracker does.
        :param learning_rate: Adam step size of both networks.
        :param betas: Adam betas.
        :param progress_bar: tqdm bar over epochs.
        :param command: the command line that ran this, recorded in the checkpoint.
        :param max_seconds: stop before the next epoch after this long (``None``: every epoch; when set,
            ``training_info`` records it and the epochs done).
        :param log_dir: TensorBoard folder for ``prior/<key>`` per epoch (the keys of :attr:`history`;
            ``None``: no logging).
        :param checkpoint: save the trained prior at this stem once training has finished (``None``: no file).
        :return: ``self``.
        :raises ValueError: bad settings or data, or a loss that turned NaN or infinite (training diverged).
        """
        epochs = _positive_int("epochs", epochs)
        batch_size = _positive_int("batch_size", batch_size, minimum=2)
        masks_per_map = _positive_int("masks_per_map", masks_per_map)
        if not 0.0 <= float(val_fraction) < 1.0:
            raise ValueError(f"val_fraction is {val_fraction}; expected a value in [0, 1)")
        if not (hasattr(data, "q_tables") and hasattr(data, "train_idx")):
            raise ValueError("data must be a Dataset (gan_transfer.dataset.load_dataset)")
        seed = int(seed)
        tables = self._check_tables(data.q_tables)
        if tables.shape[1] != self.n_states:
            raise ValueError(f"the dataset's maps have {tables.shape[1]} states; this prior is for {self.n_states}")
        ids = [str(i) for i in data.map_ids]
        train_idx = np.asarray(data.train_idx)
        rng = np.random.default_rng([seed, 101])
        perm = rng.permutation(len(train_idx))
        n_val = int(round(float(val_fraction) * len(train_idx)))
        val_idx, fit_idx = np.sort(train_idx[perm[:n_val]]), np.sort(train_idx[perm[n_val:]])
        if len(fit_idx) < 2:
            raise ValueError(f"need at least 2 maps to fit, got {len(fit_idx)}")
        train = tables[fit_idx]
        if train.min() < self.q_low or train.max() > self.q_high:
            raise ValueError(f"train tables span [{train.min():.4g}, {train.max():.4g}], outside q_range "
                             f"[{self.q_low}, {self.q_high}]")
        maps = [data.maps[i] for i in fit_idx]
        truth = true_codes(maps)
        t_sim = time.perf_counter()
        pool, pool_map = simulate_knowledge(maps, train, masks_per_map, seed, max_explore_timesteps, assume_goal)
        sim_seconds = time.perf_counter() - t_sim
        pool = pool.reshape(len(fit_idx), masks_per_map, self.n_states)
        self.train_map_ids = sorted(ids[i] for i in fit_idx)
        self.val_map_ids = sorted(ids[i] for i in val_idx)
        self.test_map_ids = sorted(ids[i] for i in np.asarray(data.test_idx))
        self.mean_table = train.mean(axis=0)
        config = dict(getattr(data, "config", {}) or {})
        self.dataset_info = {
            "solver": config.get("solver"), "reward": config.get("reward"), "gamma": config.get("gamma"),
            "seed": config.get("seed"), "split_seed": config.get("split_seed"),
            "data_sha256": data_sha256(tables, ids),
            "data_sha256_of": "float64 q_tables bytes, then the map ids joined by newlines",
            "n_maps": len(ids), "n_train": int(len(fit_idx)), "n_val": int(len(val_idx)),
            "n_test": int(len(data.test_idx)),
            "train_ids_sha256": ids_sha256(self.train_map_ids), "val_ids_sha256": ids_sha256(self.val_map_ids),
            "test_ids_sha256": ids_sha256(self.test_map_ids),
            "path": None if getattr(data, "path", None) is None else str(data.path),
        }
        if dataset_family(data) is not None:  # a family's dataset: its identity (FrozenLake's priors: none, as ever)
            self.dataset_info["family"] = dataset_family(data)
        self._build(seed)
        self.untrained = False
        dev = self.device
        mid, half = self._mid_half
        real_all = torch.as_tensor((train - mid) / half, dtype=torch.float32).reshape(len(train), -1).to(dev)
        task = _ConditionalTask(self, real_all, pool, truth, rng, batch_size, seed, learning_rate, betas, assume_goal)
        trainer = Trainer(epochs, "epoch", max_seconds=max_seconds, log_dir=log_dir, progress_bar=progress_bar,
                          description="train-conditional-prior", checkpoint=checkpoint)

        def finish(result: TrainingResult) -> None:
            history = result.history
            self.history = history
            self.training_info = {
                "epochs": epochs, "batch_size": batch_size, "seed": seed, "learning_rate": float(learning_rate),
                "betas": [float(b) for b in betas], "optimizer": "Adam", "l1_weight": self.l1_weight,
                "val_fraction": float(val_fraction), "masks_per_map": masks_per_map,
                "max_explore_timesteps": int(max_explore_timesteps), "assume_goal": bool(assume_goal),
                "random_mask_share": RANDOM_MASK_SHARE, "empty_mask_share": EMPTY_MASK_SHARE,
                "mask_simulation_seconds": round(sim_seconds, 2), "steps_per_epoch": len(task.starts),
                "torch_threads": torch.get_num_threads(), "device": str(dev),
                "seconds": round(result.seconds, 2),
                "final": {k: (v[-1] if v and np.isfinite(v[-1]) else None) for k, v in history.items()},
                "command": command,
            }
            if max_seconds is not None:
                self.training_info.update(max_seconds=float(max_seconds), epochs_done=result.units_done)

        trainer.run(task, finish)
        return self

    # ---------------------------------------------------------------------------- persistence
    def metadata(self) -> dict[str, Any]:
        """Everything but the tensors, as a JSON-able dict (what the checkpoint's JSON holds)."""
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "conditional": True,
            "knowledge_codes": list(TILE_CODES),
            "package_version": __version__,
            "size": self.size,
            "n_states": self.n_states,
            "n_actions": N_ACTIONS,
            "architecture": {
                "generator_hidden": list(self.generator_hidden),
                "discriminator_hidden": list(self.discriminator_hidden),
                "z_dim": self.z_dim,
                "leaky_slope": self.leaky_slope,
                "generator_input": "concat(z, one-hot knowledge flattened)",
                "discriminator_input": "concat(Q in network scale flattened, one-hot knowledge flattened)",
            },
            "l1_weight": self.l1_weight,
            "q_scale": self.q_scale,
            "untrained": self.untrained,
            "dataset": _jsonable(self.dataset_info),
            "training": _jsonable(self.training_info),
        }

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """All tensors (weights, mean table, map ids of the fit, validation and test splits), on the CPU."""
        tensors = {f"generator.{k}": v.detach().cpu() for k, v in self.generator.state_dict().items()}
        tensors.update({f"discriminator.{k}": v.detach().cpu() for k, v in self.discriminator.state_dict().items()})
        tensors["mean_table"] = torch.from_numpy(np.ascontiguousarray(self.mean_table, dtype=np.float64))
        tensors["train_map_ids"] = encode_ids(self.train_map_ids)
        tensors["val_map_ids"] = encode_ids(self.val_map_ids)
        tensors["test_map_ids"] = encode_ids(self.test_map_ids)
        return tensors

    @staticmethod
    def _fields(metadata: Any, source: str) -> dict[str, Any]:
        """The constructor's arguments from checkpoint metadata, every field checked and both networks'
        parameter counts capped (:mod:`gan_transfer.prior.limits`), before anything is built."""
        check_format(metadata, FORMAT, FORMAT_VERSION, "conditional Policy GAN", source)
        size, n_states = size_field(metadata, source)
        constant_field(metadata, "conditional", source, True)
        constant_field(metadata, "knowledge_codes", source, list(TILE_CODES))
        text_fields(metadata, source, "package_version", "q_scale.mapping", "architecture.generator_input",
                    "architecture.discriminator_input")
        fields = {
            "size": size,
            "generator_hidden": widths_field(metadata, "architecture.generator_hidden", source),
            "discriminator_hidden": widths_field(metadata, "architecture.discriminator_hidden", source),
            "z_dim": int_field(metadata, "architecture.z_dim", source, 1, MAX_NETWORK_PARAMS),
            "leaky_slope": float_field(metadata, "architecture.leaky_slope", source),
            "q_range": q_range_field(metadata, source),
            "l1_weight": float_field(metadata, "l1_weight", source, 0.0) if "l1_weight" in metadata else 0.0,
        }
        s4 = n_states * N_ACTIONS
        g_params = mlp_params([fields["z_dim"] + s4, *fields["generator_hidden"], s4])
        check_params(g_params, "architecture.generator_hidden", source, what="generator")
        d_params = mlp_params([2 * s4, *fields["discriminator_hidden"], 1])
        check_params(d_params, "architecture.discriminator_hidden", source, what="discriminator")
        return fields

    @staticmethod
    def _layout(fields: dict[str, Any]) -> TensorLayout:
        """The tensors a prior of these (checked) fields saves: the names and shapes of :meth:`to_tensors`."""
        n_states = fields["size"] ** 2
        s4 = n_states * N_ACTIONS
        specs: dict[str, tuple[str, tuple[int, ...]]] = {}
        for net, sizes in (
            ("generator", [fields["z_dim"] + s4, *fields["generator_hidden"], s4]),
            ("discriminator", [2 * s4, *fields["discriminator_hidden"], 1]),
        ):
            for i in range(len(sizes) - 1):  # Sequential: Linear, LeakyReLU, ..., Linear
                specs[f"{net}.{2 * i}.weight"] = ("F32", (sizes[i + 1], sizes[i]))
                specs[f"{net}.{2 * i}.bias"] = ("F32", (sizes[i + 1],))
        specs["mean_table"] = ("F64", (n_states, N_ACTIONS))
        return TensorLayout(specs, ("train_map_ids", "val_map_ids", "test_map_ids"), n_states)

    @classmethod
    def from_tensors(
        cls,
        tensors: dict[str, torch.Tensor],
        metadata: dict[str, Any],
        device: str | torch.device = "cpu",
        source: str = "prior metadata",
    ) -> ConditionalPolicyGAN:
        """Rebuild a prior from :meth:`to_tensors` and :meth:`metadata`, checking every field, name and shape
        before the networks are built.

        :param source: where the metadata came from (a file name), named in every error.
        """
        fields = cls._fields(metadata, source)
        check_layout(cls._layout(fields), tensor_specs(tensors), source)
        for name, t in tensors.items():
            if t.is_floating_point() and not torch.all(torch.isfinite(t)):
                raise ValueError(f"{source}: tensor {name!r} contains NaN or infinite values")
        dataset_info = optional_dict(metadata, "dataset", source)
        training_info = optional_dict(metadata, "training", source)
        _check_selection_record(training_info, source)
        untrained = optional_bool(metadata, "untrained", source)
        prior = cls(**fields, device=device)
        for net, prefix in ((prior.generator, "generator."), (prior.discriminator, "discriminator.")):
            net.load_state_dict({k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}, strict=True)
        prior.mean_table = tensors["mean_table"].numpy().astype(np.float64, copy=True)
        for key in ("train_map_ids", "val_map_ids", "test_map_ids"):
            setattr(prior, key, decode_ids(tensors[key], f"{source}: tensor {key!r}")
                    if key in tensors and tensors[key].numel() else [])
        prior.dataset_info = dataset_info
        prior.training_info = training_info
        prior.untrained = untrained
        return prior

    def __repr__(self) -> str:
        state = "untrained" if self.untrained else f"trained {self.training_info.get('epochs')} epochs"
        return f"ConditionalPolicyGAN(size={self.size}, {state}, q_scale=[{self.q_low}, {self.q_high}])"


def default_conditional_path() -> Path:
    """Stem of the shipped 4x4 conditional prior inside the installed package."""
    return Path(str(importlib.resources.files("gan_transfer.prior").joinpath("pretrained", CONDITIONAL_NAME)))


def is_conditional(prior: Any) -> bool:
    """Whether a prior object is conditioned on knowledge."""
    return bool(getattr(prior, "conditional", False))


def load_conditional_prior(
    path: str | os.PathLike = "conditional", expected_n_states: int | None = None, device: str | torch.device = "cpu"
) -> ConditionalPolicyGAN:
    """Load a conditional prior (``"conditional"``: the shipped 4x4 one), checked before anything is allocated.

    :param path: ``"conditional"``, a checkpoint stem, either of its files, or a folder holding one checkpoint.
    :param expected_n_states: refuse a prior for another number of states (e.g. the env's).
    :param device: torch device of the networks.
    :return: the prior; nothing is unpickled.
    """
    shipped = isinstance(path, str) and path == "conditional"
    stem = default_conditional_path() if shipped else Path(path)
    if shipped and not checkpoint_paths(stem)[0].is_file():
        raise FileNotFoundError(f"the shipped conditional prior is missing from the installation ({stem})")
    if stem.is_dir():
        stem = find_checkpoint(stem, what="conditional prior")
    tensors, metadata = load_checkpoint(stem, ConditionalPolicyGAN.tensor_layout)
    source = str(checkpoint_paths(stem)[1])
    prior = ConditionalPolicyGAN.from_tensors(tensors, metadata, device=device, source=source)
    if expected_n_states is not None:
        prior.check_fits(expected_n_states)
    return prior


# the format registry moved to prior/registry.py; these names stay importable from here
from gan_transfer.prior.registry import load_any_prior, prior_loaders  # noqa: E402, F401
