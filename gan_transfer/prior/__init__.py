"""The Policy GAN prior: networks, training, safe checkpoints, and the shipped 4x4 default."""

from gan_transfer.prior.policy_gan import (
    LOSSES,
    NumpyDiscriminator,
    PolicyGAN,
    check_disjoint,
    default_prior_path,
    load_prior,
)

__all__ = ["LOSSES", "NumpyDiscriminator", "PolicyGAN", "check_disjoint", "default_prior_path", "load_prior"]
