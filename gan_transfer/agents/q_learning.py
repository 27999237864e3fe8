"""``QLearning``: tabular Q-learning as a Stable-Baselines3 algorithm, with the thesis's L2 baseline.

The step loop works on the numpy table (the view of the policy's buffer) one Python float at a time
and calls the update rules of :mod:`gan_transfer.updates`, so it runs at the speed of SB3's own env
and callback machinery. The L2 baseline (thesis chapter 6) pulls the table toward a fixed target, by
default the mean training table stored in a prior, after each TD step
(:class:`~gan_transfer.agents.prior_terms.L2Pull`). The defaults are
:data:`gan_transfer.presets.TUNED_Q`; :meth:`QLearning.thesis_preset` gives
:data:`~gan_transfer.presets.THESIS_Q`.

An agent saves to a zip of plain JSON and safetensors (:mod:`gan_transfer.agents.serialization`):
``load`` checks the whole file before allocating anything and never unpickles; SB3's own pickled
zips load only with ``trust_pickled_data=True``.
"""

from __future__ import annotations

import inspect
import io
import pathlib
import sys
import time
from collections.abc import Iterable
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, TensorBoardOutputFormat
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import LinearSchedule, check_for_correct_spaces, get_system_info, safe_mean
from torch import nn

from gan_transfer.agents import serialization as ser
from gan_transfer.agents.arguments import check_learn_arguments, check_load_arguments, check_sb3_arguments
from gan_transfer.agents.divergence import check_agent_table
from gan_transfer.agents.policies import QTablePolicy, check_discrete_spaces
from gan_transfer.agents.prior_terms import L2Pull, StepTerm
from gan_transfer.agents.tabular_env import check_tabular_env
from gan_transfer.callbacks.exact_eval import (
    AUTO_POINTS,
    EXACT_SUCCESS,
    EXACT_SUCCESS_FRACTION,
    ExactEvaluator,
    auto_eval_freq,
    check_eval_freq,
)
from gan_transfer.callbacks.family_image import log_family_policy_image
from gan_transfer.callbacks.policy_image import POLICY_IMAGE_TAG, log_policy_image
from gan_transfer.callbacks.writer import has_tensorboard, write_scalars
from gan_transfer.hyperparameters import (
    MAX_ABS_Q,
    MAX_STATS_WINDOW,
    check_choice,
    check_epsilon,
    check_failure_penalty,
    check_fraction,
    check_gamma,
    check_int,
    check_learning_rate,
    check_pull_step,
    check_q_table_values,
    check_q_value,
    check_range,
    check_ucb_bonus,
)
from gan_transfer.presets import THESIS_L2_BETA, THESIS_Q, TUNED_Q, UCB_EXPLORATION, as_kwargs
from gan_transfer.updates import (
    EXPLORATIONS,
    bootstrap_weight,
    check_prior_update,
    effective_horizon,
    explores,
    failure_penalty,
    td_target,
    td_update,
    ucb_step,
    ucb_value_max,
)
from gan_transfer.version import __version__

SelfQLearning = TypeVar("SelfQLearning", bound="QLearning")


class TensorStore(nn.Module):
    """Named CPU tensors that travel in the agent zip's safetensors member (never pickled).

    Buffer names are ``t0, t1, ...`` because state-dict keys of the stored objects may contain dots;
    the real names are kept, in order, in ``names`` (saved by the algorithm as plain data).

    :param names: tensor names.
    :param shapes: their shapes.
    :param dtypes: their dtypes (``str(torch.dtype)`` without the ``torch.`` prefix).
    """

    def __init__(self, names: list[str], shapes: list[list[int]], dtypes: list[str]) -> None:
        super().__init__()
        self.names = list(names)
        for i, (shape, dtype) in enumerate(zip(shapes, dtypes)):
            self.register_buffer(f"t{i}", th.zeros(tuple(shape), dtype=getattr(th, dtype)))

    def _apply(self, fn: Any, recurse: bool = True) -> TensorStore:
        # stays on the CPU, as the Q-table does (``load(device="auto")`` must not move it)
        return self

    def tensor(self, name: str) -> th.Tensor:
        """The stored tensor called ``name``."""
        return getattr(self, f"t{self.names.index(name)}")

    def as_dict(self, prefix: str = "") -> dict[str, th.Tensor]:
        """Tensors whose name starts with ``prefix``, keyed by the name without it."""
        return {n[len(prefix) :]: self.tensor(n) for n in self.names if n.startswith(prefix)}


