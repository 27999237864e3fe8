"""The priors' default architectures and training settings, defined once, in a module without torch.

The prior modules (:mod:`~gan_transfer.prior.networks`, :mod:`~gan_transfer.prior.policy_gan`,
:mod:`~gan_transfer.prior.conditional_gan`, :mod:`~gan_transfer.prior.mixture`,
:mod:`~gan_transfer.prior.grid_data`) take their defaults from here, and so does the command line's
parser, which shows them in ``--help`` without importing torch.
"""

from __future__ import annotations

#: the Policy GAN's generator hidden widths (the thesis's)
POLICY_GAN_GENERATOR_HIDDEN = (256, 512, 1024)
#: the Policy GAN's discriminator hidden widths (the thesis's)
POLICY_GAN_DISCRIMINATOR_HIDDEN = (512, 256)
#: the Policy GAN's noise size (the thesis's)
POLICY_GAN_Z_DIM = 100
#: the Policy GAN's real tables per step (see gan_transfer.prior.policy_gan.DEFAULT_BATCH_SIZE)
POLICY_GAN_BATCH_SIZE = 256
#: the 4x4 conditional prior's generator hidden widths
CONDITIONAL_GENERATOR_HIDDEN = (256, 256)
#: the 4x4 conditional prior's discriminator hidden widths
CONDITIONAL_DISCRIMINATOR_HIDDEN = (256, 256)
#: the 4x4 conditional prior's noise size
CONDITIONAL_Z_DIM = 32
#: the Gaussian-mixture prior's variance added to every covariance's diagonal, in Q scale
MIXTURE_REG_COVAR = 1e-3
#: the training sizes of the shipped any-size prior: 4x4 (the enumerated train split) and generated 5x5 to 8x8
ANY_SIZE_TRAIN_SIZES = (4, 5, 6, 7, 8)
#: the shipped 4x4 conditional prior's training command (``gan-transfer train-conditional-prior``), the defaults
#: of that command and of ``gan-transfer tune`` (gan_transfer.benchmark.tune.PriorTraining keeps the same values)
CONDITIONAL_TRAINING = {"epochs": 300, "batch_size": 256, "seed": 0, "learning_rate": 1e-3, "val_fraction": 0.1,
                        "masks_per_map": 16}
