"""The Policy GAN's two networks: a generator of Q-tables and a discriminator that scores them.

Defaults are the thesis's (chapter 5): generator ``z(100) -> 256 -> 512 -> 1024 -> n_states*4`` with
a tanh output, each hidden layer a linear map, LeakyReLU(0.2), then BatchNorm (Keras momentum 0.8,
which is PyTorch momentum 0.2); discriminator ``n_states*4 -> 512 -> 256 -> 1``, LeakyReLU(0.2), no
BatchNorm. Weights are Glorot-uniform, biases zero (Keras's defaults). Both networks work on
flattened tables in the network's scale (``[-1, 1]``); the Q scaling lives in :class:`PolicyGAN`.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from gan_transfer.prior.defaults import POLICY_GAN_DISCRIMINATOR_HIDDEN, POLICY_GAN_GENERATOR_HIDDEN, POLICY_GAN_Z_DIM

N_ACTIONS = 4
GENERATOR_HIDDEN = POLICY_GAN_GENERATOR_HIDDEN
DISCRIMINATOR_HIDDEN = POLICY_GAN_DISCRIMINATOR_HIDDEN
Z_DIM = POLICY_GAN_Z_DIM
#: PyTorch momentum (the weight of the new batch): Keras's ``momentum=0.8`` is ``1 - 0.8``.
BN_MOMENTUM = 0.2
#: Keras's BatchNormalization epsilon, kept so the layer matches the thesis's.
BN_EPS = 1e-3
LEAKY_SLOPE = 0.2


def _check_sizes(name: str, sizes: Sequence[int]) -> tuple[int, ...]:
    sizes = tuple(int(h) for h in sizes)
    if not sizes or any(h < 1 for h in sizes):
        raise ValueError(f"{name} must be a non-empty list of positive layer sizes, got {sizes}")
    return sizes


def _glorot(module: nn.Module, generator: torch.Generator | None) -> None:
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            nn.init.xavier_uniform_(layer.weight, generator=generator)
            nn.init.zeros_(layer.bias)


class Generator(nn.Module):
    """Maps noise ``z`` to flattened Q-tables in ``[-1, 1]``.

    :param n_states: states of the map (``size * size``); the output has ``n_states * 4`` entries.
    :param hidden: sizes of the hidden layers.
    :param z_dim: size of the noise vector.
    :param bn_momentum: BatchNorm momentum in PyTorch terms.
    :param leaky_slope: negative slope of the LeakyReLU.
    :param generator: the random stream of the initial weights.
    """

    def __init__(
        self,
        n_states: int,
        hidden: Sequence[int] = GENERATOR_HIDDEN,
        z_dim: int = Z_DIM,
        bn_momentum: float = BN_MOMENTUM,
        leaky_slope: float = LEAKY_SLOPE,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        hidden = _check_sizes("generator hidden sizes", hidden)
        if int(z_dim) < 1:
            raise ValueError(f"z_dim is {z_dim}; expected at least 1")
        if not (0.0 < float(bn_momentum) <= 1.0):
            raise ValueError(f"bn_momentum is {bn_momentum}; expected a value in (0, 1] (PyTorch convention)")
        self.n_states, self.z_dim = int(n_states), int(z_dim)
        layers: list[nn.Module] = []
        width = self.z_dim
        for h in hidden:
            bn = nn.BatchNorm1d(h, eps=BN_EPS, momentum=bn_momentum)
            layers += [nn.Linear(width, h), nn.LeakyReLU(leaky_slope), bn]
            width = h
        layers += [nn.Linear(width, self.n_states * N_ACTIONS), nn.Tanh()]
        self.net = nn.Sequential(*layers)
        _glorot(self, generator)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        """:param z: ``[batch, z_dim]`` noise. :return: ``[batch, n_states * 4]`` tables in ``[-1, 1]``."""
        return self.net(z)


class Discriminator(nn.Module):
    """Scores flattened tables; returns the logit (``D = sigmoid(logit)``) for numerically stable losses.

    :param n_states: states of the map.
    :param hidden: sizes of the hidden layers.
    :param leaky_slope: negative slope of the LeakyReLU.
    :param generator: the random stream of the initial weights.
    """

    def __init__(
        self,
        n_states: int,
        hidden: Sequence[int] = DISCRIMINATOR_HIDDEN,
        leaky_slope: float = LEAKY_SLOPE,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        hidden = _check_sizes("discriminator hidden sizes", hidden)
        self.n_states = int(n_states)
        self.leaky_slope = float(leaky_slope)
        layers: list[nn.Module] = []
        width = self.n_states * N_ACTIONS
        for h in hidden:
            layers += [nn.Linear(width, h), nn.LeakyReLU(leaky_slope)]
            width = h
        layers.append(nn.Linear(width, 1))
        self.net = nn.Sequential(*layers)
        _glorot(self, generator)

    def linear_layers(self) -> list[nn.Linear]:
        """The linear layers in order (the numpy path reads its weights from them)."""
        return [m for m in self.net if isinstance(m, nn.Linear)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """:param x: ``[batch, n_states * 4]`` tables in the network's scale. :return: ``[batch]`` logits."""
        return self.net(x).squeeze(-1)
