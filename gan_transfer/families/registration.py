"""The gymnasium ids of the built-in task families, registered by entry-point strings (MiniGrid is not imported).

``gan_transfer/<family>-v0`` for every MiniGrid family (``gan_transfer/LavaCrossingS9N2-v0``, ...), made by
:func:`gan_transfer.families.minigrid_env.make_minigrid_task`: ``gym.make("gan_transfer/LavaGapS5-v0",
layout_seed=3)``. FrozenLake's id, ``RandomisedFrozenLake-v0``, is registered by :mod:`gan_transfer` itself.
"""

from __future__ import annotations

import gymnasium as gym

from gan_transfer.families.minigrid import MINIGRID_IDS

ENTRY_POINT = "gan_transfer.families.minigrid_env:make_minigrid_task"


def env_id(family: str) -> str:
    """The registered gymnasium id of a MiniGrid family: ``gan_transfer/<family>-v0``."""
    return f"gan_transfer/{family}-v0"


def register_envs() -> tuple[str, ...]:
    """Register every MiniGrid family's id (again is a no-op); return the ids."""
    ids = []
    for family in MINIGRID_IDS:
        name = env_id(family)
        if name not in gym.registry:
            # no TimeLimit: MiniGrid's env truncates at its own max_steps
            gym.register(id=name, entry_point=ENTRY_POINT, kwargs={"family": family}, max_episode_steps=None)
        ids.append(name)
    return tuple(ids)
