"""SB3 callbacks for tabular agents: reward curves, exact values, prior scores, Q-table and policy images.

Every callback writes its TensorBoard points at the timestep it computed them. The agents themselves log,
with TensorBoard, the exact evaluation (``eval/exact_success``, ``eval/exact_success_fraction``) and the
policy drawn on the map (``policy/map``) every ``eval_freq`` timesteps.
"""

from gan_transfer.callbacks.exact_eval import ExactEvaluator, auto_eval_freq
from gan_transfer.callbacks.policy_image import PolicyImageCallback, agent_policy_image, policy_image, show_policy
from gan_transfer.callbacks.tensorboard import (
    THESIS_WINDOW,
    ExactValueCallback,
    PriorScoreCallback,
    QTableImageCallback,
    RewardCurveCallback,
)

__all__ = [
    "THESIS_WINDOW",
    "ExactEvaluator",
    "ExactValueCallback",
    "PolicyImageCallback",
    "PriorScoreCallback",
    "QTableImageCallback",
    "RewardCurveCallback",
    "agent_policy_image",
    "auto_eval_freq",
    "policy_image",
    "show_policy",
]