def _check_table(table: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    values = np.array(table, dtype=np.float64)
    if values.shape != shape:
        raise ValueError(f"{what} has shape {values.shape}, expected {shape}")
    return check_q_table_values(values, what)


#: the stored tensor of UCB's visit counts ``N(s, a)`` (int64, the table's shape)
UCB_COUNTS = "ucb_counts"


def _check_q_init(q_init: Any, exploration: str, gamma: Any) -> str | float | Any:
    """``q_init`` resolved: ``"zeros"``, a float (one value for every entry) or the table as given."""
    if exploration == "ucb":
        check_range(gamma, "gamma (with exploration='ucb')", 0.0, 1.0, high_open=True)
        if q_init is None:
            return ucb_value_max(None, float(gamma))
        if isinstance(q_init, str) or not np.isscalar(q_init):
            raise ValueError(f"exploration='ucb' starts every entry at one optimistic value v_max, which also bounds "
                             f"its targets: pass a number as q_init (or None: 1 / (1 - gamma)), not {q_init!r}")
        return check_range(q_init, "q_init (with exploration='ucb')", 0.0, MAX_ABS_Q, low_open=True)
    if q_init is None or (isinstance(q_init, str) and q_init == "zeros"):
        return "zeros"
    if isinstance(q_init, str):
        raise ValueError(f"q_init is {q_init!r}; expected 'zeros', a number or a table")
    if np.isscalar(q_init) or isinstance(q_init, bool):
        return check_q_value(q_init, "q_init")
    return q_init


def _share_locals(callback: BaseCallback, frame_locals: dict[str, Any]) -> None:
    """Make a step loop's own locals dict the callback's, with the locals it got at training start merged in.

    SB3's algorithms pass ``learn``'s locals to ``on_training_start`` and the step loop's to
    ``update_locals`` at every step, which copies every entry into the former (about 4 % of a tabular
    step). With the loop's own dict as ``callback.locals`` (CPython refreshes it in place at each
    ``locals()`` call), ``update_locals(locals())`` is an update of a dict with itself: free. The
    callback sees the same names and values. Child callbacks (of a ``CallbackList``) keep their dicts.
    """
    for name, value in callback.locals.items():
        frame_locals.setdefault(name, value)
    callback.locals = frame_locals


def epsilon_greedy_actions(states: list[int], rows: list[np.ndarray], rng: np.random.Generator, eps: float,
                           n_actions: int) -> list[int]:
    """Each env's action: a random one with probability ``eps`` (drawn only then, so one env draws what
    ``rng.random(1)`` and ``rng.integers(n, size=1)`` drew), else the first greedy one among ties (as np.argmax)."""
    chosen = []
    for s in states:
        if explores(rng.random(), eps):
            chosen.append(int(rng.integers(n_actions)))
        else:
            row = rows[s].tolist()
            chosen.append(row.index(max(row)))
    return chosen


def landing(i: int, ended: list[bool], next_states: list[int], infos: list[dict]) -> tuple[int, bool]:
    """Env ``i``'s next state and whether it terminated: at an episode's end the real last state (a time limit's
    truncation bootstraps from it; a termination does not)."""
    if ended[i]:
        return int(infos[i]["terminal_observation"]), not infos[i].get("TimeLimit.truncated", False)
    return next_states[i], False


def end_step(agent: Any, callback: BaseCallback, frame_locals: dict[str, Any], ended: list[bool], infos: list[dict],
             dones: np.ndarray, log_interval: int | None) -> bool:
    """SB3's callback protocol after a step (``frame_locals``: the loop's ``locals()``, see :func:`_share_locals`),
    then the ended episodes' bookkeeping. :return: ``False`` when a callback stops training."""
    callback.update_locals(frame_locals)
    go_on = callback.on_step()
    if True in ended:
        agent._end_episodes(infos, dones, log_interval)
    return go_on


def check_env_given(name: str, env: Any, init_setup_model: bool) -> None:
    """An agent built for use needs an env; only SB3's ``load`` builds one without (``_init_setup_model=False``)."""
    if init_setup_model and env is None:
        raise ValueError(f"{name} needs an env (env=None is only for SB3's load)")


def resolve_prior(prior: Any) -> Any:
    """A :class:`~gan_transfer.prior.PolicyGAN` from a path, ``"default"`` or a ``PolicyGAN``."""
    from gan_transfer.prior import PolicyGAN, load_prior

    if isinstance(prior, PolicyGAN):
        return prior
    if isinstance(prior, (str, pathlib.Path)):
        return load_prior(prior)
    raise ValueError(f"prior must be a path, 'default' or a PolicyGAN; got {type(prior).__name__}")


#: Attributes an agent zip does not store as attributes: the spaces, the learning rate, the policy
#: and the tensor list have fields of their own; the rest is SB3 bookkeeping rebuilt by ``__init__``,
#: ``_setup_model`` or ``learn``.
_REBUILT_ATTRIBUTES = frozenset({
    "observation_space", "action_space", "learning_rate", "policy_class", "policy_kwargs",
    "_extra_tensor_names", "_extra_tensor_shapes", "_extra_tensor_dtypes",
    "start_time", "action_noise", "use_sde", "sde_sample_freq", "_last_episode_starts", "_last_original_obs",
})  # fmt: skip


def _pickled_refusal(where: str, opt_in: str) -> str:
    return (
        f"{where} is in Stable-Baselines3's pickled zip format (a 'data' member with cloudpickled fields, "
        f".pth tensors read by torch.load): loading such a file can run code, so it is refused. If you trust "
        f"the file (you saved it yourself, e.g. with an older gan_transfer), use {opt_in}, then save it again "
        "to convert it to the safe format"
    )


def table_companions(q_table: ser.TensorSpec) -> dict[str, ser.TensorSpec]:
    """The extra tensors of the Q-table's shape an agent may store: the L2 target (float64) and UCB's visit counts
    (int64), by their names in a zip."""
    return {ser.EXTRA_PREFIX + name: ser.TensorSpec(ser.EXTRA_PREFIX + name, dtype, q_table.shape)
            for name, dtype in (("l2_target", "float64"), (UCB_COUNTS, "int64"))}


class QLearning(BaseAlgorithm):
    """
    Tabular Q-learning (one shared table for every env of a VecEnv).

    The defaults work for a user who changes nothing: a DQN-like schedule (learning rate 0.1,
    discount 0.99, epsilon from 1 to 0.05 over the first half of training;
    :data:`gan_transfer.presets.TUNED_Q`) solves the classic FrozenLake map within 100k timesteps.
    ``QLearning(env, **QLearning.thesis_preset())`` gives the thesis author's settings instead.

    :param env: the environment (a Discrete-observation, Discrete-action env, a VecEnv, or an id).
    :param policy: ``"QTablePolicy"`` (a keyword, so that SB3's ``load`` can pass it).
    :param learning_rate: TD step size in (0, 1], a float or a schedule of the progress remaining (1 to 0)
        (checked at 1, 0.5 and 0); ``save`` stores a float or SB3's ``ConstantSchedule`` /
        ``LinearSchedule`` and refuses other callables.
    :param gamma: discount factor.
    :param exploration_initial_eps: epsilon at the start of training.
    :param exploration_final_eps: epsilon after ``exploration_fraction`` of training.
    :param exploration_fraction: fraction of ``total_timesteps`` over which epsilon decays linearly.
    :param q_init: how the table starts: ``"zeros"``, a number every entry starts at (optimistic initial
        values: above every true value, e.g. ``1.0`` for FrozenLake's 0/1 reward, they make untried actions
        look best until tried), or a table ``[n_states, n_actions]``. ``None`` (default): zeros, or with
        ``exploration="ucb"`` the paper's ``1 / (1 - gamma)``.
    :param exploration: ``"epsilon"`` (default): epsilon-greedy on the table, with the ``exploration_*``
        schedule. ``"ucb"``: Q-learning with a UCB-style bonus (Jin, Allen-Zhu, Bubeck & Jordan, NeurIPS
        2018), discounted (Dong, Wang, Chen & Wang 2019): visit counts ``N(s, a)``; on the ``k``-th visit the
        step size is ``alpha_k = (H + 1) / (H + k)`` with ``H = 1 / (1 - gamma)`` (``learning_rate`` is
        unused) and the target ``r + b_k + gamma * min(v_max, max Q[s'])`` (no bootstrap into H or G) with
        the bonus ``b_k = ucb_bonus * sqrt(H / k)`` (the papers' log factor and value range folded into
        ``ucb_bonus``; :func:`gan_transfer.updates.ucb_step`). The table starts at ``v_max``, the number
        ``q_init`` (default ``1 / (1 - gamma)``, the largest return of rewards in ``[0, 1]``; ``1.0`` is
        tight for FrozenLake's 0/1 reward and explores far less), and actions are greedy on it: the
        ``exploration_*`` schedule is unused (epsilon 0). The counts are saved with the agent.
    :param ucb_bonus: the bonus scale ``c >= 0`` of ``exploration="ucb"`` (default
        :data:`gan_transfer.presets.UCB_EXPLORATION`).
    :param failure_penalty: extra ``Q[s,a] -= failure_penalty`` on the last step of an episode that
        ended (terminated or truncated) without a positive reward *(author's code: 0.01)*; 0 is off.
    :param l2_target: the L2 baseline's target: ``None`` (off), a table, a prior path, ``"default"``
        or a ``PolicyGAN`` (its ``mean_table``, the mean training table).
    :param l2_beta: the L2 step size (the thesis's 0.5, :data:`gan_transfer.presets.THESIS_L2_BETA`).
    :param l2_mode: ``"whole"`` table, the visited ``"pair"`` (s, a), or the visited ``"row"`` s.
    :param stats_window_size: episodes averaged in ``rollout/ep_rew_mean`` and ``rollout/success_rate``.
    :param tensorboard_log: TensorBoard log folder (``None``: no TensorBoard). With it, ``learn`` also writes
        the exact greedy success of the current table and its fraction of the map's optimum
        (``eval/exact_success``, ``eval/exact_success_fraction``; ``eval/exact_return*`` too under
        ``reward="inverse_steps"``) and the greedy policy drawn on the map (``policy/map``) every
        ``eval_freq`` timesteps, each at the timestep it was computed (and at 0 when training starts
        there). SB3's ``rollout/success_rate`` is the online figure of the epsilon-greedy episodes.
    :param eval_freq: timesteps between two exact evaluations (TensorBoard runs only). ``"auto"``
        (default): :func:`~gan_transfer.callbacks.exact_eval.auto_eval_freq` of the map's states (2,000 on
        4x4, 4,000 on 8x8, 16,000 on 16x16: under 5 % of the learning time), capped in each ``learn`` at its
        budget over :data:`~gan_transfer.callbacks.exact_eval.AUTO_POINTS` (10 points at least, on any map or
        family layout); 0: none. A task family's env (a MiniGrid crossing, a FrozenLake-based family) is
        evaluated by the family's exact model, its ``policy/map`` drawn on the layout; an env whose model is not
        known is not evaluated.
    :param verbose: 0 silent, 1 training logs on stdout.
    :param seed: seed of the agent's generators (exploration) and of the env.
    :param device: accepted for SB3 compatibility; the table always stays on the CPU.
    :param _init_setup_model: build the table now (``False`` for SB3's ``load``, and for a subclass that
        calls ``_setup_model`` at the end of its own ``__init__``, as SB3's algorithms do).
    """

    policy_aliases: ClassVar[dict[str, type[QTablePolicy]]] = {"QTablePolicy": QTablePolicy}
    policy: QTablePolicy

    def __init__(
        self,
        env: GymEnv | str | None,
        policy: str | type[QTablePolicy] = "QTablePolicy",
        learning_rate: float | Schedule = TUNED_Q["learning_rate"],
        gamma: float = TUNED_Q["gamma"],
        exploration_initial_eps: float = TUNED_Q["exploration_initial_eps"],
        exploration_final_eps: float = TUNED_Q["exploration_final_eps"],
        exploration_fraction: float = TUNED_Q["exploration_fraction"],
        q_init: str | float | np.ndarray | None = None,
        failure_penalty: float = TUNED_Q["failure_penalty"],
        l2_target: Any = None,
        l2_beta: float = THESIS_L2_BETA,
        l2_mode: str = "pair",
        exploration: str = "epsilon",
        ucb_bonus: float = UCB_EXPLORATION["ucb_bonus"],
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        eval_freq: int | str = "auto",
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        learning_rate = check_learning_rate(learning_rate)
        eval_freq = check_eval_freq(eval_freq)
        gamma = check_gamma(gamma)
        exploration_initial_eps = check_epsilon(exploration_initial_eps, "exploration_initial_eps")
        exploration_final_eps = check_epsilon(exploration_final_eps, "exploration_final_eps")
        exploration_fraction = check_fraction(exploration_fraction, "exploration_fraction")
        failure_penalty = check_failure_penalty(failure_penalty)
        l2_beta = check_pull_step(l2_beta, "l2_beta")
        stats_window_size = check_int(stats_window_size, "stats_window_size", 1, MAX_STATS_WINDOW)
        check_sb3_arguments(policy, self.policy_aliases, tensorboard_log, verbose, seed, device)
        check_prior_update(l2_mode)
        check_env_given(type(self).__name__, env, _init_setup_model)
        check_tabular_env(env, type(self).__name__)
        exploration = check_choice(exploration, "exploration", EXPLORATIONS)
        ucb_bonus = check_ucb_bonus(ucb_bonus)
        q_init = _check_q_init(q_init, exploration, gamma)
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
        )
        # SB3 only asserts the action space; a tabular agent needs both spaces Discrete.
        if env is not None:
            check_discrete_spaces(self.observation_space, self.action_space)
        self.gamma = float(gamma)
        self.exploration_initial_eps = float(exploration_initial_eps)
        self.exploration_final_eps = float(exploration_final_eps)
        self.exploration_fraction = float(exploration_fraction)
        self.exploration_rate = self.exploration_initial_eps
        self.failure_penalty = float(failure_penalty)
        self.l2_beta = float(l2_beta)
        self.l2_mode = l2_mode
        self.l2_enabled = False
        #: the names, shapes and dtypes of the tensors kept in ``extra_tensors`` (saved as plain data)
        self._extra_tensor_names: list[str] = []
        self._extra_tensor_shapes: list[list[int]] = []
        self._extra_tensor_dtypes: list[str] = []
        self._pending_tensors: dict[str, th.Tensor] = {}
        self._q_init_table: np.ndarray | None = None
        self.exploration = exploration
        self.ucb_bonus = float(ucb_bonus)
        #: how the table started: "zeros", "value" (every entry ``q_init_value``) or "table"
        self.q_init = q_init if isinstance(q_init, str) else "value" if isinstance(q_init, float) else "table"
        self.q_init_value: float | None = q_init if isinstance(q_init, float) else None
        if exploration == "ucb":
            self.exploration_rate = 0.0
        #: episodes seen over the agent's whole life (warm-ups count these; never reset by ``learn``)
        self._episodes_seen = 0
        #: timesteps between two exact evaluations in a TensorBoard run (0: none); ``"auto"`` until the spaces are known
        self.eval_freq: int | str = eval_freq
        #: ``eval_freq="auto"`` was asked for: each ``learn`` also caps the interval to give AUTO_POINTS points
        self._eval_auto = eval_freq == "auto"
        #: the interval of the current ``learn``
        self._eval_every = 0
        self._resolve_eval_freq()
        #: the exact evaluations of the current ``learn`` (TensorBoard runs): ``(timestep, {tag: value})``
        self.exact_evaluations: list[tuple[int, dict[str, float]]] = []
        self._evaluator: ExactEvaluator | None = None
        self._rng_state: dict | None = None
        if not isinstance(q_init, (str, float)):
            self._q_init_table = _check_table(q_init, self._table_shape("q_init"), "q_init")
        if l2_target is not None:
            self._queue_l2_target(l2_target)
        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def thesis_preset() -> dict[str, Any]:
        """The thesis author's Q-learning settings, as keyword arguments.

        Learning rate 0.8, discount 0.95, constant epsilon 0.1, failure penalty 0.01. Use as
        ``QLearning(env, **QLearning.thesis_preset())``.

        :return: a fresh dict of keyword arguments.
        """
        return as_kwargs(THESIS_Q)

    # ----------------------------------------------------------------- set-up and storage

    def _table_shape(self, what: str) -> tuple[int, int]:
        if self.observation_space is None:
            raise ValueError(f"{what} needs an env (its spaces give the table's shape)")
        return int(self.observation_space.n), int(self.action_space.n)

    def _queue_l2_target(self, l2_target: Any) -> None:
        """Check the L2 baseline's target, queue it as a stored tensor and switch the baseline on."""
        target = self._resolve_l2_target(l2_target, self._table_shape("l2_target"))
        self._add_tensor("l2_target", th.from_numpy(target))
        self.l2_enabled = True

    def _resolve_l2_target(self, l2_target: Any, shape: tuple[int, int]) -> np.ndarray:
        if isinstance(l2_target, np.ndarray) or isinstance(l2_target, (list, tuple)):
            return _check_table(l2_target, shape, "l2_target")
        prior = resolve_prior(l2_target)
        self._check_prior_size(prior)
        return _check_table(prior.mean_table, shape, "the prior's mean table")

    def _check_prior_size(self, prior: Any) -> None:
        prior.check_fits(int(self.observation_space.n))

    def _add_tensor(self, name: str, tensor: th.Tensor) -> None:
        tensor = tensor.detach().cpu().contiguous()
        self._extra_tensor_names.append(name)
        self._extra_tensor_shapes.append(list(tensor.shape))
        self._extra_tensor_dtypes.append(str(tensor.dtype).replace("torch.", ""))
        self._pending_tensors[name] = tensor

    def _resolve_eval_freq(self) -> None:
        """``eval_freq="auto"`` becomes the interval of this map size once the spaces are known."""
        if self.eval_freq == "auto" and getattr(self, "observation_space", None) is not None:
            self.eval_freq = auto_eval_freq(int(self.observation_space.n))

    def _setup_model(self) -> None:
        self._resolve_eval_freq()
        self._setup_lr_schedule()
        self.exploration_schedule = LinearSchedule(
            self.exploration_initial_eps, self.exploration_final_eps, self.exploration_fraction
        )
        agent_seq, policy_seq = np.random.SeedSequence(self.seed).spawn(2)
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(self.observation_space, self.action_space, self.lr_schedule,
                                        seed=policy_seq)  # type: ignore[call-arg]
        self.policy.exploration_rate = self.exploration_rate
        self.q_table = self.policy.q_table
        if self._q_init_table is not None:
            self.policy.set_q_table(self._q_init_table)
            self._q_init_table = None
        elif self.q_init_value is not None:
            self.policy.set_q_table(np.full(self.q_table.shape, self.q_init_value))
        if self.exploration == "ucb" and UCB_COUNTS not in self._extra_tensor_names:
            self._add_tensor(UCB_COUNTS, th.zeros(self.q_table.shape, dtype=th.int64))
        self._rng = np.random.default_rng(agent_seq)
        if self._rng_state is not None:
            self._rng.bit_generator.state = self._rng_state
        self.extra_tensors = TensorStore(self._extra_tensor_names, self._extra_tensor_shapes,
                                         self._extra_tensor_dtypes)
        for name, tensor in self._pending_tensors.items():
            self.extra_tensors.tensor(name).copy_(tensor)
        self._pending_tensors = {}
        self._l2_target = self.extra_tensors.tensor("l2_target").numpy() if self.l2_enabled else None
        # a view of the stored counts (set_parameters copies a loaded zip's counts into it in place)
        self._ucb_counts = self.extra_tensors.tensor(UCB_COUNTS).numpy() if self.exploration == "ucb" else None

    def _on_tensors_loaded(self) -> None:
        """Hook run after ``set_parameters`` filled the stored tensors (``load`` included)."""

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        names = ["policy"]
        if self._extra_tensor_names:
            names.append("extra_tensors")
        return names, []

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "q_table",
            "extra_tensors",
            "exploration_schedule",
            "lr_schedule",
            "_rng",
            "_pending_tensors",
            "_q_init_table",
            "_l2_target",
            "_ucb_counts",
            "_evaluator",
            "_eval_every",
            "exact_evaluations",
        ]

    @classmethod
    def _saved_attributes(cls) -> dict[str, ser.Codec]:
        """Every attribute an agent zip stores as JSON, with its codec (what checks it on load).

        The other attributes are rebuilt (:data:`_REBUILT_ATTRIBUTES`: the spaces, the learning rate
        and the tensor list have their own fields; the rest is SB3 bookkeeping that ``learn`` resets)
        or excluded (:meth:`_excluded_save_params`: live objects and tensors). ``save`` refuses an
        attribute that is none of these, so new state is never dropped silently.
        """
        return {
            # constructor arguments: ``load`` passes them back through ``__init__``, which checks them
            "gamma": ser.Float(),
            "exploration_initial_eps": ser.Float(),
            "exploration_final_eps": ser.Float(),
            "exploration_fraction": ser.Float(),
            "failure_penalty": ser.Float(),
            "l2_beta": ser.Float(),
            "l2_mode": ser.Str(),
            "exploration": ser.Str(EXPLORATIONS),
            "ucb_bonus": ser.Float(0.0),
            "_stats_window_size": ser.Int(1, MAX_STATS_WINDOW),
            "tensorboard_log": ser.Optional(ser.Str()),
            "eval_freq": ser.Int(0),
            "_eval_auto": ser.Bool(),
            "verbose": ser.Int(0),
            "seed": ser.Optional(ser.Int(None)),
            # training state
            "l2_enabled": ser.Bool(),
            "q_init": ser.Str(("zeros", "table", "value")),
            "q_init_value": ser.Optional(ser.Float(-MAX_ABS_Q, MAX_ABS_Q)),
            "exploration_rate": ser.Float(0.0, 1.0),
            "num_timesteps": ser.Int(0),
            "_total_timesteps": ser.Int(0),
            "_num_timesteps_at_start": ser.Int(0),
            "_episode_num": ser.Int(0),
            "_episodes_seen": ser.Int(0),
            "_n_updates": ser.Int(0),
            "_current_progress_remaining": ser.Float(),
            "n_envs": ser.Int(1),
            "_last_obs": ser.States(),
            "ep_info_buffer": ser.EpisodeInfos(),
            "ep_success_buffer": ser.Flags(),
            "_rng_state": ser.RngState(),
        }

    @classmethod
    def _constructor_arguments(cls) -> dict[str, str]:
        """Saved attribute -> the ``__init__`` argument that sets it (every class of the MRO)."""
        names: set[str] = set()
        for klass in cls.__mro__:
            if klass is BaseAlgorithm:
                break
            if "__init__" in vars(klass):
                names |= set(inspect.signature(klass.__init__).parameters)
        renamed = {"_stats_window_size": "stats_window_size"}
        # q_init is saved as how the table started ("zeros", "value" with q_init_value, or "table"); the table
        # itself is the saved Q-table
        names.discard("q_init")
        return {attr: renamed.get(attr, attr) for attr in cls._saved_attributes() if renamed.get(attr, attr) in names}

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """Save the agent as a zip of plain JSON and safetensors (:mod:`gan_transfer.agents.serialization`).

        Nothing is pickled, so loading the file cannot run code. The learning rate must be a float
        or a declared schedule (SB3's ``ConstantSchedule`` or ``LinearSchedule``); another callable
        is refused here. A prior, the L2 target and the Q-table go in as tensors.

        :param path: file path (``.zip`` is appended when it has no suffix, as SB3 does; missing
            folders are created) or a writable binary file object.
        :param exclude: extra attribute names not to save (a loaded agent gets their fresh values).
        :param include: attribute names to save although excluded by default.
        :raises ValueError: the learning rate is an undeclared callable, or an attribute has no JSON form.
        """
        self._rng_state = self._rng.bit_generator.state
        self.exploration_rate = self.policy.exploration_rate
        name = type(self).__name__
        learning_rate = ser.encode_learning_rate(self.learning_rate, name)
        schema = self._saved_attributes()
        skipped = set(self._excluded_save_params()) | set(exclude or ())
        skipped -= set(include or ())
        attributes: dict[str, Any] = {}
        for key, value in self.__dict__.items():
            if key in skipped or key in _REBUILT_ATTRIBUTES:
                continue
            if key not in schema:
                raise ValueError(
                    f"{name}.save does not know how to store attribute {key!r} ({type(value).__name__}) as JSON: "
                    f"declare it in {name}._saved_attributes, list it in _excluded_save_params, or pass "
                    f"save(path, exclude=[{key!r}])"
                )
            attributes[key] = schema[key].encode(value, key)
        policy = next((alias for alias, klass in self.policy_aliases.items() if klass is self.policy_class), None)
        if policy is None:
            raise ValueError(f"{name}.save stores only the policies {tuple(self.policy_aliases)} (by name); "
                             f"got {self.policy_class!r}")
        tensors = {ser.Q_TABLE: self.policy.q_table_tensor}
        tensors.update({ser.EXTRA_PREFIX + n: self.extra_tensors.tensor(n) for n in self._extra_tensor_names})
        document = {
            "format": ser.FORMAT,
            "format_version": ser.FORMAT_VERSION,
            "algorithm": name,
            "package_version": __version__,
            "system_info": get_system_info(print_info=False)[0],
            "policy": policy,
            "observation_space": ser.encode_space(self.observation_space, "observation"),
            "action_space": ser.encode_space(self.action_space, "action"),
            "learning_rate": learning_rate,
            "attributes": attributes,
        }
        ser.write_agent_zip(path, document, tensors)

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``, with a raw MiniGrid env refused first (naming the call that makes it tabular).

        :param env: the new env (spaces as the agent's).
        :param force_reset: reset the env before the next ``learn`` (SB3's default).
        """
        check_tabular_env(env, f"{type(self).__name__}.set_env")
        super().set_env(env, force_reset)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfQLearning],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        trust_pickled_data: bool = False,
        **kwargs: Any,
    ) -> SelfQLearning:
        """Load an agent saved by :meth:`save` (SB3's ``load`` signature), checking the whole file first.

        The zip's members, sizes, JSON and tensor header are checked before anything is allocated;
        nothing in it is unpickled. Every problem is a ``ValueError`` naming the file, including a
        zip of another algorithm (``QLearning.load`` on a ``GANQLearning`` zip).

        :param path: path to the zip (tried with ``.zip`` appended when missing) or a binary file object.
        :param env: the env to run on (its spaces must match the saved ones); ``None``: predict only.
        :param device: accepted for SB3 compatibility; the table stays on the CPU.
        :param custom_objects: saved values to replace, by name (e.g. ``{"learning_rate": 0.05}``),
            as in SB3; names the zip does not hold are ignored.
        :param print_system_info: print the saving and the current system's versions.
        :param force_reset: reset the env before the next ``learn`` (SB3's default).
        :param trust_pickled_data: also read zips in Stable-Baselines3's own format (how this package
            saved agents before its safe format): their ``data`` member is cloudpickled and their
            tensors go through ``torch.load``, so **this trusts the file to run no code**. Only for
            files you made; save the loaded agent again to convert it.
        :param kwargs: attributes to change on the loaded model (constructor arguments are checked), e.g.
            ``tensorboard_log``: unlike SB3's ``load``, a path stored in the file (its ``tensorboard_log``) is
            ignored, so a file never chooses where the agent writes; only this argument does.
        :return: the agent; ``learn`` continues from the saved table, counters and generator state.
        """
        check_load_arguments(custom_objects, print_system_info, force_reset, trust_pickled_data, device)
        where = ser.describe(path)
        start = path.tell() if hasattr(path, "seekable") and path.seekable() else None
        with ser.naming(where), ser.open_agent_zip(path) as archive:
            if ser.is_pickled_sb3_zip(archive):
                if not trust_pickled_data:
                    raise ValueError(_pickled_refusal(where, f"{cls.__name__}.load(path, trust_pickled_data=True)"))
                document = None
            else:
                document = ser.read_document(archive, where)
                spaces_lr = cls._check_document(document, where)
                tensors = ser.read_tensors(archive, document["tensors"], where)
        if document is None:
            if start is not None:
                path.seek(start)
            return cls._load_pickled(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)
        with ser.naming(where):  # a saved value that __init__ or a part refuses: the message names the file
            return cls._from_document(document, spaces_lr, tensors, where, env, device, custom_objects or {},
                                      print_system_info, force_reset, kwargs)

    @classmethod
    def _check_document(cls, document: dict[str, Any], where: str) -> tuple[Any, Any, Any]:
        """The class, spaces, learning rate and tensor list of a zip: all checked before tensors are read."""
        held = document["algorithm"]
        if held != cls.__name__:
            raise ValueError(f"{where} holds a {held} agent, not a {cls.__name__}: load it with {held}.load(...)")
        if document["policy"] not in cls.policy_aliases:
            raise ValueError(f"{where} names the policy {document['policy']!r}; {cls.__name__} has "
                             f"{tuple(cls.policy_aliases)}")
        observation_space = ser.decode_space(document["observation_space"], "observation", ser.MAX_N_STATES)
        action_space = ser.decode_space(document["action_space"], "action", ser.MAX_N_ACTIONS)
        check_discrete_spaces(observation_space, action_space)
        learning_rate = ser.decode_learning_rate(document["learning_rate"])
        specs: list[ser.TensorSpec] = document["tensors"]
        expected_q = ser.TensorSpec(ser.Q_TABLE, "float64", (int(observation_space.n), int(action_space.n)))
        if not specs or specs[0] != expected_q:
            raise ValueError(f"{where}: the first tensor must be the Q-table, {expected_q.as_json()} for its spaces; "
                             f"got {specs[0].as_json() if specs else 'none'}")
        odd = [s.name for s in specs[1:] if not s.name.startswith(ser.EXTRA_PREFIX)]
        if odd:
            raise ValueError(f"{where}: tensors {odd[:5]} are neither the Q-table nor extra tensors ('extra.<name>')")
        cls._check_extra_specs(document, specs[1:], where)
        return observation_space, action_space, learning_rate

    @classmethod
    def _check_extra_specs(cls, document: dict[str, Any], extras: list[ser.TensorSpec], where: str) -> None:
        """The extra tensors a zip declares, against what this class stores, before any is read: the L2 target and
        UCB's visit counts, each of the Q-table's shape (so a load reads at most three tables)."""
        ser.check_declared_extras(extras, table_companions(document["tensors"][0]), {}, f"a {cls.__name__} agent",
                                  where)

    @classmethod
    def _from_document(
        cls: type[SelfQLearning],
        document: dict[str, Any],
        spaces_lr: tuple[Any, Any, Any],
        tensors: dict[str, th.Tensor],
        where: str,
        env: GymEnv | None,
        device: th.device | str,
        custom_objects: dict[str, Any],
        print_system_info: bool,
        force_reset: bool,
        kwargs: dict[str, Any],
    ) -> SelfQLearning:
        """Build the agent as SB3's ``load`` does: bare ``cls(...)``, restore attributes, ``_setup_model``, tensors."""
        observation_space, action_space, learning_rate = spaces_lr
        attributes = ser.decode_attributes(document["attributes"], cls._saved_attributes(), where)
        attributes.pop("tensorboard_log", None)  # a file never chooses a path: only load(..., tensorboard_log=...)
        # SB3's custom_objects: replace saved values by name (the user's own objects, so not decoded)
        for key, value in custom_objects.items():
            if key == "learning_rate":
                learning_rate = value
            elif key == "observation_space":
                observation_space = value
            elif key == "action_space":
                action_space = value
            elif key in attributes:
                attributes[key] = value
        if print_system_info:
            print("== SAVED MODEL SYSTEM INFO ==")
            print("\n".join(f"- {k}: {v}" for k, v in document["system_info"].items()))
            print("== CURRENT SYSTEM INFO ==")
            get_system_info()
        if env is not None:
            check_tabular_env(env, f"{cls.__name__}.load")
            env = cls._wrap_env(env, attributes.get("verbose", 0))
            check_for_correct_spaces(env, observation_space, action_space)
            if force_reset:
                attributes["_last_obs"] = None  # the env is reset before training (SB3 issue #597)
            attributes["n_envs"] = env.num_envs
        arguments = cls._constructor_arguments()
        init_kwargs = {arguments[k]: v for k, v in attributes.items() if k in arguments}
        init_kwargs["learning_rate"] = learning_rate
        # the user's overrides of constructor arguments go through __init__'s checks too
        init_names = set(arguments.values()) | {"learning_rate"}
        init_kwargs.update({k: v for k, v in kwargs.items() if k in init_names})
        model = cls(policy=document["policy"], env=env, device=device, _init_setup_model=False, **init_kwargs)
        state = {k: v for k, v in attributes.items() if k not in arguments}
        for key in ("ep_info_buffer", "ep_success_buffer"):
            if key in state:
                state[key] = ser.restore_deque(state[key], model._stats_window_size)
        model.__dict__.update(state)
        model.__dict__.update({k: v for k, v in kwargs.items() if k not in init_names})
        ser.check_last_obs(model._last_obs, int(observation_space.n), int(model.n_envs), where)
        if env is None:
            model.observation_space, model.action_space = observation_space, action_space
        extras = document["tensors"][1:]
        model._extra_tensor_names = [s.name[len(ser.EXTRA_PREFIX):] for s in extras]
        model._extra_tensor_shapes = [list(s.shape) for s in extras]
        model._extra_tensor_dtypes = [s.dtype for s in extras]
        target = ser.TensorSpec(ser.EXTRA_PREFIX + "l2_target", "float64", document["tensors"][0].shape)
        has_target = target.name in [s.name for s in extras]
        if model.l2_enabled != has_target or (has_target and target not in extras):
            raise ValueError(f"{where}: l2_enabled is {model.l2_enabled} but the zip "
                             f"{'holds' if has_target else 'lacks'} an l2_target tensor ({target.as_json()})")
        counts = ser.TensorSpec(ser.EXTRA_PREFIX + UCB_COUNTS, "int64", document["tensors"][0].shape)
        has_counts = counts.name in [s.name for s in extras]
        if (model.exploration == "ucb") != has_counts or (has_counts and counts not in extras):
            raise ValueError(f"{where}: exploration is {model.exploration!r} but the zip "
                             f"{'holds' if has_counts else 'lacks'} the UCB visit counts ({counts.as_json()})")
        model._setup_model()
        model.set_parameters(model._parameters_from(tensors, exact_match=True, where=where), exact_match=True)
        if has_counts and (model._ucb_counts < 0).any():
            raise ValueError(f"{where}: the UCB visit counts hold negative values")
        return model

    @classmethod
    def _load_pickled(
        cls: type[SelfQLearning],
        path: Any,
        env: GymEnv | None,
        device: th.device | str,
        custom_objects: dict[str, Any] | None,
        print_system_info: bool,
        force_reset: bool,
        **kwargs: Any,
    ) -> SelfQLearning:
        """A zip in SB3's pickled format, read by SB3's own reader (the caller trusts the file).

        Builds the model as SB3's ``BaseAlgorithm.load`` does, without its DQN retry, so a
        ``ValueError`` raised while loading reaches the caller as it is.
        """
        data, params, _ = load_from_zip_file(path, device=device, custom_objects=custom_objects,
                                             print_system_info=print_system_info)
        where = ser.describe(path)
        if data is None or not params:
            raise ValueError(f"{where} has no 'data' or no parameters; it is not an SB3 agent zip")
        # this package's own pickled zips: a GANQLearning zip carries the prior's metadata
        held = "GANQLearning" if "_prior_metadata" in data else "QLearning"
        family = next(k.__name__ for k in cls.__mro__ if k.__name__ in ("GANQLearning", "QLearning"))
        if held != family:
            raise ValueError(f"{where} holds a {held} agent, not a {cls.__name__}: load it with {held}.load(...)")
        if "observation_space" not in data or "action_space" not in data:
            raise ValueError(f"{where} does not record its observation and action spaces")
        data.pop("tensorboard_log", None)  # a file never chooses a path
        if env is not None:
            env = cls._wrap_env(env, data.get("verbose", 0))
            check_for_correct_spaces(env, data["observation_space"], data["action_space"])
            if force_reset:
                data["_last_obs"] = None
            data["n_envs"] = env.num_envs
        model = cls(policy=data["policy_class"], env=env, device=device, _init_setup_model=False)
        model.__dict__.update(data)
        model.__dict__.update(kwargs)
        model._setup_model()
        model.set_parameters(params, exact_match=True, device=device)
        return model

    def _parameters_from(self, tensors: dict[str, th.Tensor], exact_match: bool, where: str) -> dict[str, dict]:
        """The ``get_parameters()``-style dict of this agent filled from a zip's tensors (names and shapes checked)."""
        extras = {n[len(ser.EXTRA_PREFIX):]: t for n, t in tensors.items() if n != ser.Q_TABLE}
        mine = self._extra_tensor_names
        if exact_match and set(extras) != set(mine):
            missing, extra = sorted(set(mine) - set(extras)), sorted(set(extras) - set(mine))
            raise ValueError(f"{where}: its extra tensors differ from this agent's (missing {missing[:5]}, "
                             f"unexpected {extra[:5]}); pass exact_match=False to load only the shared ones")
        q = tensors[ser.Q_TABLE]
        if tuple(q.shape) != self.q_table.shape:
            raise ValueError(f"{where}: its Q-table has shape {tuple(q.shape)}; this agent's is {self.q_table.shape}")
        params: dict[str, dict] = {"policy": {"q_table_tensor": q}}
        if mine:
            store = {}
            for i, name in enumerate(mine):
                if name not in extras:
                    continue
                ours, theirs = self.extra_tensors.tensor(name), extras[name]
                if ours.shape != theirs.shape or ours.dtype != theirs.dtype:
                    raise ValueError(f"{where}: tensor {name!r} is {theirs.dtype} {tuple(theirs.shape)}; this "
                                     f"agent's is {ours.dtype} {tuple(ours.shape)}")
                store[f"t{i}"] = theirs
            params["extra_tensors"] = store
        return params

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, dict],
        exact_match: bool = True,
        device: th.device | str = "auto",
        trust_pickled_data: bool = False,
    ) -> None:
        """Load the table (and stored tensors) from a zip or a ``get_parameters()`` dict (SB3 semantics).

        The table is copied in place, so the numpy view the agent updates stays valid. A zip is
        checked as in :meth:`load` (its tensor names and shapes must fit this agent).

        :param load_path_or_dict: a zip saved by :meth:`save` (path or file object), or a dict
            ``{"policy": state_dict, "extra_tensors": state_dict}`` as :meth:`get_parameters` returns.
        :param exact_match: every tensor of this agent must be given (else only the given ones load).
        :param device: accepted for SB3 compatibility; the table stays on the CPU.
        :param trust_pickled_data: also read zips in SB3's own format (tensors through
            ``torch.load``); this trusts the file, see :meth:`load`.
        """
        if isinstance(load_path_or_dict, dict):
            super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)
        else:
            path = load_path_or_dict
            where = ser.describe(path)
            start = path.tell() if hasattr(path, "seekable") and path.seekable() else None
            params = None
            with ser.open_agent_zip(path) as archive:
                if ser.is_pickled_sb3_zip(archive):
                    if not trust_pickled_data:
                        raise ValueError(_pickled_refusal(where, "set_parameters(path, trust_pickled_data=True)"))
                else:
                    document = ser.read_document(archive, where)
                    specs: list[ser.TensorSpec] = document["tensors"]
                    if not specs or specs[0].name != ser.Q_TABLE:
                        raise ValueError(f"{where}: the first tensor must be the Q-table")
                    tensors = ser.read_tensors(archive, specs, where)
                    params = self._parameters_from(tensors, exact_match, where)
            if params is None:
                if start is not None:
                    path.seek(start)
                super().set_parameters(path, exact_match=exact_match, device=device)
            else:
                super().set_parameters(params, exact_match=exact_match, device=device)
        self._on_tensors_loaded()

    def get_parameters(self) -> dict[str, dict]:
        """The agent's tensors as state dicts: ``{"policy": {"q_table_tensor": ...}, "extra_tensors": {...}}``.

        :return: a dict :meth:`set_parameters` accepts.
        """
        return super().get_parameters()

    def hyperparameters(self) -> dict[str, float | int | str | bool]:
        """The settings this agent uses, and only those, flat and TensorBoard-friendly (also logged as hparams).

        Epsilon-greedy exploration gives its learning rate and ``exploration_*`` schedule; UCB its bonus
        and ``v_max`` (``q_init_value``; it has no learning rate and no schedule). ``init`` is how the
        table really starts (:meth:`initialisation`); the L2 baseline's settings appear only when it is on.

        :return: name -> value (str, float, int or bool).
        """
        hp: dict[str, float | int | str | bool] = {"algo": type(self).__name__, "gamma": self.gamma,
                                                   "exploration": self.exploration}
        if self.exploration == "ucb":
            hp["ucb_bonus"] = self.ucb_bonus
        else:
            lr = self.learning_rate if not callable(self.learning_rate) else repr(self.learning_rate)
            hp.update(learning_rate=lr, exploration_initial_eps=self.exploration_initial_eps,
                      exploration_final_eps=self.exploration_final_eps,
                      exploration_fraction=self.exploration_fraction)
        hp["failure_penalty"] = self.failure_penalty
        hp.update(self.initialisation())
        if self.l2_enabled:
            hp.update(l2_beta=self.l2_beta, l2_mode=self.l2_mode)
        hp.update(eval_freq=int(self.eval_freq) if isinstance(self.eval_freq, int) else str(self.eval_freq),
                  n_envs=int(self.n_envs), seed=-1 if self.seed is None else int(self.seed))
        return hp

    def initialisation(self) -> dict[str, float | str]:
        """How the table starts: ``{"init": "zeros" | "value" | "table"}``, with ``q_init_value`` for a value.

        :return: the ``init`` entry of :meth:`hyperparameters` (and ``q_init_value`` when every entry starts
            at one number).
        """
        if self.q_init == "value":
            return {"init": "value", "q_init_value": float(self.q_init_value)}
        return {"init": self.q_init}

    # ----------------------------------------------------------------- training

    def _step_terms(self) -> list[StepTerm]:
        """The terms applied after each TD step, in order, built from the current settings when ``learn`` starts.

        :return: the L2 pull when the baseline is on (and its step is not 0), else nothing.
        """
        if not self.l2_enabled or self.l2_beta == 0.0:
            return []
        return [L2Pull(self.q_table, self._l2_target, self.l2_beta, self.l2_mode)]

    def _before_training(self, total_timesteps: int) -> None:
        """Hook run once per ``learn`` before the step loop (the GAN agent's global search)."""

    def _log_hparams(self) -> None:
        if any(isinstance(f, TensorBoardOutputFormat) for f in self.logger.output_formats):
            metrics = {"rollout/ep_rew_mean": 0.0, "rollout/success_rate": 0.0}
            if self._evaluator is not None:
                metrics.update({EXACT_SUCCESS: 0.0, EXACT_SUCCESS_FRACTION: 0.0})
            self.logger.record("hparams", HParam(self.hyperparameters(), metrics),
                               exclude=("stdout", "log", "json", "csv"))

    def _exact_evaluator(self) -> ExactEvaluator | None:
        """The exact evaluation of this ``learn``: only with TensorBoard, ``eval_freq > 0`` and a known model."""
        self._resolve_eval_freq()
        if not self.eval_freq or not has_tensorboard(self.logger):
            return None
        evaluator: Any = ExactEvaluator.for_env(self.env)
        if evaluator is None:  # a task family's env: the family's exact model
            from gan_transfer.agents import family_conditional as fc

            try:
                family = fc.env_family(self.env)
            except ValueError:
                family = None
            if family is not None:
                evaluator = fc.FamilyEvaluator(family, self.env)
        if evaluator is None and self.verbose >= 1:
            print(f"{type(self).__name__}: the env's model is not known (not a FrozenLake env nor a task family's): "
                  "no eval/exact_* in TensorBoard")
        return evaluator

    def _eval_interval(self, total_timesteps: int) -> int:
        """This ``learn``'s interval: ``eval_freq``, capped under ``"auto"`` to give at least
        :data:`~gan_transfer.callbacks.exact_eval.AUTO_POINTS` points within the call's budget."""
        every = int(self.eval_freq)
        if self._eval_auto:
            every = min(every, max(1, (int(total_timesteps) - int(self.num_timesteps)) // AUTO_POINTS))
        return every

    def _evaluate_exactly(self) -> int:
        """Evaluate the current table exactly, write it and the policy image at this timestep.

        :return: the next timestep to evaluate at (the next multiple of ``eval_freq``).
        """
        from gan_transfer.agents import family_conditional as fc

        step = int(self.num_timesteps)
        task = self._evaluator.task()
        values = self._evaluator.evaluate(self.q_table, task)
        write_scalars(self.logger, values, step)
        if isinstance(self._evaluator, fc.FamilyEvaluator):  # a task family's layout
            log_family_policy_image(self.logger, POLICY_IMAGE_TAG, self._evaluator.family, task, self.q_table,
                                    self._knowledge_codes(), step)
        else:
            log_policy_image(self.logger, POLICY_IMAGE_TAG, task.map, self.q_table, self._knowledge_codes(), step)
        self.exact_evaluations.append((step, values))
        return (step // self._eval_every + 1) * self._eval_every

    def _knowledge_codes(self) -> np.ndarray | None:
        """What the agent knows of its map, as tile codes (``None``: it tracks nothing; the GAN agent's override)."""
        return None

    def learn(
        self: SelfQLearning,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 100,
        tb_log_name: str = "QLearning",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfQLearning:
        """
        Train for ``total_timesteps`` env steps (summed over the envs of a VecEnv), SB3 semantics.

        :param total_timesteps: env steps to train for (a lower bound, as in SB3).
        :param callback: an SB3 callback, a list of them, or a function ``(locals, globals) -> bool``.
        :param log_interval: episodes between two log dumps (``None``: only at the end).
        :param tb_log_name: the run's name under ``tensorboard_log``.
        :param reset_num_timesteps: start the timestep counter (and the schedules) from 0.
        :param progress_bar: show a tqdm/rich progress bar.
        :return: the trained agent.
        """
        if self.env is None:
            raise ValueError("this agent has no env; pass one to load(...) or call set_env(env) first")
        total_timesteps = check_learn_arguments(total_timesteps, log_interval, tb_log_name, reset_num_timesteps,
                                                progress_bar)
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        callback.on_training_start(locals(), globals())
        self._evaluator = self._exact_evaluator()
        self._eval_every = self._eval_interval(total_timesteps) if self._evaluator is not None else 0
        self.exact_evaluations = []
        self._log_hparams()
        self._before_training(total_timesteps)
        if self._evaluator is not None and self.num_timesteps == 0:
            self._evaluate_exactly()  # the table training starts from (a conditional agent's: the proposal)
        if self.num_timesteps < total_timesteps:
            self._collect(callback, total_timesteps, log_interval)
        check_agent_table(self)  # a NaN table stops learn before anything is saved (also at episode ends)
        self.dump_logs()
        callback.on_training_end()
        return self

    def _collect(self, callback: BaseCallback, total_timesteps: int, log_interval: int | None) -> None:
        """The step loop: act, step the env, TD update (+ the step terms), SB3's callback protocol.

        Kept small on purpose: ``callback.update_locals(locals())`` refreshes every local at every step
        (in place: :func:`_share_locals`). Per transition it works on Python numbers (the VecEnv's
        arrays as lists, a row of the table as a list, one entry through a memoryview of its buffer),
        which costs less than numpy's scalar indexing. The random action is drawn only when the agent
        explores, so with one env the agent draws what ``rng.random(1)`` and ``rng.integers(n, size=1)``
        drew before.
        """
        env, rng, terms, eps_box = self.env, self._rng, tuple(self._step_terms()), self.policy.exploration_box
        rows, table, n_actions = list(self.q_table), memoryview(self.q_table), self.q_table.shape[1]
        gamma, penalty, n_envs = self.gamma, self.failure_penalty, env.num_envs
        lr = None if callable(self.learning_rate) else float(self.learning_rate)  # None: read the schedule
        lr_schedule = self.lr_schedule if lr is None else None
        ucb = self._ucb_counts is not None  # UCB: greedy, count-based step and bonus, bounded bootstrap
        if ucb:
            counts, horizon, bonus_scale = memoryview(self._ucb_counts), effective_horizon(gamma), self.ucb_bonus
            v_max = ucb_value_max(self.q_init_value, gamma)
        states = self._last_obs.tolist()
        # the next exact evaluation's timestep (never, without one)
        every = self._eval_every if self._evaluator is not None else None
        next_eval = (self.num_timesteps // every + 1) * every if every else total_timesteps + 1
        _share_locals(callback, locals())
        while self.num_timesteps < total_timesteps:
            self._current_progress_remaining = progress = 1.0 - self.num_timesteps / total_timesteps
            eps_box[0] = eps = 0.0 if ucb else self.exploration_schedule(progress)
            chosen = epsilon_greedy_actions(states, rows, rng, eps, n_actions)
            actions = np.array(chosen)
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += n_envs
            if lr_schedule is not None:
                lr = lr_schedule(progress)
            next_states, ended, paid = new_obs.tolist(), dones.tolist(), rewards.tolist()
            for i, s in enumerate(states):
                a, r = chosen[i], paid[i]
                nxt, terminated = landing(i, ended, next_states, infos)
                if ucb:
                    counts[s, a] = k = counts[s, a] + 1
                    alpha, bonus = ucb_step(k, horizon, bonus_scale)
                    value = td_update(table[s, a], td_target(r + bonus, min(v_max, max(rows[nxt].tolist())), gamma,
                                                             bootstrap_weight(terminated)), alpha)
                else:
                    value = td_update(table[s, a], td_target(r, max(rows[nxt].tolist()), gamma,
                                                             bootstrap_weight(terminated)), lr)
                if penalty and ended[i]:
                    value = failure_penalty(value, penalty, True, r > 0.0)
                table[s, a] = value
                for term in terms:
                    term.step(s, a, self._episodes_seen, progress)
            if self.num_timesteps >= next_eval:
                next_eval = self._evaluate_exactly()
            states = next_states
            if not end_step(self, callback, locals(), ended, infos, dones, log_interval):
                break
        table.release()
        if ucb:
            counts.release()
        self._last_obs = new_obs
        self.exploration_rate = eps_box[0]

    def _end_episodes(self, infos: list[dict], dones: np.ndarray, log_interval: int | None) -> None:
        # Monitor's episode record and the success flag only appear at an episode's end
        self._update_info_buffer(infos, dones)
        self._count_episodes(int(np.count_nonzero(dones)), log_interval)
        check_agent_table(self)

    def _count_episodes(self, n_done: int, log_interval: int | None) -> None:
        for _ in range(n_done):
            self._episode_num += 1
            self._episodes_seen += 1
            if log_interval is not None and self._episode_num % log_interval == 0:
                self.dump_logs()

    def dump_logs(self) -> None:
        """Write the training logs (SB3's names: ``rollout/ep_rew_mean``, ``rollout/success_rate``, ...)."""
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        if self.ep_info_buffer:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        if self.ep_success_buffer:
            self.logger.record("rollout/success_rate", safe_mean(self.ep_success_buffer))
        self.logger.record("rollout/exploration_rate", self.policy.exploration_rate)
        self.logger.record("train/learning_rate", self.lr_schedule(self._current_progress_remaining))
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)

    def predict(
        self,
        observation: np.ndarray | int,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Actions from the table (SB3 semantics; see :meth:`QTablePolicy.predict`).

        :param observation: a state index or a batch ``[n]``.
        :param state: unused.
        :param episode_start: unused.
        :param deterministic: greedy if ``True``; else epsilon-greedy with the current exploration rate.
        :return: actions and ``state``.
        """
        return self.policy.predict(observation, state, episode_start, deterministic)

