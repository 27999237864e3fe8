"""gan_transfer: transfer learning in RL with generative adversarial networks (FrozenLake).

Importing the package registers ``RandomisedFrozenLake-v0`` with gymnasium.
"""

import gymnasium as gym

from gan_transfer.version import __version__

ENV_ID = "RandomisedFrozenLake-v0"

if ENV_ID not in gym.registry:
    gym.register(
        id=ENV_ID,
        entry_point="gan_transfer.envs.randomised_frozen_lake:RandomisedFrozenLakeEnv",
        max_episode_steps=100,
    )

__all__ = ["ENV_ID", "__version__"]
