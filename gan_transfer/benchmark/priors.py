"""The benchmark's side of the priors: each slot filled and checked, content hashes, and the functions the
engine's components take (a gradient, a proposal, tables to search).

The engine imports no prior; this module is where the benchmark hands a prior's own methods to it:
``grad_torch`` (one batched autograd call per step), ``propose`` (the conditional prior's best of N) and
``sample``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gan_transfer.envs.maps import all_valid_maps, as_map, map_id, split_maps

#: what each built-in slot must hold
SLOT_KINDS = {"gan": "unconditional", "mixture": "mixture", "conditional": "conditional", "any_size": "conditional"}
#: the command-line flag that fills each built-in slot (named in errors)
SLOT_FLAGS = {"gan": "--prior", "mixture": "--mixture-prior", "conditional": "--conditional-prior",
              "any_size": "--any-size-prior"}


def prior_kind(prior: Any) -> str:
    """``"conditional"``, ``"mixture"`` or ``"unconditional"`` (a Policy GAN)."""
    from gan_transfer.prior.mixture import MixturePrior

    if getattr(prior, "conditional", False):
        return "conditional"
    return "mixture" if isinstance(prior, MixturePrior) else "unconditional"


def _a(word: str) -> str:
    return ("an " if word[0] in "aeiou" else "a ") + word


def load_slot(value: Any, slot: str, expected: str | None = None, device: str | None = None,
              family: Any = None) -> Any:
    """The prior of one slot, loaded by its checkpoint's declared format (or the object given) and checked.

    :param value: ``"default"``, ``"conditional"``, a checkpoint path, or a prior object.
    :param slot: the slot's name (named in errors).
    :param expected: the kind the slot needs (``None``: any).
    :param device: torch device to load the prior on, or move a given prior to (``None``: as it is, the CPU).
    :param family: the task family the prior is used on (``None``: FrozenLake's maps); a prior trained on another
        family's dataset is refused (:meth:`~gan_transfer.prior.base.TablePrior.check_trained_family`).
    :return: the prior.
    :raises ValueError: the checkpoint cannot be loaded, holds another kind of prior, or was trained on another
        family.
    """
    from gan_transfer.prior.registry import load_any_prior

    given_object = not isinstance(value, (str, os.PathLike))
    prior = load_any_prior(value) if given_object or device is None else load_any_prior(value, device=device)
    kind = prior_kind(prior)
    if expected is not None and kind != expected:
        flag = SLOT_FLAGS.get(slot, slot)
        raise ValueError(f"the {slot!r} prior ({flag}) must be {_a(expected)} prior, but {value!r} is {_a(kind)} one")
    if hasattr(prior, "check_trained_family"):
        prior.check_trained_family(family, f"the {slot!r} prior ({SLOT_FLAGS.get(slot, slot)} {value!r})"
                                   if not given_object else f"the {slot!r} prior")
    if given_object and device is not None and str(getattr(prior, "device", "cpu")) != str(device):
        if not hasattr(prior, "to"):
            raise ValueError(f"the {slot!r} prior cannot be moved to {device}; load it from its checkpoint there")
        prior.to(device)
    return prior


def prior_id(prior: Any) -> str:
    """A content hash of a prior: its tensors (weights, BatchNorm statistics, mean table, split) and
    Q scale, so that bit-identical priors loaded from different paths share their results.

    :param prior: any prior with ``to_tensors``.
    :return: 16 hex digits.
    """
    h = hashlib.sha256(json.dumps({"q_scale": prior.q_scale, "size": prior.size}, sort_keys=True).encode())
    tensors = prior.to_tensors()
    for k in sorted(tensors):
        h.update(k.encode())
        h.update(tensors[k].numpy().tobytes())
    return h.hexdigest()[:16]


def held_out_maps(prior: Any, n_maps: int | None, seed: int = 0) -> list[tuple[str, ...]]:
    """The held-out maps of the prior's split (a fixed random subset of ``n_maps`` if given).

    The prior's checkpoint lists its test maps; if it does not, its split is rebuilt from
    ``all_valid_maps`` with the split seed and test fraction its metadata records. A prior whose
    training maps overlap these maps is refused.

    :param prior: any prior.
    :param n_maps: how many (``None``: all).
    :param seed: seed of the subset.
    :return: the maps, sorted by id.
    """
    from gan_transfer.prior import check_disjoint

    if prior.test_map_ids:
        test = sorted(prior.test_map_ids)
    else:
        info = prior.dataset_info or {}
        split_seed = info.get("split_seed")
        if split_seed is None:
            raise ValueError("the prior records neither its test maps nor its split seed; cannot pick held-out maps")
        frac = float(info.get("test_fraction", 0.2))
        _, test_maps = split_maps(all_valid_maps(prior.size), frac, int(split_seed))
        test = [map_id(m) for m in test_maps]
    check_disjoint(prior, test)
    if n_maps is not None:
        if n_maps < 1:
            raise ValueError(f"n_maps is {n_maps}; expected at least 1")
        if n_maps < len(test):
            pick = np.sort(np.random.default_rng(seed).choice(len(test), n_maps, replace=False))
            test = [test[i] for i in pick]
    return [as_map(t) for t in test]


def check_held_out(prior: Any, ids: Sequence[str]) -> None:
    """Refuse a prior that trained on any of the maps (or one for another map size)."""
    from gan_transfer.prior import check_disjoint

    prior.check_fits(len(ids[0]))
    check_disjoint(prior, list(ids))


def prior_grad_fn(prior: Any, loss: str = "squared") -> Callable[[np.ndarray], np.ndarray]:
    """The discriminator (or mixture) term for the engine: one batched autograd call per step (Q scale)."""
    import torch

    device = prior.device

    def grad_fn(q: np.ndarray) -> np.ndarray:
        g = prior.grad_torch(torch.from_numpy(q).to(device), loss)
        return g.double().cpu().numpy()

    return grad_fn


def conditional_grad_fn(prior: Any, loss: str = "squared") -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The conditional discriminator's term: ``grad_fn(Q, codes)``, one batched call per step."""
    import torch

    from gan_transfer.envs.knowledge import one_hot

    device = prior.device

    def grad_fn(q: np.ndarray, codes: np.ndarray) -> np.ndarray:
        k = torch.as_tensor(one_hot(codes), device=device)
        return prior.grad_torch(torch.from_numpy(q).to(device), k, loss).double().cpu().numpy()

    return grad_fn


def proposal_fn(prior: Any, n_samples: int) -> Callable[[np.ndarray, int, np.ndarray | None], np.ndarray]:
    """``propose(codes, seed, previous) -> tables``: the conditional prior's own ``propose`` (best of
    ``n_samples``); an any-size prior starts its planning from the runs' previous proposals."""

    def propose(codes: np.ndarray, seed: int, previous: np.ndarray | None = None) -> np.ndarray:
        return prior.propose(codes, n_samples, seed=seed, warm_start=previous)[0]

    return propose


def untrained_like(prior: Any) -> Any:
    """The control's discriminator: the same architecture and scale, fresh random weights (seed 1234)."""
    from gan_transfer.prior import PolicyGAN

    if not isinstance(prior, PolicyGAN):
        raise ValueError(f"an untrained-discriminator control needs a Policy GAN, not {_a(prior_kind(prior))} prior")
    return PolicyGAN.untrained_like(prior, seed=1234)


def search_tables(prior: Any, source: str, n: int, seed: int, n_states: int) -> np.ndarray:
    """``n`` candidate tables of global search: the prior's samples, or uniform [0, 1) tables (the control)."""
    if source == "prior":
        return prior.sample(n, seed=int(seed))
    if source == "uniform":
        return np.random.default_rng([int(seed), 7919]).random((n, n_states, 4))
    raise ValueError(f"unknown search source {source!r}")
