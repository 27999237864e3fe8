"""The built-in task families by name, as entry-point strings (nothing is imported until a family is asked for).

``get_family("FrozenLake")`` is :class:`~gan_transfer.families.frozen_lake.FrozenLakeFamily` with its
defaults; every MiniGrid family of :mod:`gan_transfer.families.minigrid` is registered by its MiniGrid name
(``"LavaCrossingS9N2"``). A family written in a file of the user's is loaded by
:func:`gan_transfer.families.loader.load_family_file`, from the command line only.
"""

from __future__ import annotations

import importlib
from types import MappingProxyType
from typing import Any

from gan_transfer.families.base import TaskFamily
from gan_transfer.families.minigrid import MINIGRID_IDS

#: name -> (entry point ``module:callable``, keyword arguments)
FAMILIES: MappingProxyType[str, tuple[str, dict[str, Any]]] = MappingProxyType({
    "FrozenLake": ("gan_transfer.families.frozen_lake:FrozenLakeFamily", {}),
    **{name: ("gan_transfer.families.minigrid:MiniGridFamily", {"name": name}) for name in MINIGRID_IDS},
})


def family_names() -> tuple[str, ...]:
    """The registered families' names, sorted."""
    return tuple(sorted(FAMILIES))


def get_family(name: str | TaskFamily, **kwargs: Any) -> TaskFamily:
    """The registered family of a name (a family object is returned as it is).

    :param name: a name of :func:`family_names`.
    :param kwargs: the family's parameters, overriding its registered ones.
    :raises ValueError: for an unknown name.
    """
    if isinstance(name, TaskFamily):
        return name
    if name not in FAMILIES:
        raise ValueError(f"unknown task family {name!r}; registered: {', '.join(family_names())} "
                         "(or FILE.py:NAME on the command line)")
    entry, defaults = FAMILIES[name]
    module, attr = entry.split(":")
    return getattr(importlib.import_module(module), attr)(**{**defaults, **kwargs})
