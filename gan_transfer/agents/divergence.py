"""The agents' NaN guard: a table that turned NaN or infinite stops ``learn`` with an error naming the settings.

The settings are bounded (:mod:`gan_transfer.hyperparameters`), but the thesis's unbounded discriminator
step (``prior_max_step=None``) or a callback that writes into the table can still diverge it. ``learn``
checks the table at every episode end and when it returns (:func:`check_agent_table`), so a diverged
agent never reaches ``save`` from ``learn``; ``save`` refuses a non-finite table too
(:func:`gan_transfer.agents.serialization.write_agent_zip`). The check costs one ``np.isfinite`` over the
table per episode end, not per step.
"""

from __future__ import annotations

from typing import Any

from gan_transfer.hyperparameters import check_finite_table


def divergence_settings(agent: Any) -> dict[str, Any]:
    """The settings of ``agent`` that move its table, as they are now (those switched on only).

    :param agent: a :class:`~gan_transfer.agents.QLearning` or ``GANQLearning``.
    :return: ``{name: value}``, in the order of the update: TD, penalty, L2 pull, proposal pull, discriminator.
    """
    settings: dict[str, Any] = {}
    if getattr(agent, "exploration", "epsilon") == "ucb":
        settings["ucb_bonus"] = agent.ucb_bonus
        settings["q_init"] = agent.q_init_value
    else:
        lr = agent.learning_rate
        settings["learning_rate"] = lr if not callable(lr) else repr(lr)
    settings["gamma"] = agent.gamma
    if agent.failure_penalty:
        settings["failure_penalty"] = agent.failure_penalty
    if getattr(agent, "l2_enabled", False):
        settings["l2_beta"] = agent.l2_beta
    if getattr(agent, "_query", None) is not None and getattr(agent, "proposal_beta", 0.0):
        settings["proposal_beta"] = agent.proposal_beta
    if getattr(agent, "prior_update", None) is not None and getattr(agent, "prior_beta", 0.0):
        settings["prior_beta"] = agent.prior_beta
        settings["prior_max_step"] = agent.prior_max_step
    return settings


def check_agent_table(agent: Any) -> None:
    """Raise :class:`~gan_transfer.hyperparameters.DivergedError` if the agent's table is not finite.

    :param agent: the agent (its ``q_table`` and ``num_timesteps`` are read).
    """
    check_finite_table(agent.q_table, divergence_settings(agent),
                       f"after {agent.num_timesteps:,} timesteps of {type(agent).__name__}.learn")
