"""The priors (Policy GAN, conditional GAN, Gaussian mixture): one contract, safe checkpoints, one loader.

The names below are exported lazily (module ``__getattr__``): ``import gan_transfer.prior.limits`` (or the
command line's parser) does not import torch; ``from gan_transfer.prior import PolicyGAN`` does.
"""

from __future__ import annotations

import importlib
from typing import Any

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


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module 'gan_transfer.prior' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})


__all__ = ["LOSSES", "NumpyDiscriminator", "PolicyGAN", "check_disjoint", "default_prior_path", "load_any_prior",
           "load_prior", "prior_loaders"]
