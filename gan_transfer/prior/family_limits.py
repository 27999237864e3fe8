"""The bounds of the task-family layout prior, without torch (the command line imports them to build its parser).

A checkpoint's width and depth are checked against :data:`MAX_WIDTH` and :data:`MAX_DEPTH` before any network is
built; :data:`MAX_TRAINING_MASKS` bounds the simulated knowledge masks of one training run (``n_train x
masks_per_layout x sizes``, doubled with transposition; a planner run counted as the most states it can keep, one
per cell plus its start), about 40 times the shipped priors' largest set, so that a training set cannot grow without
bound from its arguments (its memory is bounded on its own, at the worst case and before any work, by
:func:`gan_transfer.families.limits.check_training_size`).
"""

#: widest belief network, deepest (residual blocks), most knowledge codes
MAX_WIDTH, MAX_DEPTH, MAX_CODES = 512, 32, 32
#: the most simulated knowledge masks one training run builds
MAX_TRAINING_MASKS = 2_000_000
