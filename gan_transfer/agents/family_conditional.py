"""A task family's layout prior in ``GANQLearning``: the family's knowledge, planned on the prior's belief.

On an env of a task family (a MiniGrid crossing, or a family of the user's), ``GANQLearning(env,
prior="conditional")`` takes the family's shipped :class:`~gan_transfer.prior.family_prior.FamilyPrior`, and
``prior=<path>`` a checkpoint of ``gan-transfer train-family-prior``. The agent then runs the families
benchmark's ``prior`` row, one transition at a time:

- it tracks its knowledge of the layout by the family's rule (``family.knowledge(size, 1)``, the object the
  engine's :class:`~gan_transfer.engine.components.KnowledgeTracking` uses), fed with every transition
  ``(s, s', r, terminated)``;
- its table is :func:`~gan_transfer.engine.belief_planner.plan_on_belief` of the prior's belief under that
  knowledge (the family's rules on the per-cell marginals, discount ``gamma``), planned when the agent is made
  and again, as :class:`~gan_transfer.engine.belief_planner.BeliefPlanner` does, at once when it learns a cell
  that is not the family's free tile (a wall, lava, a hole) and at the end of an episode that changed its
  knowledge since the last plan (each plan starts from the last one's values);
- it acts epsilon-greedy on that table and makes no TD update.

The knowledge is of one layout per agent (a VecEnv's envs all on the same layout share it), as the engine's row
has one per run.

Its state lives where the agent saves it: the knowledge and the knowledge of the last plan are tensors of the
agent's tensor store (``extra.family.knowledge``, ``extra.family.planned``; this module works on views of them),
the plan is the agent's Q-table and the count of plans a :class:`PlanRecord`. The prior travels as its tensors
and metadata, as a FrozenLake prior does, and is rebuilt by :func:`prior_from_tensors` (checked against the
architecture its metadata declares, nothing unpickled).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from gan_transfer.agents import serialization as ser
from gan_transfer.callbacks.exact_eval import EXACT_SUCCESS, EXACT_SUCCESS_FRACTION
from gan_transfer.engine.belief_planner import plan_on_belief
from gan_transfer.engine.components import _free_codes
from gan_transfer.families.base import TaskFamily
from gan_transfer.presets import MODEL_BASED

#: the package's own FrozenLake family: its envs keep GANQLearning's FrozenLake priors
FROZEN_LAKE = "FrozenLake"
#: the stored tensors of a family agent (under ``family.``): its knowledge codes and those of its last plan
TENSORS = ("knowledge", "planned")
PREFIX = "family."
#: the defaults with a family prior: the families benchmark's planner rows (epsilon 0.05 throughout, gamma 0.99)
FAMILY_PRIOR_Q = MODEL_BASED
#: QLearning's TD settings: a family agent makes no TD update, so setting one is an error
TD_ARGUMENTS = ("learning_rate", "failure_penalty", "q_init", "exploration", "ucb_bonus", "l2_target", "l2_beta",
                "l2_mode")


@dataclass
class PlanRecord:
    """The family part's counter (saved in the agent's zip).

    :param plans: plans made so far (the first when the agent was made).
    """

    plans: int = 0


#: How a :class:`PlanRecord` travels in the agent's zip.
PLAN_RECORD = ser.Record(PlanRecord, {"plans": ser.Int(0)})


@dataclass
class TaskRecord:
    """What a family agent's knowledge is of (saved in the agent's zip): its knowledge and plan hold for one layout
    of one family, so ``load(..., env=)``, ``set_env`` and ``learn`` refuse an env on another one.

    :param family: the family's name.
    :param prior_id: :func:`family_prior_id` of its prior (a zip whose prior's family name or tensors were edited
        no longer matches it).
    :param layout: the layout id its knowledge is of (``""``: not known yet; the first ``learn`` records it).
    """

    family: str = ""
    prior_id: str = ""
    layout: str = ""


#: How a :class:`TaskRecord` travels in the agent's zip.
TASK_RECORD = ser.Record(TaskRecord, {"family": ser.Str(max_length=200), "prior_id": ser.Str(max_length=64),
                                      "layout": ser.Str(max_length=64 * 64 + 64)})


def env_layout(family: TaskFamily, env: Any) -> str:
    """The id of the layout an env is on now, or ``""`` while it is not known (a MiniGrid task drawn at its first
    reset).

    :param family: the env's family (the id is checked against it).
    :param env: an SB3 VecEnv (its first env) or a gymnasium env.
    """
    layout = None
    try:
        layout = env.get_attr("layout_id", [0])[0] if hasattr(env, "get_attr") else env.get_wrapper_attr("layout_id")
    except AttributeError:
        pass
    if layout is None:
        from gan_transfer.envs.task import frozen_lake_task

        try:
            layout = "".join(frozen_lake_task(env).map)
        except (ValueError, AttributeError, TypeError):
            return ""
    return "".join(family.check_layout(layout))


def _short_id(layout: str) -> str:
    """A layout id shown in a message: the first 12 hex digits of its sha256 (ids share their walls' prefix)."""
    return hashlib.sha256(layout.encode()).hexdigest()[:12]


def check_same_task(record: TaskRecord, family: TaskFamily, layout: str, what: str) -> None:
    """Refuse an env of another family, or on another layout, than the agent's knowledge is of.

    :param record: the agent's :class:`TaskRecord`.
    :param family: the env's family.
    :param layout: the env's layout id (``""``: not known yet, checked at the next ``learn``).
    :param what: the call, for the message (``"set_env"``, ``"load(..., env=)"``, ``"learn"``).
    :raises ValueError: naming both families, or both layouts, and what to do instead.
    """
    if family.name != record.family:
        raise ValueError(f"{what}: this agent plans on a layout prior of task family {record.family!r}; the env is of "
                         f"task family {family.name!r}: make a new GANQLearning(env) for it")
    if layout and record.layout and layout != record.layout:
        raise ValueError(f"{what}: this agent's knowledge is of one layout of task family {record.family!r} "
                         f"(id sha256 {_short_id(record.layout)}); the env is on another (id sha256 "
                         f"{_short_id(layout)}), where that "
                         "knowledge is wrong: make a new GANQLearning(env) for it (the family's prior carries over, "
                         "a layout's knowledge does not)")


def _wrapper_family(env: Any) -> Any:
    """The ``family`` attribute anywhere in an env's wrapper chain (a VecEnv's first env), or ``None``."""
    try:
        if hasattr(env, "get_attr") and hasattr(env, "num_envs"):
            return env.get_attr("family", [0])[0]
        if hasattr(env, "get_wrapper_attr"):
            return env.get_wrapper_attr("family")
        return getattr(env, "family", None)
    except AttributeError:
        return None


def env_family(env: Any) -> TaskFamily | None:
    """The task family of an env, from the env itself, or ``None`` when it names none.

    The family's name comes from :func:`gan_transfer.prior.family_shipped.family_of_env` (the registered id
    ``gan_transfer/<family>-v0``, MiniGrid wrapper envs included, or a ``family`` attribute); the object is the
    env's ``family`` attribute when it is a :class:`~gan_transfer.families.base.TaskFamily` (a family of the
    user's, e.g. the envs of ``FrozenLakeFamily.make_env`` and its subclasses carry theirs), else the registered
    family of that name.

    :param env: a gymnasium env (wrapped or not), an SB3 VecEnv of one, or a registered env id.
    :raises ValueError: an env that names a family that is not registered and does not carry its object.
    """
    from gan_transfer.families.registry import FAMILIES, get_family
    from gan_transfer.prior.family_shipped import _ENV_ID, family_of_env

    if isinstance(env, str):
        found = _ENV_ID.match(env)
        return get_family(found.group("family")) if found and found.group("family") in FAMILIES else None
    attribute = _wrapper_family(env)
    if isinstance(attribute, TaskFamily):
        return attribute
    name = family_of_env(env) or (attribute if isinstance(attribute, str) else None)
    if name is None:
        return None
    if name not in FAMILIES:
        raise ValueError(f"the env names task family {name!r}, which is not registered: give the env the family "
                         "object as its 'family' attribute (env.family = family)")
    return get_family(name)


def family_size(family: TaskFamily, n_states: int) -> int:
    """The layout side of a family whose tasks have ``n_states`` states.

    :raises ValueError: no size of the family has that many states.
    """
    for size in family.sizes:
        if family.n_states(size) == n_states:
            return int(size)
    raise ValueError(f"the env has {n_states} states; no size of task family {family.name!r} "
                     f"({list(family.sizes)}) has that many")


def resolve_prior(prior: Any, family: TaskFamily, size: int) -> Any:
    """The layout prior for ``prior=`` on an env of ``family``: the shipped one, a checkpoint, or a prior object.

    :param prior: ``"conditional"`` (the family's shipped prior), a checkpoint's stem or file, or a
        :class:`~gan_transfer.prior.family_prior.FamilyPrior`.
    :param family: the env's family.
    :param size: the env's layout side.
    :raises ValueError: another kind of prior, no shipped prior for the family, a prior of another family (each
        naming both) or of another size.
    """
    from gan_transfer.prior.family_prior import FamilyPrior
    from gan_transfer.prior.family_shipped import resolve_family_prior

    if isinstance(prior, FamilyPrior):
        loaded = prior
    elif isinstance(prior, (str, os.PathLike)) and prior not in ("default", "conditional_4x4"):
        loaded = resolve_family_prior(prior, family.name)
    else:
        what = repr(prior) if isinstance(prior, str) else f"a {type(prior).__name__}"
        raise ValueError(f"this env is of task family {family.name!r}: GANQLearning takes its layout prior, "
                         f"prior='conditional' (the shipped one) or the path of one trained with gan-transfer "
                         f"train-family-prior; got {what} (a FrozenLake prior)")
    loaded.check_family(family, size)
    return loaded


def prior_tensors(prior: Any) -> dict[str, th.Tensor]:
    """A family prior's tensors, as the agent stores them (its belief network's state)."""
    return {name: t.detach().cpu().clone() for name, t in prior.network.state_dict().items()}


def prior_from_tensors(tensors: dict[str, th.Tensor], metadata: dict[str, Any], source: str) -> Any:
    """Rebuild a family prior from the agent's stored tensors and metadata, checked before anything is built.

    :raises ValueError: metadata that is not a family prior's, or tensors that are not exactly those its
        architecture needs or not finite (naming the first one).
    """
    from gan_transfer.prior.checkpoint import check_layout, tensor_specs
    from gan_transfer.prior.family_networks import BeliefNetwork
    from gan_transfer.prior.family_prior import FamilyPrior, _fields, check_finite_tensors, tensor_layout

    check_layout(tensor_layout(metadata, source), tensor_specs(tensors), source)
    check_finite_tensors(tensors, source)
    f = _fields(metadata, source)
    with th.device("meta"):
        net = BeliefNetwork(len(f["knowledge_codes"]), len(f["classes"]), f["width"], f["depth"])
    net.load_state_dict({k: v.to(th.float32).clone() for k, v in tensors.items()}, assign=True)
    return FamilyPrior(net, metadata)


def family_prior_id(prior: Any) -> str:
    """A content hash of a family prior (its family, sizes, classes and tensors): 16 hex digits."""
    h = hashlib.sha256(f"{prior.family_name}|{list(prior.sizes)}|{list(prior.classes)}".encode())
    tensors = prior_tensors(prior)
    for name in sorted(tensors):
        h.update(name.encode())
        h.update(tensors[name].numpy().tobytes())
    return h.hexdigest()[:16]


def initial_tensors(family: TaskFamily, size: int) -> dict[str, th.Tensor]:
    """The stored tensors of an agent that knows only what its family assumes (MiniGrid's frame, the goal).

    :return: ``{name: tensor}`` for every name of :data:`TENSORS` (int8 codes ``[n_cells]``).
    """
    codes = np.asarray(family.knowledge(size, 1).codes[0], dtype=np.int8)
    return {"knowledge": th.from_numpy(codes.copy()), "planned": th.from_numpy(codes.copy())}


class FamilyPlanner:
    """The agent's knowledge of its layout and the plan on the prior's belief under it (module docs).

    :param family: the env's task family.
    :param size: the layout's side.
    :param prior: the family's layout prior (``belief(codes)``, ``classes``).
    :param stored: the agent's stored tensors by name (:data:`TENSORS`); this object works on numpy views.
    :param q_table: the agent's table ``[n_states, n_actions]``, replaced in place by each plan.
    :param gamma: discount of the plans.
    :param record: the counter of plans.
    :raises ValueError: stored knowledge of the wrong shape or with codes outside the family's.
    """

    def __init__(self, family: TaskFamily, size: int, prior: Any, stored: dict[str, th.Tensor], q_table: np.ndarray,
                 gamma: float, record: PlanRecord) -> None:
        missing = [name for name in TENSORS if name not in stored]
        if missing:
            raise ValueError(f"a family agent stores its knowledge as tensors; {missing} are missing")
        knowledge, planned = (stored[name].numpy() for name in TENSORS)
        n_cells, n_codes = size * size, len(family.knowledge_codes)
        for what, codes in (("knowledge", knowledge), ("knowledge of the last plan", planned)):
            if codes.shape != (n_cells,) or codes.dtype != np.int8:
                raise ValueError(f"the stored {what} has shape {codes.shape} {codes.dtype}; task family "
                                 f"{family.name!r} at size {size} needs ({n_cells},) int8")
            if codes.min() < 0 or codes.max() >= n_codes:
                raise ValueError(f"the stored {what} holds codes outside 0..{n_codes - 1} "
                                 f"({', '.join(family.knowledge_codes)})")
        self.family, self.size, self.prior, self.gamma, self.record = family, int(size), prior, float(gamma), record
        self.q_table = q_table
        self.tracker = family.knowledge(size, 1)
        self.tracker.codes = knowledge.reshape(1, n_cells)  # the stored tensor, not a copy
        self.planned = planned
        self._free = _free_codes(family)
        self._before = np.empty(n_cells, dtype=np.int8)

    @property
    def knowledge(self) -> np.ndarray:
        """The current knowledge codes ``[n_cells]`` (the family's ``knowledge_codes``), a copy."""
        return self.tracker.codes[0].copy()

    def plan(self) -> None:
        """Plan on the prior's belief under the current knowledge; the plan becomes the agent's table."""
        codes = self.tracker.codes
        belief = self.prior.belief(codes)[0]
        start = self.q_table.max(axis=1) if self.record.plans else None  # the last plan's values
        self.q_table[:] = plan_on_belief(self.family, self.size, codes[0], belief, self.prior.classes, self.gamma,
                                         start)
        self.planned[:] = codes[0]
        self.record.plans += 1

    def observe(self, s: int, next_state: int, reward: float, terminated: bool, ended: bool) -> bool:
        """Learn from one transition; replan on a newly learnt cell that is not the free tile, or at the end of an
        episode that changed the knowledge since the last plan.

        :param s: the state acted in.
        :param next_state: the state reached (the real last one at an episode's end).
        :param reward: the reward received.
        :param terminated: the step terminated the episode (a truncation does not).
        :param ended: the episode ended (terminated or truncated).
        :return: whether the agent planned.
        """
        codes = self.tracker.codes[0]
        self._before[:] = codes
        learnt = bool(self.tracker.observe([s], [next_state], [reward], [terminated])[0])
        due = False
        if learnt:
            changed = codes != self._before
            due = bool((changed & ~np.isin(codes, self._free)).any())
        if not due and ended:
            due = not np.array_equal(codes, self.planned)
        if due:
            self.plan()
        return due

    def known_fraction(self) -> float:
        """Fraction of the cells not unknown."""
        return float((self.tracker.codes[0] != len(self.family.knowledge_codes) - 1).mean())


class FamilyEvaluator:
    """The exact greedy success of a table on a family env's layout (:mod:`gan_transfer.families.exact`).

    The layout is read from the env: a MiniGrid task's ``layout_id``, or a FrozenLake env's current map.

    :param family: the env's family.
    :param env: the agent's VecEnv.
    """

    def __init__(self, family: TaskFamily, env: Any) -> None:
        self.family, self.env = family, env
        self._optimum: dict[str, float] = {}

    def task(self) -> str:
        """The id of the env's current layout."""
        layout = None
        try:
            layout = self.env.get_attr("layout_id", [0])[0]
        except AttributeError:
            pass
        if layout is None:
            from gan_transfer.envs.task import frozen_lake_task

            layout = "".join(frozen_lake_task(self.env).map)
        return "".join(self.family.check_layout(layout))

    def evaluate(self, q_table: np.ndarray, task: str | None = None) -> dict[str, float]:
        """``eval/exact_success`` of the greedy policy and its fraction of the layout's optimum (NaN at 0)."""
        from gan_transfer.families import exact

        layout = self.task() if task is None else task
        model = self.family.exact_model([layout])
        if layout not in self._optimum:
            self._optimum[layout] = float(exact.optimal_value(model, "success")[0])
        value = float(exact.evaluate_greedy(model, np.asarray(q_table)[None]).success[0])
        best = self._optimum[layout]
        return {EXACT_SUCCESS: value, EXACT_SUCCESS_FRACTION: value / best if best > 0 else float("nan")}


def collect(agent: Any, planner: FamilyPlanner, callback: BaseCallback, total_timesteps: int,
            log_interval: int | None) -> None:
    """The family agent's step loop: act epsilon-greedy on the plan, learn from the transition, SB3's callbacks.

    :meth:`QLearning._collect <gan_transfer.agents.q_learning.QLearning._collect>`'s loop and draws (the random
    action drawn only when the agent explores; the greedy action the first among ties), with the planner's
    :meth:`FamilyPlanner.observe` in place of the TD step.
    """
    from gan_transfer.agents.q_learning import _share_locals, end_step, epsilon_greedy_actions, landing

    env, rng, eps_box = agent.env, agent._rng, agent.policy.exploration_box
    rows, n_actions, n_envs = list(agent.q_table), agent.q_table.shape[1], env.num_envs
    states = agent._last_obs.tolist()
    every = agent._eval_every if agent._evaluator is not None else None
    next_eval = (agent.num_timesteps // every + 1) * every if every else total_timesteps + 1
    _share_locals(callback, locals())
    while agent.num_timesteps < total_timesteps:
        agent._current_progress_remaining = progress = 1.0 - agent.num_timesteps / total_timesteps
        eps_box[0] = eps = agent.exploration_schedule(progress)
        chosen = epsilon_greedy_actions(states, rows, rng, eps, n_actions)
        actions = np.array(chosen)
        new_obs, rewards, dones, infos = env.step(actions)
        agent.num_timesteps += n_envs
        next_states, ended, paid = new_obs.tolist(), dones.tolist(), rewards.tolist()
        for i, s in enumerate(states):
            nxt, terminated = landing(i, ended, next_states, infos)
            planner.observe(s, nxt, paid[i], terminated, ended[i])
        if agent.num_timesteps >= next_eval:
            next_eval = agent._evaluate_exactly()
        states = next_states
        if not end_step(agent, callback, locals(), ended, infos, dones, log_interval):
            break
    agent._last_obs = new_obs
    agent.exploration_rate = eps_box[0]
