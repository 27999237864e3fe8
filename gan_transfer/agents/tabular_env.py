"""The check that an env given to a tabular agent is tabular, with the one call that makes a MiniGrid env so.

A MiniGrid env (``gym.make("MiniGrid-...")``) observes an image and a mission (a ``Dict`` space): SB3 fails on it
deep inside its own wrapping (``TypeError: 'NoneType' object is not iterable``). :func:`check_tabular_env` refuses
it first and names :class:`~gan_transfer.families.minigrid_env.MiniGridTask`, which makes any square MiniGrid env
tabular (one pinned layout, a ``Discrete`` state, the three movement actions).
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces

#: the call that makes a MiniGrid env tabular, as the errors name it
MINIGRID_TASK_CALL = ("from gan_transfer.families.minigrid_env import MiniGridTask; "
                      "env = MiniGridTask(env, layout_seed=0)")


def _first_env(env: Any) -> Any:
    """A VecEnv's first env when it holds them (DummyVecEnv), else the env itself."""
    envs = getattr(env, "envs", None)
    return envs[0] if isinstance(envs, list) and envs else env


def is_raw_minigrid(env: Any) -> bool:
    """Whether ``env`` (wrapped, or a DummyVecEnv of one) is a MiniGrid env that is not made tabular.

    :param env: a gymnasium env, an SB3 VecEnv or an env id.
    """
    if isinstance(env, str):
        return env.startswith("MiniGrid-") or env.startswith("minigrid:")
    first = _first_env(env)
    base = getattr(first, "unwrapped", None)
    if base is None or not type(base).__module__.startswith("minigrid"):
        return False
    return not isinstance(getattr(first, "observation_space", None), spaces.Discrete)


def check_tabular_env(env: Any, who: str) -> None:
    """Refuse a raw MiniGrid env before SB3 wraps it, naming the call that makes it tabular.

    :param env: the env given to the agent (a gymnasium env, a VecEnv, an env id or ``None``).
    :param who: the agent or call, for the message (``"QLearning"``, ``"GANQLearning.set_env"``).
    :raises ValueError: a MiniGrid env whose observation is not ``Discrete``.
    """
    if env is not None and is_raw_minigrid(env):
        what = repr(env) if isinstance(env, str) else "a MiniGrid env"
        raise ValueError(f"{who} is tabular (Discrete observations); {what} observes an image and a mission. "
                         f"Make it tabular with one call: {MINIGRID_TASK_CALL} (the layout of MiniGrid's "
                         "reset(seed=0), pinned), or use a family env, gym.make('gan_transfer/<family>-v0')")
