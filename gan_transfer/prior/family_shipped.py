"""Which task-family layout prior serves an env: the shipped one of its family, or a user's checkpoint.

The package ships one :class:`~gan_transfer.prior.family_prior.FamilyPrior` per MiniGrid crossing family id
(``gan_transfer/prior/pretrained/family_<name>.safetensors`` + ``.json``). :func:`family_of_env` reads an env's
family from the env itself (the registered id ``gan_transfer/<family>-v0`` of a wrapped MiniGrid env, or the
wrapper's ``family`` attribute); :func:`resolve_family_prior` gives the prior for ``prior="conditional"`` (the
shipped one) or a path (a prior a user trained with ``gan-transfer train-family-prior``), refusing a prior of
another family, or a family that has no shipped prior, with an error naming both.
"""

from __future__ import annotations

import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

from gan_transfer.families.base import TaskFamily
from gan_transfer.prior.paths import METADATA_SUFFIX

_ENV_ID = re.compile(r"^gan_transfer/(?P<family>[A-Za-z0-9_]+)-v\d+$")


def shipped_family_priors() -> dict[str, Path]:
    """Family name -> the stem of its shipped layout prior."""
    folder = Path(str(resources.files("gan_transfer.prior").joinpath("pretrained")))
    return {p.name[len("family_"):-len(METADATA_SUFFIX)]: p.with_suffix("")
            for p in sorted(folder.glob(f"family_*{METADATA_SUFFIX}"))}


def family_of_env(env: Any) -> str | None:
    """The task family's name of an env: its registered id ``gan_transfer/<family>-v0``, or ``None`` if it has none.

    :param env: a gymnasium env (wrapped or not) or an SB3 vectorised env of one.
    """
    inner = env.envs[0] if hasattr(env, "envs") and getattr(env, "envs", None) else env
    for candidate in (inner, getattr(inner, "unwrapped", None)):
        spec = getattr(candidate, "spec", None)
        found = _ENV_ID.match(getattr(spec, "id", "") or "")
        if found:
            return found.group("family")
    family = getattr(inner, "family", None)
    if isinstance(family, TaskFamily):
        return family.name
    return family if isinstance(family, str) else None


def resolve_family_prior(prior: str | os.PathLike, family: str | TaskFamily | None) -> Any:
    """The layout prior for a family: ``"conditional"`` -> the shipped one; a path -> that checkpoint.

    :param prior: ``"conditional"``, the ``--out`` folder of ``train-family-prior`` (its ``family_<name>`` pair,
        or its one pair), or a checkpoint's stem or file.
    :param family: the family's name (e.g. from :func:`family_of_env`) or object.
    :return: the :class:`~gan_transfer.prior.family_prior.FamilyPrior`.
    :raises ValueError: no family, no shipped prior for it, or a checkpoint of another family (naming both).
    """
    from gan_transfer.prior.family_prior import load_family_prior

    name = family.name if isinstance(family, TaskFamily) else family
    if name is None:
        raise ValueError("a task-family layout prior needs the env's family: this env has no registered id "
                         "gan_transfer/<family>-v0")
    if isinstance(prior, str) and prior == "conditional":
        shipped = shipped_family_priors()
        if name not in shipped:
            raise ValueError(f"no shipped layout prior for task family {name!r}; shipped: {sorted(shipped)} "
                             "(train one with gan-transfer train-family-prior and pass prior=<path>)")
        path: str | os.PathLike = shipped[name]
    else:
        from gan_transfer.prior.paths import locate_checkpoint

        # as train-family-prior writes it: its --out folder (<out>/family_<name>.*), a stem or a file
        path = locate_checkpoint(prior, f"family_{name}", f"the layout prior of task family {name!r}")
    loaded = load_family_prior(path)
    if loaded.family_name != name:
        raise ValueError(f"the layout prior {os.fspath(path)!r} was trained on task family {loaded.family_name!r}; "
                         f"this env is of task family {name!r}")
    return loaded
