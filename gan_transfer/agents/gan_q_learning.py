"""``GANQLearning``: Q-learning with a Policy GAN prior (thesis chapter 6), as an SB3 algorithm.

Two uses of the prior, alone or together:

- the discriminator term: after each TD step (and after a warm-up), ``Q -= beta * dL/dQ`` with
  ``L = (1 - D(Q))^2`` (``"squared"``, the author's code) or ``1 - D(Q)`` (``"linear"``, the text),
  restricted to the visited pair, the visited row or the whole table, each entry of the step
  bounded by ``prior_max_step``;
- global search: sample tables from the generator, score their greedy policies, start from the best
  (with the discriminator term on as well, this is the thesis's hybrid).

With an experience-conditioned prior (:class:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN`),
the agent tracks what it has learnt of its map from its own transitions (a
:class:`~gan_transfer.agents.knowledge.KnowledgeTracker`: holes where an episode terminated without
reward, frozen tiles where it acted, the goal assumed bottom-right) and re-queries the prior every
``requery_every`` episodes: the best of ``requery_samples`` tables generated under that knowledge,
scored by the conditional discriminator, becomes the *proposal*. The table starts from the first
proposal (``proposal_init``), is pulled toward the latest one after each TD step (``proposal_beta``,
``proposal_mode``), and the discriminator term (``prior_update``) uses the conditional discriminator
under the knowledge of the latest query. The knowledge assumes one map per agent (``resample="never"``)
and is not saved: a loaded agent starts knowing nothing again.

The gradient of the discriminator runs in numpy (the prior's ``numpy_discriminator``), so torch
stays out of the step loop. The prior travels inside the agent's zip as tensors plus JSON metadata;
``load`` rebuilds it without the original checkpoint.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.type_aliases import GymEnv

from gan_transfer.agents import serialization as ser
from gan_transfer.agents.q_learning import QLearning
from gan_transfer.envs.knowledge import FROZEN, KnowledgeTracker
from gan_transfer.envs.model import evaluate_greedy
from gan_transfer.hyperparameters import check_fraction, check_int, check_nonnegative, check_positive
from gan_transfer.presets import GAN_DEFAULT_TERM, THESIS_PRIOR_TERM, THESIS_Q, as_kwargs
from gan_transfer.updates import apply_prior_step, check_prior_update, l2_gradient

PRIOR_LOSSES = ("squared", "linear")
INITS = ("zeros", "global_search")
SEARCH_SCORINGS = ("rollouts", "exact")
#: The thesis's step sizes: 0.5 for the pair and row updates, 0.3 for the whole table.
DEFAULT_PRIOR_BETA = {"pair": 0.5, "row": 0.5, "whole": 0.3}
#: The thesis's warm-ups in episodes: 1,000 (pair), 5,000 (row); it gives none for the whole table,
#: which gets the pair's.
DEFAULT_PRIOR_WARMUP = {"pair": 1000, "row": 5000, "whole": 1000}
#: ``prior_update="auto"``: the discriminator term's mode for each kind of prior. A conditional prior
#: gets none: its default is the benchmark's ``cond_pull`` (start from the proposal, pull toward it).
DEFAULT_PRIOR_UPDATE: dict[str, str | None] = {"unconditional": GAN_DEFAULT_TERM["prior_update"], "conditional": None}
_PRIOR_PREFIX = "prior."


class GANQLearning(QLearning):
    """
    Q-learning guided by a Policy GAN prior: the discriminator's gradient, global search, or both.

    Every method of thesis chapter 6 is a setting of this class (or of :class:`QLearning`):
    discriminator whole/pair/row (``prior_update``), global search (``init="global_search"``,
    ``prior_update=None``), hybrid (``init="global_search"`` with ``prior_update="pair"``).

    :param env: the environment (Discrete spaces; the prior's map size).
    :param prior: a checkpoint path (its JSON says whether it is conditional), ``"default"`` (the shipped
        4x4 prior), ``"conditional"`` (the shipped 4x4 experience-conditioned prior), a ``PolicyGAN`` or a
        ``ConditionalPolicyGAN``.
    :param policy: ``"QTablePolicy"``.
    :param prior_update: ``"auto"`` (default): ``"pair"`` with an unconditional prior, ``None`` with a
        conditional one (its default is the benchmark's ``cond_pull``: start from the prior's proposal
        and pull toward it; the conditional gradient made things worse there); or ``"pair"``,
        ``"row"``, ``"whole"``, ``None`` (no discriminator term).
    :param prior_beta: step size of the discriminator term; ``None``: the thesis's 0.5 for pair and
        row, 0.3 for the whole table.
    :param prior_loss: ``"squared"``: ``(1 - D)^2`` (the author's code); ``"linear"``: ``1 - D``.
    :param prior_warmup_episodes: episodes of plain Q-learning before the term starts; ``None``: the
        thesis's 1,000 (pair) or 5,000 (row), and 1,000 for the whole table.
    :param prior_max_step: bound on each entry of ``beta * dL/dQ`` per step (default 0.01). The
        thesis's raw step is unbounded and reaches hundreds where D saturates, far outside the range of
        real Q-values; ``None`` restores that behaviour (for reproductions). A bound near the TD step
        (0.1 at learning rate 0.1) still lets the term outrun TD: Q-values grew to 3-6 under a 0/1
        reward and greedy success fell to 0 on some maps.
    :param prior_anneal_fraction: the term's weight falls linearly from ``prior_beta`` to 0 over this
        fraction of each ``learn`` budget (default 0.5, the exploration phase), so TD has the last word;
        ``None``: constant (the thesis). The defaults were chosen on validation maps for never
        collapsing next to :class:`QLearning`'s defaults; ``GANQLearning.thesis_preset()`` is the raw
        thesis method.
    :param init: ``"zeros"`` or ``"global_search"`` (best of ``n_samples`` generated tables).
    :param n_samples: generated tables scored by global search.
    :param search_episodes: greedy episodes per sample when ``search_scoring="rollouts"``. The default
        (20) separates tables that solve the map from tables that do not (the standard error of a
        success rate near 0.5 is 0.11) while 50 samples cost about 1,000 episodes; those timesteps
        count in ``num_timesteps`` and are logged as ``search/timesteps``.
    :param search_scoring: ``"rollouts"`` (greedy episodes on the training env) or ``"exact"`` (the
        exact greedy value on the env's current map; FrozenLake envs only, costs no timesteps; logged
        as ``search/scoring = exact``).
    :param requery_every: conditional priors: episodes between two queries of the prior.
    :param requery_samples: conditional priors: tables generated per query (the proposal is the best by
        the conditional discriminator).
    :param proposal_beta: conditional priors: step of the pull toward the proposal after each TD step,
        ``Q -= beta * (Q - proposal)`` (0: off).
    :param proposal_mode: conditional priors: the pull's ``"whole"`` table, visited ``"pair"`` or ``"row"``.
    :param proposal_init: conditional priors: start the table from the first proposal.
    :param assume_goal: conditional priors: the tracker knows the goal is the bottom-right tile (as on
        every generated map); ``False``: learnt when reached.
    :param kwargs: the :class:`QLearning` arguments (learning rate, schedules, L2 baseline, seed, ...);
        ``l2_target="prior"`` pulls toward this prior's mean table.
    """

    def __init__(
        self,
        env: GymEnv | str | None,
        prior: Any = "default",
        policy: str | type = "QTablePolicy",
        prior_update: str | None = "auto",
        prior_beta: float | None = None,
        prior_loss: str = "squared",
        prior_warmup_episodes: int | None = None,
        prior_max_step: float | None = GAN_DEFAULT_TERM["prior_max_step"],
        prior_anneal_fraction: float | None = GAN_DEFAULT_TERM["prior_anneal_fraction"],
        init: str = "zeros",
        n_samples: int = 50,
        search_episodes: int = 20,
        search_scoring: str = "rollouts",
        requery_every: int = 10,
        requery_samples: int = 8,
        proposal_beta: float = 0.1,
        proposal_mode: str = "whole",
        proposal_init: bool = True,
        assume_goal: bool = True,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        loaded_prior = None
        if _init_setup_model:
            from gan_transfer.prior.conditional_gan import load_any_prior

            loaded_prior = load_any_prior(prior)
        if prior_update == "auto":
            # the benchmarked default of each kind of prior (see DEFAULT_PRIOR_UPDATE); on SB3's load
            # path the saved value replaces this one
            conditional = bool(getattr(loaded_prior, "conditional", False))
            prior_update = DEFAULT_PRIOR_UPDATE["conditional" if conditional else "unconditional"]
        if prior_update is not None:
            check_prior_update(prior_update)
        if prior_loss not in PRIOR_LOSSES:
            raise ValueError(f"unknown prior_loss {prior_loss!r}; expected one of {PRIOR_LOSSES}")
        if init not in INITS:
            raise ValueError(f"unknown init {init!r}; expected one of {INITS}")
        if search_scoring not in SEARCH_SCORINGS:
            raise ValueError(f"unknown search_scoring {search_scoring!r}; expected one of {SEARCH_SCORINGS}")
        # ranges through the package's one validator (None keeps a default)
        if prior_beta is not None:
            check_nonnegative(prior_beta, "prior_beta")
        if prior_warmup_episodes is not None:
            check_int(prior_warmup_episodes, "prior_warmup_episodes", 0)
        if prior_max_step is not None:
            check_positive(prior_max_step, "prior_max_step")
        if prior_anneal_fraction is not None:
            check_fraction(prior_anneal_fraction, "prior_anneal_fraction")
        for name, count in (("n_samples", n_samples), ("search_episodes", search_episodes),
                            ("requery_every", requery_every), ("requery_samples", requery_samples)):
            check_int(count, name, 1)
        check_nonnegative(proposal_beta, "proposal_beta")
        check_prior_update(proposal_mode)
        self.requery_every = int(requery_every)
        self.requery_samples = int(requery_samples)
        self.proposal_beta = float(proposal_beta)
        self.proposal_mode = proposal_mode
        self.proposal_init = bool(proposal_init)
        self.assume_goal = bool(assume_goal)
        self.conditional = False
        self.requeries = 0
        self._tracker: KnowledgeTracker | None = None
        self._proposal: np.ndarray | None = None
        self._disc_box: list[Any] = [None]
        self._next_requery = 0
        self._proposal_started = False
        mode = prior_update or "pair"
        self.prior_update = prior_update
        self.prior_beta = float(DEFAULT_PRIOR_BETA[mode] if prior_beta is None else prior_beta)
        self.prior_loss = prior_loss
        self.prior_warmup_episodes = int(DEFAULT_PRIOR_WARMUP[mode] if prior_warmup_episodes is None
                                         else prior_warmup_episodes)
        self.prior_max_step = None if prior_max_step is None else float(prior_max_step)
        self.prior_anneal_fraction = None if prior_anneal_fraction is None else float(prior_anneal_fraction)
        #: how much the discriminator term acted: the sum of its absolute changes, and the steps it was called on
        self._prior_abs_change = 0.0
        self._prior_term_steps = 0
        self.init = init
        self.n_samples = int(n_samples)
        self.search_episodes = int(search_episodes)
        self.search_scoring = search_scoring
        self._search_done = False
        #: timesteps spent by global search's rollouts (they also count in ``num_timesteps``)
        self.search_timesteps = 0
        self.search_result: dict[str, Any] = {}
        self._in_learn = False
        self._search_outside_learn = 0
        self._prior_metadata: dict = {}
        self.prior: Any = None
        self._disc: Any = None
        # SB3's load path (_init_setup_model=False) must not load a prior: it comes from the zip.
        self._prior_arg = loaded_prior
        super().__init__(env, policy=policy, _init_setup_model=_init_setup_model, **kwargs)
        self._prior_arg = None

    @staticmethod
    def thesis_preset() -> dict[str, Any]:
        """The thesis's raw discriminator-gradient method, as keyword arguments.

        The thesis author's Q-learning settings (:meth:`QLearning.thesis_preset`) with the pair
        update at step 0.5 after 1,000 warm-up episodes, its step unbounded and never faded out.
        Use as ``GANQLearning(env, prior="default", **GANQLearning.thesis_preset())``.

        :return: a fresh dict of keyword arguments.
        """
        return as_kwargs(THESIS_Q, THESIS_PRIOR_TERM)

    def _init_tensors(self, q_init: str | np.ndarray, l2_target: Any) -> None:
        prior = self._prior_arg
        self._check_prior_size(prior)
        self._set_prior(prior)
        self._prior_metadata = dict(prior.metadata())
        for name, tensor in prior.to_tensors().items():
            self._add_tensor(_PRIOR_PREFIX + name, tensor)
        # ``l2_target="prior"``: pull toward this agent's own prior's mean table
        # (its mean table as an array: QLearning resolves only unconditional priors itself)
        own = isinstance(l2_target, str) and l2_target == "prior"
        super()._init_tensors(q_init, np.asarray(prior.mean_table) if own else l2_target)

    def _set_prior(self, prior: Any) -> None:
        self.prior = prior
        self.conditional = bool(getattr(prior, "conditional", False))
        if self.conditional:
            n_states = int(self.observation_space.n)
            self._tracker = KnowledgeTracker(n_states, 1, assume_goal=self.assume_goal, start=0)
            self._proposal = np.zeros((n_states, int(self.action_space.n)))
            self._next_requery = 0
            self._disc = prior.numpy_discriminator(self._tracker.codes[0])
        else:
            self._disc = prior.numpy_discriminator()
        self._disc_box[0] = self._disc

    @property
    def knowledge(self) -> np.ndarray | None:
        """Tile codes learnt so far (frozen 0, hole 1, goal 2, unknown 3); ``None`` without a conditional prior."""
        return None if self._tracker is None else self._tracker.codes[0].copy()

    @property
    def prior_term_mean_abs_change(self) -> float:
        """The discriminator term's mean absolute change to the table per step so far (0: it never acted)."""
        return self._prior_abs_change / max(self._prior_term_steps, 1)

    @property
    def proposal(self) -> np.ndarray | None:
        """The latest proposal of the conditional prior (``None`` before the first query)."""
        return None if self._proposal is None or self.requeries == 0 else self._proposal.copy()

    def requery(self, seed: int | None = None) -> np.ndarray:
        """Query the conditional prior under the current knowledge; the best sample becomes the proposal.

        :param seed: seed of the generator's noise (default: from the agent's generator).
        :return: the proposal ``[n_states, n_actions]``.
        """
        if not self.conditional:
            raise ValueError("requery needs a conditional prior (ConditionalPolicyGAN)")
        codes = self._tracker.codes[0]
        noise_seed = int(self._rng.integers(2**63)) if seed is None else int(seed)
        tables, scores = self.prior.propose(codes, self.requery_samples, seed=noise_seed)
        self._proposal[:] = tables[0]
        self._disc = self.prior.numpy_discriminator(codes)
        self._disc_box[0] = self._disc
        self.requeries += 1
        self._next_requery = (self._episodes_seen // self.requery_every + 1) * self.requery_every
        if getattr(self, "_logger", None) is not None:  # the logger exists once learn has started
            self.logger.record("prior/proposal_score", float(scores[0]))
            self.logger.record("prior/known_fraction", float(self._tracker.known_fraction()[0]))
            self.logger.record("prior/requeries", self.requeries)
        return self._proposal.copy()

    # ----------------------------------------------------------------- storage

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "prior", "_disc", "_prior_arg", "_tracker", "_proposal", "_disc_box"]

    @classmethod
    def _saved_attributes(cls) -> dict[str, ser.Codec]:
        # the prior itself travels as tensors ("extra.prior.*") plus its metadata here
        return {
            **super()._saved_attributes(),
            "prior_update": ser.Optional(ser.Str()),
            "prior_beta": ser.Float(),
            "prior_loss": ser.Str(),
            "prior_warmup_episodes": ser.Int(0),
            "prior_max_step": ser.Optional(ser.Float()),
            "prior_anneal_fraction": ser.Optional(ser.Float()),
            "init": ser.Str(),
            "n_samples": ser.Int(1),
            "search_episodes": ser.Int(1),
            "search_scoring": ser.Str(),
            "requery_every": ser.Int(1),
            "requery_samples": ser.Int(1),
            "proposal_beta": ser.Float(),
            "proposal_mode": ser.Str(),
            "proposal_init": ser.Bool(),
            "assume_goal": ser.Bool(),
            "conditional": ser.Bool(),
            "requeries": ser.Int(0),
            "_next_requery": ser.Int(0),
            "_proposal_started": ser.Bool(),
            "_search_done": ser.Bool(),
            "search_timesteps": ser.Int(0),
            "search_result": ser.PlainDict(),
            "_in_learn": ser.Bool(),
            "_search_outside_learn": ser.Int(0),
            "_prior_abs_change": ser.Float(0.0),
            "_prior_term_steps": ser.Int(0),
            "_prior_metadata": ser.PlainDict(),
        }

    def _on_tensors_loaded(self) -> None:
        super()._on_tensors_loaded()
        # the stored tensors are the prior: rebuild it from them (after load, or new parameters)
        from gan_transfer.prior import PolicyGAN
        from gan_transfer.prior.conditional_gan import FORMAT as CONDITIONAL_FORMAT
        from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN

        tensors = {k: v.clone() for k, v in self.extra_tensors.as_dict(_PRIOR_PREFIX).items()}
        from gan_transfer.prior.mixture import FORMAT as MIXTURE_FORMAT
        from gan_transfer.prior.mixture import MixturePrior

        fmt = self._prior_metadata.get("format")
        cls = {CONDITIONAL_FORMAT: ConditionalPolicyGAN, MIXTURE_FORMAT: MixturePrior}.get(fmt, PolicyGAN)
        self._disc_box = [None]
        self.requeries = 0
        prior = cls.from_tensors(tensors, self._prior_metadata, source="the agent's prior (metadata and prior tensors)")
        self._check_prior_size(prior)  # a zip's prior must fit the agent's own table
        self._set_prior(prior)

    def hyperparameters(self) -> dict[str, float | int | str | bool]:
        hp = super().hyperparameters()
        hp.update(
            prior_update=self.prior_update or "none",
            prior_beta=self.prior_beta if self.prior_update else 0.0,
            prior_loss=self.prior_loss,
            prior_warmup_episodes=self.prior_warmup_episodes,
            prior_max_step=-1.0 if self.prior_max_step is None else self.prior_max_step,
            init=self.init,
            n_samples=self.n_samples if self.init == "global_search" else 0,
            search_episodes=self.search_episodes if self.init == "global_search" else 0,
            search_scoring=self.search_scoring if self.init == "global_search" else "none",
            conditional=self.conditional,
            requery_every=self.requery_every if self.conditional else 0,
            requery_samples=self.requery_samples if self.conditional else 0,
            proposal_beta=self.proposal_beta if self.conditional else 0.0,
            proposal_mode=self.proposal_mode if self.conditional else "none",
        )
        return hp

    # ----------------------------------------------------------------- the discriminator term

    def _step_term(self) -> Callable[[int, int], None] | None:
        l2 = super()._step_term()
        if self.conditional:
            return self._conditional_step_term(l2)
        if self.prior_update is None or self.prior_beta == 0.0:
            return l2
        q = self.q_table
        q3 = q[None]
        disc, loss = self._disc, self.prior_loss
        beta, mode, max_step = self.prior_beta, self.prior_update, self.prior_max_step
        warmup = self.prior_warmup_episodes

        anneal = self.prior_anneal_fraction

        def prior_step(s: int, a: int) -> None:
            if l2 is not None:
                l2(s, a)
            self._prior_term_steps += 1
            if self._episodes_seen >= warmup:
                weight = beta
                if anneal is not None:  # the term fades out linearly over the first part of the budget
                    weight = beta * max(0.0, 1.0 - (1.0 - self._current_progress_remaining) / anneal)
                    if weight == 0.0:
                        return
                grad = disc.grad(q, loss)
                self._prior_abs_change += apply_prior_step(q3, grad[None], np.array([s]), np.array([a]), weight,
                                                           mode, max_step)

        return prior_step

    def _conditional_step_term(self, l2: Callable[[int, int], None] | None) -> Callable[[int, int], None]:
        """After each TD step: learn that ``s`` is frozen, pull toward the proposal, the conditional D term."""
        q = self.q_table
        q3, prop3 = q[None], self._proposal[None]
        codes, box, loss = self._tracker.codes[0], self._disc_box, self.prior_loss
        pull_beta, pull_mode = self.proposal_beta, self.proposal_mode
        beta = self.prior_beta if self.prior_update is not None else 0.0
        mode, max_step, warmup = self.prior_update or "pair", self.prior_max_step, self.prior_warmup_episodes

        def conditional_step(s: int, a: int) -> None:
            codes[s] = FROZEN  # the agent acted in s: a non-terminal tile
            if l2 is not None:
                l2(s, a)
            ss, aa = np.array([s]), np.array([a])
            if pull_beta:
                apply_prior_step(q3, l2_gradient(q3, prop3), ss, aa, pull_beta, pull_mode)
            if beta and self._episodes_seen >= warmup:
                apply_prior_step(q3, box[0].grad(q, loss)[None], ss, aa, beta, mode, max_step)

        return conditional_step

    def _end_episodes(self, infos: list[dict], dones: np.ndarray, log_interval: int | None) -> None:
        if self.conditional:
            for i in np.flatnonzero(dones):
                info = infos[i]
                last = info.get("terminal_observation")
                if last is None:
                    continue
                truncated = bool(info.get("TimeLimit.truncated", False))
                # the last step's reward: only reaching G pays, so a positive episode return means it did
                episode = info.get("episode")
                reward = float(episode["r"]) if episode is not None else float(info.get("is_success", False))
                self._tracker.end_episode([int(np.asarray(last).reshape(-1)[0])], [reward], [not truncated])
        super()._end_episodes(infos, dones, log_interval)
        if self.conditional and self._episodes_seen >= self._next_requery:
            self.requery()

    # ----------------------------------------------------------------- global search

    def _before_training(self, total_timesteps: int) -> None:
        if self.conditional:
            if self.requeries == 0:  # no proposal yet (a new agent, or one just loaded: knowledge is not saved)
                self.requery()
            if not self._proposal_started:  # only a new agent's table starts from the proposal
                if self.proposal_init and self.init != "global_search":
                    self.policy.set_q_table(self._proposal)
                self._proposal_started = True
        if self.init == "global_search" and not self._search_done:
            self._in_learn = True
            try:
                self.global_search()
            finally:
                self._in_learn = False
        elif self._search_outside_learn:
            # a search run by hand before this learn: its timesteps count here (learn reset the counter)
            self.num_timesteps += self._search_outside_learn
            self._log_search()
        self._search_outside_learn = 0

    def global_search(self, seed: int | None = None) -> np.ndarray:
        """Sample ``n_samples`` tables from the prior, score their greedy policies, install the best.

        Rollout scoring plays ``search_episodes`` greedy episodes per sample on the training env and
        adds their timesteps to ``num_timesteps`` (and to ``search_timesteps``); exact scoring uses
        the exact model of the env's current map and costs no timesteps. ``learn`` runs it once when
        ``init="global_search"``; called by hand, its timesteps are counted at the next ``learn``.

        :param seed: seed of the samples (default: derived from the agent's generator).
        :return: the scores of the samples, ``[n_samples]``.
        """
        if self.prior is None:
            raise ValueError("global search needs a prior with a generator")
        if self.env is None:
            raise ValueError("global search needs an env")
        sample_seed = int(self._rng.integers(2**63)) if seed is None else int(seed)
        if self.conditional:
            tables = self.prior.sample(self.n_samples, seed=sample_seed, knowledge=self._tracker.codes[0])
        else:
            tables = self.prior.sample(self.n_samples, seed=sample_seed)
        tables = np.asarray(tables, dtype=np.float64)
        if self.search_scoring == "exact":
            from gan_transfer.envs.task import frozen_lake_task

            task = frozen_lake_task(self.env)
            scores = evaluate_greedy([task.map], tables, reward=task.reward, max_steps=task.max_steps,
                                     cross=True, is_slippery=task.is_slippery)[0]
            steps = 0
        else:
            scores, steps = self._rollout_scores(tables)
        best = int(np.argmax(scores))
        self.policy.set_q_table(tables[best])
        self.search_timesteps += steps
        self._search_done = True
        self.search_result = {"best_score": float(scores[best]), "mean_score": float(np.mean(scores)),
                              "best_index": best, "timesteps": steps, "scoring": self.search_scoring}
        if self._in_learn:
            self.num_timesteps += steps
            self._log_search()
        else:
            self._search_outside_learn += steps
        return scores

    def _log_search(self) -> None:
        result = self.search_result
        self.logger.record("search/scoring", result["scoring"], exclude="tensorboard")
        self.logger.record("search/exact", float(result["scoring"] == "exact"))
        self.logger.record("search/timesteps", self.search_timesteps)
        self.logger.record("search/best_score", result["best_score"])
        self.logger.record("search/mean_score", result["mean_score"])

    def _rollout_scores(self, tables: np.ndarray) -> tuple[np.ndarray, int]:
        """Mean return of ``search_episodes`` greedy episodes per table on the training VecEnv."""
        env = self.env
        n_envs = env.num_envs
        scores = np.zeros(len(tables))
        steps = 0
        for k, table in enumerate(tables):
            obs = env.reset()
            episode_return = np.zeros(n_envs)
            finished: list[float] = []
            while len(finished) < self.search_episodes:
                actions = np.argmax(table[obs], axis=1)
                obs, rewards, dones, _ = env.step(actions)
                steps += n_envs
                episode_return += rewards
                for i in np.flatnonzero(dones):
                    finished.append(float(episode_return[i]))
                    episode_return[i] = 0.0
            scores[k] = np.mean(finished[: self.search_episodes])
        # training starts from fresh episodes
        self._last_obs = env.reset()
        return scores, steps
