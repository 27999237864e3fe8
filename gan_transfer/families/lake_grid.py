"""Whether a task family lies on FrozenLake's grid, so that the thesis's dataset engine and priors serve it.

The thesis's Q-learning dataset engine (:mod:`gan_transfer.dataset.engine`) simulates FrozenLake's slip model,
and its priors (Policy GAN, conditional, any-size, mixture) take tables of ``size**2`` states and 4 actions: the
prior code hard-codes ``N_ACTIONS = 4`` (:mod:`gan_transfer.prior.networks`, :mod:`gan_transfer.prior.conditional_gan`,
:mod:`gan_transfer.prior.grid_networks`) and ``n_states = size**2`` (``PolicyGAN.n_states``). A family serves them
when it has exactly that grid and FrozenLake's rules: a :class:`~gan_transfer.families.frozen_lake.FrozenLakeFamily`
(the built-in one, or a subclass with its own generator, as ``examples/clustered_lake.py``), slippery. A MiniGrid
family (a state per cell and direction, 3 actions) does not; porting the priors to it would change those two.

A family's training layouts for these priors (:func:`train_layouts`) are the first ones of its ``"train"`` set
(:meth:`~gan_transfer.families.base.TaskFamily.layout_set`), less its first :data:`HELD_OUT` ``"test"`` layouts and
their symmetric images (a transposed map is the same task): the families benchmark evaluates on the test set, so a
prior trained on these layouts never meets one of its held-out layouts there (at up to :data:`HELD_OUT` per family).
"""

from __future__ import annotations

import json
from typing import Any

from gan_transfer.families.base import Layout, TaskFamily

#: the actions of FrozenLake's grid (the prior code's ``N_ACTIONS``)
LAKE_ACTIONS = 4
#: the family's first test layouts kept out of every training set drawn by :func:`train_layouts`
HELD_OUT = 100


def is_builtin_frozen_lake(family: TaskFamily | None) -> bool:
    """Whether ``family`` is the package's own FrozenLake with its default parameters (``None`` counts as it):
    today's maps and datasets, whose priors record no family."""
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    return family is None or (type(family) is FrozenLakeFamily and family.params() == FrozenLakeFamily().params())


def check_lake_grid(family: TaskFamily, size: int | None = None, what: str = "task family") -> int | None:
    """Refuse a family that is not on FrozenLake's grid, naming why, before any work.

    :param family: the family.
    :param size: the layouts' side (checked against the family's sizes); ``None``: the grid of its first size.
    :param what: what asks (a flag, a row), heading the error.
    :return: the size checked (``None`` when none was given).
    :raises ValueError: another action count or state count per cell (a MiniGrid family), rules that are not
        FrozenLake's slip model, or a size the family does not support.
    """
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    side = family.check_size(size) if size is not None else int(family.sizes[0])
    n_states = family.n_states(side)
    need = f"{what}: the thesis's dataset engine and priors need a task family"
    if family.n_actions != LAKE_ACTIONS or n_states != side * side:
        raise ValueError(
            f"{need} on FrozenLake's grid (4 actions, one state per cell), but {family.name!r} has "
            f"{family.n_actions} actions and {n_states:,} states at size {side} ({n_states / (side * side):g} per "
            "cell): the prior code's hard-coded N_ACTIONS = 4 and n_states = size**2 are what a port to it would "
            "change")
    if not isinstance(family, FrozenLakeFamily) or not family.is_slippery:
        raise ValueError(
            f"{need} with FrozenLake's rules (a slippery FrozenLakeFamily, or a subclass with its own generator): "
            f"the Q-learning dataset engine simulates FrozenLake's slip model, and {family.name!r} "
            f"({type(family).__name__}) has rules of its own")
    return None if size is None else side


def identity(family: TaskFamily | None) -> dict[str, Any] | None:
    """What a dataset or prior records of its family: its ``describe()`` as plain JSON (``None`` for the built-in
    FrozenLake, whose datasets and priors record nothing, as they always have)."""
    if is_builtin_frozen_lake(family):
        return None
    return json.loads(json.dumps(family.describe(), sort_keys=True, default=str))


def identity_name(recorded: dict[str, Any] | None) -> str:
    """A recorded identity in words, for errors."""
    if recorded is None:
        return "FrozenLake's maps (the built-in family)"
    return f"task family {recorded.get('family')!r}"


def check_same_family(recorded: Any, family: TaskFamily | None, what: str) -> None:
    """Refuse a dataset or prior made on another family than ``family``.

    :param recorded: the identity it records (``None``: the built-in FrozenLake).
    :param family: the family it is used on (``None``: the built-in FrozenLake).
    :param what: the dataset or prior, for the error.
    :raises ValueError: naming both identities.
    """
    check_identities(recorded, identity(family), what)


def check_identities(recorded: Any, expected: Any, what: str) -> None:
    """Refuse a recorded family identity other than ``expected`` (both as :func:`identity` gives them).

    :raises ValueError: naming both families (and both identities when only the name agrees).
    """
    for value in (recorded, expected):
        if value is not None and not isinstance(value, dict):
            raise ValueError(f"{what}: a recorded family identity is a {type(value).__name__}, not a JSON object")
    if recorded != expected:
        same_name = recorded is not None and expected is not None and recorded.get("family") == expected.get("family")
        detail = (f" (the same name, another identity: recorded {json.dumps(recorded, sort_keys=True)}, this "
                  f"family's {json.dumps(expected, sort_keys=True)})" if same_name else "")
        raise ValueError(f"{what} was made on {identity_name(recorded)}, not on {identity_name(expected)}{detail}: "
                         "a dataset or prior serves only the family it was made on")


def train_layouts(family: TaskFamily, size: int, n: int) -> list[Layout]:
    """The first ``n`` layouts of the family's ``"train"`` set, less its first :data:`HELD_OUT` test layouts.

    :raises ValueError: an unsplit family (every layout is evaluated: none would be held out), or a set too small.
    """
    size = family.check_size(size)
    if not family.is_split(size):
        raise ValueError(f"task family {family.name!r} is unsplit at size {size} (only {family.n_layouts(size)} "
                         "distinct layouts, all evaluated): a prior trained on its layouts would have none held out")
    test = family.layout_set(size, "test", HELD_OUT)
    # a test layout's symmetric images are the same task (same values, same lessons): left out too
    return family.layout_set(size, "train", n, exclude=[img for t in test for img in family.symmetries(t)])
