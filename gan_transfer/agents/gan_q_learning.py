"""``GANQLearning``: Q-learning with a Policy GAN prior (thesis chapter 6), as an SB3 algorithm.

The agent is :class:`~gan_transfer.agents.q_learning.QLearning` plus up to three parts, each in its
own module with its own state:

- the discriminator term (:class:`~gan_transfer.agents.prior_terms.DiscriminatorTerm`): after each TD
  step (and after a warm-up), ``Q -= beta * dL/dQ`` with ``L = (1 - D(Q))^2`` (``"squared"``, the
  author's code) or ``1 - D(Q)`` (``"linear"``, the text), restricted to the visited pair, the visited
  row or the whole table, each entry of the step bounded by ``prior_max_step``;
- global search (:class:`~gan_transfer.agents.search.GlobalSearch`): sample tables from the generator,
  score their greedy policies, start from the best (with the discriminator term on as well, this is
  the thesis's hybrid);
- with an experience-conditioned prior
  (:class:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN`), the conditional query
  (:class:`~gan_transfer.agents.conditional.ConditionalQuery`): the agent tracks what it has learnt of
  its map from its own transitions and re-queries the prior every ``requery_every`` episodes; the best
  of ``requery_samples`` tables generated under that knowledge, scored by the conditional
  discriminator, becomes the *proposal*. The table starts from the first proposal
  (``proposal_init``), is pulled toward the latest one after each TD step (``proposal_beta``,
  ``proposal_mode``; an :class:`~gan_transfer.agents.prior_terms.L2Pull`), and the discriminator term
  (``prior_update``) uses the conditional discriminator under the knowledge of the latest query. The
  knowledge assumes one map per agent (``resample="never"``).

On an env of a task family (a MiniGrid crossing ``gym.make("gan_transfer/<family>-v0")``, or a family of the
user's, e.g. ``FrozenLakeFamily`` subclasses' ``make_env``), the prior is the family's layout prior
(:mod:`gan_transfer.agents.family_conditional`): ``prior="conditional"`` takes the family's shipped one and
``prior=<path>`` one trained with ``gan-transfer train-family-prior``. The agent is then the families benchmark's
``prior`` row: it tracks its knowledge of the layout by the family's rule, plans with the family's rules on the
prior's belief under that knowledge (at the start, at once on a newly found wall, lava or hole, and at the end of an
episode that taught it something), acts epsilon-greedy on the plan (0.05 throughout, gamma 0.99) and makes no TD
update. The package's own FrozenLake envs keep the FrozenLake priors above.

The gradient of the discriminator runs in numpy (the prior's ``numpy_discriminator``), so torch
stays out of the step loop. The prior travels inside the agent's zip as tensors plus JSON metadata,
and so do the conditional agent's knowledge and proposal; ``load`` rebuilds the prior without the
original checkpoint, and a loaded agent goes on as the saved one would.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from stable_baselines3.common.type_aliases import GymEnv

from gan_transfer.agents import conditional as cond
from gan_transfer.agents import family_conditional as fc
from gan_transfer.agents import serialization as ser
from gan_transfer.agents.conditional import ConditionalQuery, QueryRecord
from gan_transfer.agents.prior_terms import TERM_RECORD, DiscriminatorTerm, L2Pull, StepTerm, TermRecord
from gan_transfer.agents.q_learning import QLearning, check_env_given, table_companions
from gan_transfer.agents.search import SEARCH_RECORD, GlobalSearch, SearchRecord, check_sample_counts, check_scoring
from gan_transfer.agents.tabular_env import check_tabular_env
from gan_transfer.callbacks.writer import has_tensorboard, write_scalars
from gan_transfer.hyperparameters import (
    MAX_EPISODES,
    check_bool,
    check_fraction,
    check_int,
    check_prior_beta,
    check_prior_max_step,
    check_pull_step,
    check_sample_count,
)
from gan_transfer.presets import (
    CONDITIONAL,
    CONDITIONAL_ANY_SIZE,
    CONDITIONAL_ANY_SIZE_Q,
    GAN_DEFAULT_TERM,
    THESIS_PRIOR_BETA,
    THESIS_PRIOR_TERM,
    THESIS_PRIOR_WARMUP,
    THESIS_Q,
    as_kwargs,
)
from gan_transfer.prior.grid_conditional import fit_size
from gan_transfer.updates import check_prior_update

PRIOR_LOSSES = ("squared", "linear")
INITS = ("zeros", "global_search")
#: ``prior_update="auto"``: the discriminator term's mode for each kind of prior. A conditional prior
#: gets none: its default is the benchmark's ``cond_pull`` (start from the proposal, pull toward it).
DEFAULT_PRIOR_UPDATE: dict[str, str | None] = {"unconditional": GAN_DEFAULT_TERM["prior_update"], "conditional": None}
_PRIOR_PREFIX = "prior."
_QUERY_PREFIX = "conditional."


def _check_settings(
    prior_update: str | None,
    prior_beta: float | None,
    prior_loss: str,
    prior_warmup_episodes: int | None,
    prior_max_step: float | None,
    prior_anneal_fraction: float | None,
    init: str,
    counts: dict[str, int],
    search_scoring: str,
    proposal_beta: float,
    proposal_mode: str,
) -> None:
    """Every GANQLearning setting through the package's validators (``None`` keeps a default)."""
    if prior_update is not None:
        check_prior_update(prior_update)
    if prior_loss not in PRIOR_LOSSES:
        raise ValueError(f"unknown prior_loss {prior_loss!r}; expected one of {PRIOR_LOSSES}")
    if init not in INITS:
        raise ValueError(f"unknown init {init!r}; expected one of {INITS}")
    check_scoring(search_scoring)
    if prior_beta is not None:
        check_prior_beta(prior_beta)
    if prior_warmup_episodes is not None:
        check_int(prior_warmup_episodes, "prior_warmup_episodes", 0, MAX_EPISODES)
    if prior_max_step is not None:
        check_prior_max_step(prior_max_step)
    if prior_anneal_fraction is not None:
        check_fraction(prior_anneal_fraction, "prior_anneal_fraction")
    for name, count in counts.items():
        if name in ("n_samples", "requery_samples"):  # bounded by their memory at the map's size too, once known
            check_sample_count(count, name)
        else:
            check_int(count, name, 1, MAX_EPISODES)
    check_pull_step(proposal_beta, "proposal_beta")
    check_prior_update(proposal_mode)


