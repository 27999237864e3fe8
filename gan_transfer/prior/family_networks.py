"""The belief network of the task-family layout prior: fully convolutional, so one network serves every size.

Input: an agent's knowledge as one-hot planes, ``[batch, n_codes, size, size]`` (the family's knowledge codes,
``unknown`` included). Output: logits ``[batch, n_classes, size, size]``, a belief over each cell's tile type (the
knowledge codes an unknown cell can turn out to hold, :attr:`FamilyPrior.classes`).

Each block is a dilated 3x3 convolution (dilations cycle through :data:`DILATIONS`, so eight blocks see a 31x31
window) plus a learnt mix of the block input's row and column means broadcast back over the grid: the crossing
families' rivers and walls span whole rows and columns, and a row mean serves any grid side. Nothing in the
network depends on the side, so a checkpoint holds no size-shaped tensor.
"""

from __future__ import annotations

import torch
from torch import nn

#: dilation of block ``i`` is ``DILATIONS[i % len(DILATIONS)]``
DILATIONS = (1, 2, 4, 8)


class _Block(nn.Module):
    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation)
        self.rows = nn.Conv2d(width, width, 1)
        self.cols = nn.Conv2d(width, width, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rows = self.rows(x.mean(dim=3, keepdim=True))  # [b, w, size, 1]: one value per row
        cols = self.cols(x.mean(dim=2, keepdim=True))  # [b, w, 1, size]: one value per column
        return x + torch.relu(self.conv(x) + rows + cols)


class BeliefNetwork(nn.Module):
    """Knowledge planes in, per-cell tile logits out (module docs).

    :param n_codes: knowledge codes of the family (input planes), ``unknown`` included.
    :param n_classes: tile types of the belief.
    :param width: channels of every block.
    :param depth: residual blocks.
    """

    def __init__(self, n_codes: int, n_classes: int, width: int, depth: int) -> None:
        super().__init__()
        self.stem = nn.Conv2d(n_codes, width, 3, padding=1)
        self.blocks = nn.ModuleList(_Block(width, DILATIONS[i % len(DILATIONS)]) for i in range(depth))
        self.head = nn.Conv2d(width, n_classes, 1)

    def forward(self, planes: torch.Tensor) -> torch.Tensor:
        """``[b, n_codes, size, size]`` -> logits ``[b, n_classes, size, size]``."""
        x = torch.relu(self.stem(planes))
        for block in self.blocks:
            x = block(x)
        return self.head(x)


def belief_params(n_codes: int, n_classes: int, width: int, depth: int) -> int:
    """The parameter count of a :class:`BeliefNetwork` (checked against the cap before one is built)."""
    stem = n_codes * width * 9 + width
    block = width * width * 9 + width + 2 * (width * width + width)
    return stem + depth * block + width * n_classes + n_classes
