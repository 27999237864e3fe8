"""The priors (Policy GAN, conditional GAN, Gaussian mixture): one contract, safe checkpoints, one loader."""

from gan_transfer.prior.policy_gan import (
    LOSSES,
    NumpyDiscriminator,
    PolicyGAN,
    check_disjoint,
    default_prior_path,
    load_prior,
)
from gan_transfer.prior.registry import load_any_prior, prior_loaders

__all__ = ["LOSSES", "NumpyDiscriminator", "PolicyGAN", "check_disjoint", "default_prior_path", "load_any_prior",
           "load_prior", "prior_loaders"]