def prior_name(prior: Any) -> str:
    """How a prior was given, for the hparams: a shipped name or path as given, else its class.

    :param prior: the ``prior`` argument of :class:`GANQLearning`.
    :return: ``"default"``, ``"conditional"``, a path, or ``"<Class> object"``.
    """
    if isinstance(prior, (str, os.PathLike)):
        return os.fspath(prior)
    return f"{type(prior).__name__} object"


class GANQLearning(QLearning):
    """
    Q-learning guided by a Policy GAN prior: the discriminator's gradient, global search, or both.

    Every method of thesis chapter 6 is a setting of this class (or of :class:`QLearning`):
    discriminator whole/pair/row (``prior_update``), global search (``init="global_search"``,
    ``prior_update=None``), hybrid (``init="global_search"`` with ``prior_update="pair"``). The
    defaults are :data:`gan_transfer.presets.GAN_DEFAULT_TERM` (unconditional prior),
    :data:`gan_transfer.presets.CONDITIONAL_ANY_SIZE` (the any-size conditional prior, ``prior="conditional"``)
    and :data:`gan_transfer.presets.CONDITIONAL` (the 4x4-only one, ``prior="conditional_4x4"``).

    On an env of a task family (its registered id ``gan_transfer/<family>-v0``, MiniGrid wrapper envs included,
    or a ``family`` attribute holding the :class:`~gan_transfer.families.base.TaskFamily`), the prior is the
    family's layout prior and the agent plans on it (module docs; :mod:`gan_transfer.agents.family_conditional`):
    its knowledge of the layout tracked by the family's rule from every transition, its table the family's rules
    planned on the prior's belief under that knowledge (at the start, at once on a newly found cell that is not the
    free tile, at the end of an episode that changed its knowledge), epsilon-greedy acting and no TD update. Its
    defaults are the families benchmark's prior row's (:data:`gan_transfer.presets.MODEL_BASED`: epsilon 0.05
    throughout, gamma 0.99); its settings are ``gamma``, the ``exploration_*`` schedule, ``seed``,
    ``tensorboard_log`` (``eval/exact_success`` by the family's exact model, ``policy/map`` on the layout) and
    ``eval_freq``;
    a TD setting (``learning_rate``, ``failure_penalty``, ``q_init``, ``exploration``, ``l2_*``), ``prior_update``
    or ``init="global_search"`` is a ``ValueError``.

    :param env: the environment (Discrete spaces; the prior's map size), or an env of a task family.
    :param prior: ``"conditional"`` (default: the shipped experience-conditioned prior for every map size, or on
        an env of a task family the family's shipped layout prior), ``"default"`` (the thesis's unconditional
        Policy GAN of 4x4 maps, by its name; no longer the default), a checkpoint path (its JSON says whether it
        is conditional; a folder written by a ``train-*`` command, a stem or either file),
        ``"conditional_4x4"`` (the 4x4-only one), a ``PolicyGAN`` or a
        ``ConditionalPolicyGAN``. On an env of a task family: ``"conditional"`` (the family's shipped layout
        prior), the path of a family prior's checkpoint, or a ``FamilyPrior``; a prior of another family, or a
        family with no shipped prior, is a ``ValueError`` naming both.
    :param policy: ``"QTablePolicy"``.
    :param prior_update: ``"auto"`` (default): ``"pair"`` with an unconditional prior, ``None`` with a
        conditional one (its default is the benchmark's ``cond_pull``: start from the prior's proposal
        and pull toward it; the conditional gradient made things worse there); or ``"pair"``,
        ``"row"``, ``"whole"``, ``None`` (no discriminator term).
    :param prior_beta: step size of the discriminator term; ``None``: the thesis's 0.5 for pair and
        row, 0.3 for the whole table (:data:`gan_transfer.presets.THESIS_PRIOR_BETA`).
    :param prior_loss: ``"squared"``: ``(1 - D)^2`` (the author's code); ``"linear"``: ``1 - D``.
    :param prior_warmup_episodes: episodes of plain Q-learning before the term starts; ``None``: the
        thesis's 1,000 (pair) or 5,000 (row), and 1,000 for the whole table
        (:data:`gan_transfer.presets.THESIS_PRIOR_WARMUP`).
    :param prior_max_step: bound on each entry of ``beta * dL/dQ`` per step (default 0.01). The
        thesis's raw step is unbounded and reaches hundreds where D saturates, far outside the range of
        real Q-values; ``None`` restores that behaviour (for reproductions). A bound near the TD step
        (0.1 at learning rate 0.1) still lets the term outrun TD: Q-values grew to 3-6 under a 0/1
        reward and greedy success fell to 0 on some maps.
    :param prior_anneal_fraction: the term's weight falls linearly from ``prior_beta`` to 0 over this
        fraction of each ``learn`` budget (default 0.5, the exploration phase), so TD has the last word;
        ``None``: constant (the thesis). The defaults were chosen on validation maps for never
        collapsing next to :class:`QLearning`'s defaults; ``GANQLearning.thesis_preset()`` is the raw
        thesis method. With a conditional prior the term is never faded (the benchmark's ``cond_grad``).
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
    :param requery_on_change: conditional priors: skip a due query when the agent has learnt nothing
        new of its map since the last one (saves the prior's calls once the map is known). ``None``
        (default): ``True`` with the any-size prior (the benchmark's ``cond_any``), ``False`` with the
        4x4-only one (``cond_pull``). With the any-size prior the exploration defaults are also
        ``cond_any``'s (:data:`gan_transfer.presets.CONDITIONAL_ANY_SIZE_Q`: epsilon 0.05 throughout)
        unless ``exploration_*`` are given.
    :param assume_goal: conditional priors: the tracker knows the goal is the bottom-right tile (as on
        every generated map); ``False``: learnt when reached.
    :param kwargs: the :class:`QLearning` arguments (learning rate, schedules, L2 baseline, seed, ...);
        ``l2_target="prior"`` pulls toward this prior's mean table.
    """

    def __init__(
        self,
        env: GymEnv | str | None,
        prior: Any = "conditional",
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
        requery_every: int = CONDITIONAL["requery_every"],
        requery_samples: int = CONDITIONAL["requery_samples"],
        proposal_beta: float = CONDITIONAL["proposal_beta"],
        proposal_mode: str = CONDITIONAL["proposal_mode"],
        proposal_init: bool = CONDITIONAL["proposal_init"],
        requery_on_change: bool | None = None,
        assume_goal: bool = True,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        check_env_given(type(self).__name__, env, _init_setup_model)
        check_tabular_env(env, type(self).__name__)  # before a MiniGrid env's family is looked up
        # an env of a task family (not FrozenLake's own) takes the family's layout prior (family_conditional.py);
        # every other env goes on as before. SB3's load path finds the family from the zip's prior.
        family = fc.env_family(env) if _init_setup_model else None
        if family is not None and family.name == fc.FROZEN_LAKE:
            family = None
        family_prior = None
        if family is not None:
            family_prior = self._family_prior(env, family, prior, prior_update, init, kwargs)
            prior_update = None
            kwargs = {**fc.FAMILY_PRIOR_Q, **kwargs}  # the families benchmark's prior row, unless told otherwise
        # SB3's load path (_init_setup_model=False) loads no prior: it comes from the zip's tensors
        loaded = None
        if _init_setup_model and family is None:
            from gan_transfer.prior.registry import load_any_prior

            loaded = load_any_prior(prior)
            if hasattr(loaded, "check_trained_family"):  # a prior of a family's dataset serves that family only
                loaded.check_trained_family(None, f"the prior {prior_name(prior)} (on this FrozenLake env)")
        conditional = bool(getattr(loaded, "conditional", False)) or family is not None
        any_size = bool(getattr(loaded, "any_size", False))
        if requery_on_change is None:  # each conditional prior's benchmarked method (cond_any, cond_pull)
            requery_on_change = (CONDITIONAL_ANY_SIZE if any_size else CONDITIONAL)["requery_on_change"]
        if any_size:  # cond_any explores at a constant 0.05 from the prior's plan, unless told otherwise
            for key, value in CONDITIONAL_ANY_SIZE_Q.items():
                kwargs.setdefault(key, value)
        if prior_update == "auto":
            # the benchmarked default of each kind of prior; on SB3's load path the saved value replaces this one
            prior_update = DEFAULT_PRIOR_UPDATE["conditional" if conditional else "unconditional"]
        _check_settings(prior_update, prior_beta, prior_loss, prior_warmup_episodes, prior_max_step,
                        prior_anneal_fraction, init,
                        {"n_samples": n_samples, "search_episodes": search_episodes,
                         "requery_every": requery_every, "requery_samples": requery_samples},
                        search_scoring, proposal_beta, proposal_mode)
        for flag, value in (("proposal_init", proposal_init), ("requery_on_change", requery_on_change),
                            ("assume_goal", assume_goal)):
            check_bool(value, flag)
        # ``l2_target="prior"``: this agent's own prior's mean table, set once the prior is checked
        own_l2 = isinstance(kwargs.get("l2_target"), str) and kwargs["l2_target"] == "prior"
        if own_l2:
            kwargs["l2_target"] = None
        super().__init__(env, policy=policy, _init_setup_model=False, **kwargs)
        mode = prior_update or "pair"
        self.prior_update = prior_update
        self.prior_beta = float(THESIS_PRIOR_BETA[mode] if prior_beta is None else prior_beta)
        self.prior_loss = prior_loss
        self.prior_warmup_episodes = int(THESIS_PRIOR_WARMUP[mode] if prior_warmup_episodes is None
                                         else prior_warmup_episodes)
        self.prior_max_step = None if prior_max_step is None else float(prior_max_step)
        self.prior_anneal_fraction = None if prior_anneal_fraction is None else float(prior_anneal_fraction)
        self.init = init
        self.n_samples = int(n_samples)
        self.search_episodes = int(search_episodes)
        self.search_scoring = search_scoring
        self.requery_every = int(requery_every)
        self.requery_samples = int(requery_samples)
        self.proposal_beta = float(proposal_beta)
        self.proposal_mode = proposal_mode
        self.proposal_init = bool(proposal_init)
        self.requery_on_change = bool(requery_on_change)
        self.assume_goal = bool(assume_goal)
        self.conditional = conditional
        #: what each part did (saved in the zip; the parts themselves are rebuilt from the settings)
        self._term_record = TermRecord()
        self._search_record = SearchRecord()
        self._query_record = QueryRecord()
        self._prior_metadata: dict = {}
        #: how the prior was named when the agent was made (a shipped name, a path or a class); a loaded agent's
        #: comes from its zip
        self._prior_name = prior_name(prior) if _init_setup_model else "the agent's zip"
        self.prior: Any = None
        self._query: ConditionalQuery | None = None
        #: the discriminator term of the current ``learn`` (a query gives it the newly conditioned discriminator)
        self._term: DiscriminatorTerm | None = None
        #: with a task family's layout prior: the family, and the knowledge and plan (else ``None``)
        self._family: Any = None
        self._planner: fc.FamilyPlanner | None = None
        #: a family agent's family, prior id and layout (its knowledge is of that layout only)
        self._task_record = fc.TaskRecord()
        if family_prior is not None:
            self._setup_family(family, family_prior)
        elif _init_setup_model:
            self._check_frozen_lake_env()
            loaded = fit_size(loaded, int(self.observation_space.n))  # an any-size prior at this env's side
            self._check_prior_size(loaded)
            if own_l2:
                self._queue_l2_target(np.asarray(loaded.mean_table))
            self._prior_metadata = dict(loaded.metadata())
            for name, tensor in loaded.to_tensors().items():
                self._add_tensor(_PRIOR_PREFIX + name, tensor)
            if conditional:
                n_states, n_actions = self._table_shape("a conditional prior")
                for name, tensor in cond.initial_tensors(n_states, n_actions, self.assume_goal).items():
                    self._add_tensor(_QUERY_PREFIX + name, tensor)
            self._setup_model()
            self._attach_prior(loaded)

    @staticmethod
    def thesis_preset() -> dict[str, Any]:
        """The thesis's raw discriminator-gradient method, as keyword arguments.

        The thesis author's Q-learning settings (:meth:`QLearning.thesis_preset`) with the pair
        update at step 0.5 after 1,000 warm-up episodes, its step unbounded and never faded out
        (:data:`gan_transfer.presets.THESIS_PRIOR_TERM`).
        Use as ``GANQLearning(env, prior="default", **GANQLearning.thesis_preset())``.

        :return: a fresh dict of keyword arguments.
        """
        return as_kwargs(THESIS_Q, THESIS_PRIOR_TERM)

    # ----------------------------------------------------------------- the prior and the parts

    def _check_frozen_lake_env(self) -> None:
        """Refuse an env whose table is not FrozenLake's (4 actions) and that names no task family, before a
        FrozenLake prior is fitted to it (a family env took its family's layout prior already)."""
        n_actions = getattr(self.action_space, "n", None)
        if n_actions is None or int(n_actions) == 4:
            return
        raise ValueError(f"GANQLearning's FrozenLake priors serve FrozenLake maps (4 actions); this env has "
                         f"{int(n_actions)} actions and names no task family (a registered id "
                         "gan_transfer/<family>-v0, or a 'family' attribute holding the TaskFamily), so no layout "
                         "prior serves it: use QLearning here")

    # ----------------------------------------------------------------- a task family's layout prior

    @staticmethod
    def _family_prior(env: Any, family: Any, prior: Any, prior_update: str | None, init: str,
                      kwargs: dict[str, Any]) -> Any:
        """The layout prior of an env of a task family, with every setting that does not apply refused first."""
        given = [name for name in fc.TD_ARGUMENTS if name in kwargs]
        if given:
            raise ValueError(f"with a task family's layout prior GANQLearning plans and makes no TD update: "
                             f"{given} do not apply (its settings are gamma and the exploration_* schedule)")
        if prior_update not in ("auto", None) or init != "zeros":
            raise ValueError(f"with a task family's layout prior GANQLearning plans on the prior's belief: "
                             f"prior_update={prior_update!r} and init={init!r} (the FrozenLake priors' "
                             "discriminator term and global search) do not apply")
        space = getattr(env, "observation_space", None)
        if space is not None:
            size = fc.family_size(family, int(space.n))
        elif len(family.sizes) == 1:  # an env id: SB3 makes the env later; the family has one size
            size = int(family.sizes[0])
        else:
            raise ValueError(f"task family {family.name!r} has several sizes: pass the env, not its id")
        return fc.resolve_prior(prior, family, size)

    def _setup_family(self, family: Any, prior: Any) -> None:
        """A new family agent: store the prior and the initial knowledge as tensors, and make the first plan."""
        n_states, n_actions = self._table_shape("a task family's layout prior")
        size = fc.family_size(family, n_states)
        if n_actions != family.n_actions:
            raise ValueError(f"the env has {n_actions} actions; task family {family.name!r} has {family.n_actions}")
        prior.check_family(family, size)
        self._plan_record = fc.PlanRecord()
        self._prior_metadata = dict(prior.metadata)
        for name, tensor in fc.prior_tensors(prior).items():
            self._add_tensor(_PRIOR_PREFIX + name, tensor)
        self._task_record = fc.TaskRecord(family.name, fc.family_prior_id(prior), fc.env_layout(family, self.env))
        for name, tensor in fc.initial_tensors(family, size).items():
            self._add_tensor(fc.PREFIX + name, tensor)
        self._setup_model()
        self._attach_family(family, prior)
        self._planner.plan()  # the table the agent starts from: the plan on the prior's belief

    def _attach_family(self, family: Any, prior: Any) -> None:
        """Make ``prior`` this agent's, on its stored knowledge (new, loaded, or after ``set_parameters``)."""
        n_states = int(self.observation_space.n)
        size = fc.family_size(family, n_states)
        prior.check_family(family, size)
        if not hasattr(self, "_plan_record"):  # a zip saved without it (exclude=...): no plan made yet
            self._plan_record = fc.PlanRecord()
        self.prior, self._family, self.conditional = prior, family, True
        self._query, self._term = None, None
        self._planner = fc.FamilyPlanner(family, size, prior, self.extra_tensors.as_dict(fc.PREFIX), self.q_table,
                                         self.gamma, self._plan_record)

    def _check_task_record(self, prior: Any) -> None:
        """A loaded family agent's record must name its prior's family and content (an edited zip does not)."""
        record = self._task_record
        if not record.family:
            raise ValueError("this family agent's zip has no task record (_task_record: its family, prior id and "
                             "layout), so what its knowledge is of is unknown: it was saved by an older version; "
                             "make a new GANQLearning(env)")
        found = fc.family_prior_id(prior)
        if prior.family_name != record.family or found != record.prior_id:
            raise ValueError(f"this agent's layout prior (task family {prior.family_name!r}, id {found}) is not the "
                             f"one it was saved with (task family {record.family!r}, id {record.prior_id}): its "
                             "family name or tensors were edited; load the zip as it was saved")

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; a family agent's env must be of its family and on the layout its knowledge is of.

        :param env: the new env (spaces as the agent's).
        :param force_reset: reset the env before the next ``learn`` (SB3's default).
        :raises ValueError: an env of another family, on another layout (make a new agent for it), or a raw
            MiniGrid env.
        """
        check_tabular_env(env, f"{type(self).__name__}.set_env")
        env = self._wrap_env(env, self.verbose)
        if self._planner is not None:
            family = fc.env_family(env)
            if family is None:
                raise ValueError(f"set_env: this agent plans on a layout prior of task family "
                                 f"{self._task_record.family!r}; the env names no task family: give an env of "
                                 f"that family, gym.make('gan_transfer/{self._task_record.family}-v0', ...)")
            fc.check_same_task(self._task_record, family, fc.env_layout(family, env), "set_env")
        super().set_env(env, force_reset)

    def _setup_learn(self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> tuple[int, Any]:
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if self._planner is not None:  # the env is reset: its layout is known now
            layout = fc.env_layout(self._family, self.env)
            fc.check_same_task(self._task_record, self._family, layout, "learn")
            if not self._task_record.layout:
                self._task_record.layout = layout
        return out

    def _loaded_family(self, prior: Any) -> Any:
        """The family of a loaded family agent: its env's, or the registered family its prior names."""
        from gan_transfer.families.registry import FAMILIES, get_family

        family = self._family
        if family is None and self.env is not None:
            family = fc.env_family(self.env)
        if family is None or family.name == fc.FROZEN_LAKE and prior.family_name != fc.FROZEN_LAKE:
            if prior.family_name not in FAMILIES:
                raise ValueError(f"the agent's layout prior is of task family {prior.family_name!r}, which is not "
                                 "registered: load it with env= an env of that family (carrying the family object)")
            family = get_family(prior.family_name)
        return family

    @property
    def family_plans(self) -> int:
        """Plans made on a task family's layout prior so far (0 without one)."""
        return self._plan_record.plans if self._planner is not None else 0

    def _attach_prior(self, prior: Any) -> None:
        """Make ``prior`` this agent's (new, loaded, or rebuilt after ``set_parameters``)."""
        prior = fit_size(prior, int(self.observation_space.n))
        self._check_prior_size(prior)  # a zip's prior must fit the agent's own table
        check_sample_counts(prior, int(self.observation_space.n), self.init, self.n_samples, self.requery_samples)
        self.prior = prior
        self.conditional = bool(getattr(prior, "conditional", False))
        self._term = None
        self._query = None
        if self.conditional:
            self._query = self._conditional_query()

    def _conditional_query(self) -> ConditionalQuery:
        """The conditional part under the current settings, on the stored knowledge and proposal."""
        return ConditionalQuery(self.prior, self.extra_tensors.as_dict(_QUERY_PREFIX), self.requery_every,
                                self.requery_samples, self.assume_goal, self._query_record,
                                self.requery_on_change)

    def _discriminator_term(self) -> DiscriminatorTerm | None:
        """The discriminator term under the current settings (``None`` when off)."""
        if self.prior_update is None or self.prior_beta == 0.0:
            return None
        if self._query is not None:
            # conditioned on the knowledge of the latest query; never faded (the benchmark's cond_grad)
            return DiscriminatorTerm(self.q_table, self._query.discriminator(), self.prior_loss, self.prior_beta,
                                     self.prior_update, self.prior_max_step, self.prior_warmup_episodes, None,
                                     self._term_record)
        return DiscriminatorTerm(self.q_table, self.prior.numpy_discriminator(), self.prior_loss, self.prior_beta,
                                 self.prior_update, self.prior_max_step, self.prior_warmup_episodes,
                                 self.prior_anneal_fraction, self._term_record)

    def _step_terms(self) -> list[StepTerm]:
        """After each TD step, in order: the L2 pull (if on), learning that the state is frozen and the pull
        toward the proposal (conditional prior), the discriminator term (if on).

        The discriminator term is also kept as ``self._term``, so that a query during ``learn`` hands it
        the newly conditioned discriminator.
        """
        terms = super()._step_terms()
        if self._query is not None:
            terms.append(self._query)
            if self.proposal_beta:
                terms.append(L2Pull(self.q_table, self._query.proposal, self.proposal_beta, self.proposal_mode))
        self._term = self._discriminator_term()
        if self._term is not None:
            terms.append(self._term)
        return terms

    @property
    def knowledge(self) -> np.ndarray | None:
        """Tile codes learnt so far (frozen 0, hole 1, goal 2, unknown 3); with a task family's layout prior, one
        code per cell (the family's ``knowledge_codes``); ``None`` without a conditional prior."""
        if self._planner is not None:
            return self._planner.knowledge
        return None if self._query is None else self._query.knowledge

    @property
    def proposal(self) -> np.ndarray | None:
        """The latest proposal of the conditional prior (``None`` before the first query)."""
        if self._query is None or self._query_record.requeries == 0:
            return None
        return self._query.proposal.copy()

    @property
    def requeries(self) -> int:
        """Queries of the conditional prior so far."""
        return self._query_record.requeries

    @property
    def prior_term_mean_abs_change(self) -> float:
        """The discriminator term's mean absolute change to the table per step so far (0: it never acted)."""
        return self._term_record.mean_abs_change

    @property
    def _prior_abs_change(self) -> float:
        # the sum of the term's absolute changes (read by callbacks that follow the term step by step)
        return self._term_record.abs_change

    @property
    def search_timesteps(self) -> int:
        """Timesteps spent by global search's rollouts (they also count in ``num_timesteps``)."""
        return self._search_record.timesteps

    @property
    def search_result(self) -> dict[str, Any]:
        """The last global search's best and mean score, best index, timesteps and scoring (``{}``: none ran)."""
        return self._search_record.result

    def requery(self, seed: int | None = None) -> np.ndarray:
        """Query the conditional prior under the current knowledge; the best sample becomes the proposal.

        :param seed: seed of the generator's noise (default: from the agent's generator).
        :return: the proposal ``[n_states, n_actions]``.
        """
        if self._query is None:
            raise ValueError("requery needs a conditional prior (ConditionalPolicyGAN)")
        noise_seed = int(self._rng.integers(2**63)) if seed is None else int(seed)
        score = self._query.query(self._episodes_seen, noise_seed)
        if self._term is not None:
            self._term.discriminator = self._query.discriminator()
        if getattr(self, "_logger", None) is not None:  # the logger exists once learn has started
            write_scalars(self.logger, {"prior/proposal_score": score, "prior/known_fraction":
                                        self._query.known_fraction(), "prior/requeries": self.requeries},
                          self.num_timesteps)
        return self._query.proposal.copy()

    # ----------------------------------------------------------------- storage

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "prior", "_query", "_term", "_family", "_planner"]

    @classmethod
    def _check_extra_specs(cls, document: dict[str, Any], extras: list[ser.TensorSpec], where: str) -> None:
        """The extra tensors a zip declares, before any is read: the tables of :class:`QLearning`, and a family
        agent's prior exactly as its metadata's architecture implies (``tensor_layout``) with its knowledge at most a
        byte per state; a FrozenLake prior's the same way (:meth:`_frozen_lake_prior_specs`)."""
        from gan_transfer.prior.family_prior import FORMAT as FAMILY_FORMAT

        q = document["tensors"][0]
        exact = table_companions(q)
        meta = document["attributes"].get("_prior_metadata")
        if isinstance(meta, dict) and meta.get("format") == FAMILY_FORMAT:
            from gan_transfer.prior.family_prior import tensor_layout

            dtypes = {code: name for name, (code, _) in ser.DTYPES.items()}
            for name, (code, shape) in tensor_layout(meta, f"{where}: the prior's metadata").tensors.items():
                full = ser.EXTRA_PREFIX + _PRIOR_PREFIX + name
                exact[full] = ser.TensorSpec(full, dtypes.get(code, code), tuple(shape))
            n_states = int(q.shape[0])  # a layout's knowledge is an int8 code per cell: at most a byte per state
            bounded = {ser.EXTRA_PREFIX + fc.PREFIX + name: n_states for name in fc.TENSORS}
            reason = "a family GANQLearning agent"
        else:
            bounded = cls._frozen_lake_prior_specs(meta, q, exact, where)
            reason = f"a {cls.__name__} agent with this prior"
        ser.check_declared_extras(extras, exact, bounded, reason, where)

    @staticmethod
    def _frozen_lake_prior_specs(meta: Any, q: ser.TensorSpec, exact: dict[str, ser.TensorSpec],
                                 where: str) -> dict[str, int]:
        """A FrozenLake prior's tensors exactly as the architecture its metadata declares implies (the prior class's
        ``tensor_layout``: every network tensor's dtype and shape), added to ``exact``; its conditional query's
        knowledge and proposal at the Q-table's shape; so a load reads what the architecture needs, not up to the
        format's 512 MiB. Map-id tensors (their count is not in the metadata) are bounded by
        :data:`~gan_transfer.prior.limits.MAX_AGENT_MAP_ID_BYTES`.

        :return: name prefix -> the most bytes a tensor under it may hold (the map ids').
        :raises ValueError: metadata that is not a prior's, or an unknown format, naming the file.
        """
        from gan_transfer.prior import PolicyGAN
        from gan_transfer.prior.limits import MAX_AGENT_MAP_ID_BYTES
        from gan_transfer.prior.registry import prior_classes

        if not isinstance(meta, dict):
            raise ValueError(f"{where}: attribute '_prior_metadata' is {type(meta).__name__}; expected the prior's "
                             "metadata (a JSON object)")
        fmt, classes = meta.get("format"), prior_classes()
        if fmt is not None and fmt not in classes:
            raise ValueError(f"{where}: the agent's prior has format {fmt!r}; known prior formats are "
                             f"{sorted(classes)}")
        layout = classes.get(fmt, PolicyGAN).tensor_layout(meta, f"{where}: the prior's metadata")
        dtypes = {code: name for name, (code, _) in ser.DTYPES.items()}
        for name, (code, shape) in layout.tensors.items():
            full = ser.EXTRA_PREFIX + _PRIOR_PREFIX + name
            exact[full] = ser.TensorSpec(full, dtypes.get(code, code), tuple(shape))
        n_states, n_actions = (int(d) for d in q.shape)
        for name, t in cond.initial_tensors(4, 4, False).items():  # the dtypes; the shapes are the table's
            full = ser.EXTRA_PREFIX + _QUERY_PREFIX + name
            exact[full] = ser.TensorSpec(full, ser.TensorSpec.of(name, t).dtype,
                                         (n_states,) if t.dim() == 1 else (n_states, n_actions))
        return {ser.EXTRA_PREFIX + _PRIOR_PREFIX + name: MAX_AGENT_MAP_ID_BYTES for name in layout.id_tensors}

    @classmethod
    def _saved_attributes(cls) -> dict[str, ser.Codec]:
        # the prior travels as tensors ("extra.prior.*") plus its metadata here; a conditional agent's
        # knowledge and proposal as tensors too ("extra.conditional.*")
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
            "requery_on_change": ser.Bool(),
            "assume_goal": ser.Bool(),
            "conditional": ser.Bool(),
            "_term_record": TERM_RECORD,
            "_search_record": SEARCH_RECORD,
            "_query_record": cond.QUERY_RECORD,
            "_plan_record": fc.PLAN_RECORD,  # a family agent's only
            "_task_record": fc.TASK_RECORD,  # a family agent's only
            "_prior_metadata": ser.PlainDict(),
            "_prior_name": ser.Str(),
        }

    def _on_tensors_loaded(self) -> None:
        super()._on_tensors_loaded()
        # the stored tensors are the prior: rebuild it from them (after load, or new parameters)
        from gan_transfer.prior import PolicyGAN
        from gan_transfer.prior.registry import prior_classes

        tensors = {k: v.clone() for k, v in self.extra_tensors.as_dict(_PRIOR_PREFIX).items()}
        fmt = self._prior_metadata.get("format")
        from gan_transfer.prior.family_prior import FORMAT as FAMILY_FORMAT

        if fmt == FAMILY_FORMAT:  # a task family's layout prior, with the agent's knowledge and plan
            prior = fc.prior_from_tensors(tensors, self._prior_metadata, "the agent's layout prior (metadata and "
                                                                           "prior tensors)")
            self._check_task_record(prior)
            family = self._loaded_family(prior)
            if self.env is not None:  # load(..., env=): the env must be on the layout the knowledge is of
                fc.check_same_task(self._task_record, family, fc.env_layout(family, self.env), "load(..., env=)")
            self._attach_family(family, prior)
            return
        classes = prior_classes()
        if fmt is not None and fmt not in classes:
            raise ValueError(f"the agent's prior has format {fmt!r}; known prior formats are {sorted(classes)}")
        # without a format field the unconditional GAN's own checks name what is missing
        cls = classes.get(fmt, PolicyGAN)
        prior = cls.from_tensors(tensors, self._prior_metadata, source="the agent's prior (metadata and prior tensors)")
        self._attach_prior(prior)

    def hyperparameters(self) -> dict[str, float | int | str | bool]:
        """The settings this agent uses, and only those (also logged as hparams), with its prior's name and id.

        :class:`QLearning`'s, then ``prior`` (the name the agent was given: ``"default"``, ``"conditional"``,
        a path, or the class of a prior object), ``prior_id`` (its content hash,
        :func:`gan_transfer.benchmark.priors.prior_id`: the id a benchmark's ``config.json`` records for the
        same prior on maps of this size) and ``prior_format``; the discriminator term's settings only when
        it acts (its fade only with an unconditional prior: a conditional one's is never faded), global
        search's with ``init="global_search"``, the conditional query's and pull's with a conditional prior.
        ``init`` is where the table really starts: ``"global_search"``, ``"proposal"`` (a conditional
        prior's first proposal) or :class:`QLearning`'s.

        :return: name -> value (str, float, int or bool).
        """
        from gan_transfer.benchmark.priors import prior_id

        if self._planner is not None:
            return self._family_hyperparameters()
        hp = super().hyperparameters()
        hp.update(prior=self._prior_name, prior_id=prior_id(self.prior) if self.prior is not None else "none",
                  prior_format=str(self._prior_metadata.get("format", "unknown")), conditional=self.conditional,
                  prior_update=self.prior_update or "none")
        if self.prior_update is not None and self.prior_beta != 0.0:
            hp.update(prior_beta=self.prior_beta, prior_loss=self.prior_loss,
                      prior_warmup_episodes=self.prior_warmup_episodes,
                      prior_max_step="unbounded" if self.prior_max_step is None else self.prior_max_step)
            if not self.conditional:
                hp["prior_anneal_fraction"] = ("constant" if self.prior_anneal_fraction is None
                                               else self.prior_anneal_fraction)
        if self.init == "global_search":
            hp.update(n_samples=self.n_samples, search_scoring=self.search_scoring)
            if self.search_scoring == "rollouts":
                hp["search_episodes"] = self.search_episodes
        if self.conditional:
            hp.update(requery_every=self.requery_every, requery_samples=self.requery_samples,
                      requery_on_change=self.requery_on_change, assume_goal=self.assume_goal,
                      proposal_beta=self.proposal_beta)
            if self.proposal_beta:
                hp["proposal_mode"] = self.proposal_mode
        return hp

    def _family_hyperparameters(self) -> dict[str, float | int | str | bool]:
        """A family agent's settings: :class:`QLearning`'s but the TD ones (it makes no TD update), its prior's
        name, id and format, and the family's name."""
        hp = super().hyperparameters()
        for key in ("learning_rate", "failure_penalty"):
            hp.pop(key, None)
        hp.update(td=False, prior=self._prior_name, prior_id=fc.family_prior_id(self.prior),
                  prior_format=str(self._prior_metadata.get("format", "unknown")), conditional=True,
                  family=self._family.name, prior_update="none")
        return hp

    def initialisation(self) -> dict[str, float | str]:
        """Where the table starts: global search's best sample, a conditional prior's first proposal, a task family
        prior's plan, or :meth:`QLearning.initialisation`'s.

        :return: ``{"init": ...}`` (with ``q_init_value`` for a value).
        """
        if getattr(self, "_planner", None) is not None:
            return {"init": "plan"}
        if self.init == "global_search":
            return {"init": "global_search"}
        if self.conditional and self.proposal_init:
            return {"init": "proposal"}
        return super().initialisation()

    def _knowledge_codes(self) -> np.ndarray | None:
        return self.knowledge

    # ----------------------------------------------------------------- episodes and the start of learn

    def _end_episodes(self, infos: list[dict], dones: np.ndarray, log_interval: int | None) -> None:
        super()._end_episodes(infos, dones, log_interval)
        if self._query is not None:
            self._query.end_episodes(infos, dones)
            if self._query.due(self._episodes_seen):
                self.requery()

    def _exact_evaluator(self) -> Any:
        """A family agent's exact evaluation uses the family's exact model (:class:`fc.FamilyEvaluator`)."""
        if self._planner is None:
            return super()._exact_evaluator()
        self._resolve_eval_freq()
        if not self.eval_freq or not has_tensorboard(self.logger):
            return None
        return fc.FamilyEvaluator(self._family, self.env)

    def _collect(self, callback: Any, total_timesteps: int, log_interval: int | None) -> None:
        if self._planner is None:
            super()._collect(callback, total_timesteps, log_interval)
            return
        self._planner.gamma = self.gamma  # the setting as it is now
        fc.collect(self, self._planner, callback, total_timesteps, log_interval)

    def _before_training(self, total_timesteps: int) -> None:
        if self._query is not None:
            self._query = self._conditional_query()  # the settings as they are now
            if self._query_record.requeries == 0:  # no proposal yet
                self.requery()
            if not self._query_record.started:  # only a new agent's table starts from the proposal
                if self.proposal_init and self.init != "global_search":
                    self.policy.set_q_table(self._query.proposal)
                self._query_record.started = True
        record = self._search_record
        if self.init == "global_search" and not record.done:
            self.num_timesteps += self._search(seed=None)[1]
            self._log_search()
        elif record.uncounted:
            # a search run by hand before this learn: its timesteps count here (learn reset the counter)
            self.num_timesteps += record.uncounted
            self._log_search()
        record.uncounted = 0

    # ----------------------------------------------------------------- global search

    def _search(self, seed: int | None) -> tuple[np.ndarray, int]:
        """Run global search and install the best table; return the scores and the timesteps its rollouts took."""
        if self.prior is None:
            raise ValueError("global search needs a prior with a generator")
        if self.env is None:
            raise ValueError("global search needs an env")
        sample_seed = int(self._rng.integers(2**63)) if seed is None else int(seed)
        search = GlobalSearch(self.n_samples, self.search_episodes, self.search_scoring, self._search_record)
        knowledge = None if self._query is None else self._query.tracker.codes[0]
        best, scores = search.run(self.prior, self.env, sample_seed, knowledge)
        self.policy.set_q_table(best)
        if self.search_scoring == "rollouts":
            self._last_obs = self.env.reset()  # training starts from fresh episodes
        return scores, int(self._search_record.result["timesteps"])

    def global_search(self, seed: int | None = None) -> np.ndarray:
        """Sample ``n_samples`` tables from the prior, score their greedy policies, install the best.

        Rollout scoring plays ``search_episodes`` greedy episodes per sample on the training env and
        adds their timesteps to ``num_timesteps`` (and to ``search_timesteps``); exact scoring uses
        the exact model of the env's current map and costs no timesteps. ``learn`` runs it once when
        ``init="global_search"``; called by hand, its timesteps are counted at the next ``learn``.

        :param seed: seed of the samples (default: derived from the agent's generator).
        :return: the scores of the samples, ``[n_samples]``.
        """
        scores, steps = self._search(seed)
        self._search_record.uncounted += steps
        return scores

    def _log_search(self) -> None:
        result = self.search_result
        self.logger.record("search/scoring", result["scoring"], exclude="tensorboard")
        write_scalars(self.logger, {"search/exact": float(result["scoring"] == "exact"),
                                    "search/timesteps": self.search_timesteps,
                                    "search/best_score": result["best_score"],
                                    "search/mean_score": result["mean_score"]}, self.num_timesteps)
