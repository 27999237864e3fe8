"""The priors (Policy GAN, conditional GAN, Gaussian mixture): one contract, safe checkpoints, one loader.

The names below are exported lazily (module ``__getattr__``): ``import gan_transfer.prior.limits`` (or the
command line's parser) does not import torch; ``from gan_transfer.prior import PolicyGAN`` does.
"""

from __future__ import annotations

from gan_transfer.lazy import lazy_exports

#: exported name -> the module that defines it
_EXPORTS = {
    "LOSSES": "gan_transfer.prior.policy_gan",
    "NumpyDiscriminator": "gan_transfer.prior.policy_gan",
    "PolicyGAN": "gan_transfer.prior.policy_gan",
    "check_disjoint": "gan_transfer.prior.policy_gan",
    "default_prior_path": "gan_transfer.prior.policy_gan",
    "load_prior": "gan_transfer.prior.policy_gan",
    "load_any_prior": "gan_transfer.prior.registry",
    "prior_loaders": "gan_transfer.prior.registry",
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())


__all__ = ["LOSSES", "NumpyDiscriminator", "PolicyGAN", "check_disjoint", "default_prior_path", "load_any_prior",
           "load_prior", "prior_loaders"]
