"""SB3 callbacks for tabular agents: reward curves, exact values, prior scores, Q-table images."""

from gan_transfer.callbacks.tensorboard import (
    THESIS_WINDOW,
    ExactValueCallback,
    PriorScoreCallback,
    QTableImageCallback,
    RewardCurveCallback,
)

__all__ = ["THESIS_WINDOW", "ExactValueCallback", "PriorScoreCallback", "QTableImageCallback", "RewardCurveCallback"]
