"""gan_transfer: transfer learning in RL with generative adversarial networks (FrozenLake).

Importing the package registers ``RandomisedFrozenLake-v0`` and the task families' ids
(``gan_transfer/LavaCrossingS9N2-v0``, ...) with gymnasium.
"""

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

from gan_transfer.version import __version__

ENV_ID = "RandomisedFrozenLake-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="gan_transfer.envs.randomised_frozen_lake:RandomisedFrozenLakeEnv",
        # the limit follows the map's size (25 n steps), which the registration cannot see: make applies
        # SizedTimeLimit outside its own TimeLimit, and it yields to an explicit max_episode_steps
        max_episode_steps=None,
        additional_wrappers=(WrapperSpec("SizedTimeLimit", "gan_transfer.envs.step_limit:SizedTimeLimit", {}),),
    )

# the task families' ids (gan_transfer/LavaCrossingS9N2-v0, ...), by entry-point strings: MiniGrid is not imported
from gan_transfer.families.registration import register_envs as _register_family_envs  # noqa: E402

_register_family_envs()

#: Exported lazily (module ``__getattr__``), so ``import gan_transfer`` stays light: it only registers the env.
_LAZY_AGENTS = ("QLearning", "GANQLearning")


def __getattr__(name: str):
    if name in _LAZY_AGENTS:
        from gan_transfer import agents

        return getattr(agents, name)
    raise AttributeError(f"module 'gan_transfer' has no attribute {name!r}")


__all__ = ["ENV_ID", "GANQLearning", "QLearning", "__version__"]
