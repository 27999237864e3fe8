"""SB3-compatible tabular agents: ``QLearning`` (vanilla and L2 baselines) and ``GANQLearning``."""

from gan_transfer.agents.gan_q_learning import GANQLearning
from gan_transfer.agents.policies import QTablePolicy
from gan_transfer.agents.q_learning import QLearning

__all__ = ["GANQLearning", "QLearning", "QTablePolicy"]
