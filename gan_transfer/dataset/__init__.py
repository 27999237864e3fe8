"""The policy dataset: Q-learning (or value iteration) on every map, fast, locally or on Ray."""

from gan_transfer.dataset.build import Dataset, build_dataset, load_dataset
from gan_transfer.dataset.engine import QLearningResult, run_seed, train_q_learning

__all__ = ["Dataset", "QLearningResult", "build_dataset", "load_dataset", "run_seed", "train_q_learning"]
