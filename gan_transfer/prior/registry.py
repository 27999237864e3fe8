"""One registry from a checkpoint's declared format to the class that loads it, and one loader for any prior.

The agents, the benchmark and the CLI open priors through :func:`load_any_prior`: the checkpoint's
JSON (read with bounded size and nesting) names its format, and that format's loader checks every
field and the tensor header before anything is allocated. The prior modules are imported inside
the functions, so this module can be imported from any of them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from gan_transfer.prior.base import TablePrior
from gan_transfer.prior.checkpoint import checkpoint_format, checkpoint_paths, find_checkpoint

#: The name that opens the shipped 4x4-only conditional prior (``"conditional"`` opens the any-size one).
CONDITIONAL_4X4 = "conditional_4x4"
#: What each shipped prior is for, by the name that opens it (``load_any_prior(name)``, ``prior=name``).
SHIPPED_PURPOSES = {
    "default": "the thesis's unconditional Policy GAN (4x4): the l2_/disc_/search_/hybrid rows, "
               "GANQLearning(prior='default')",
    "conditional": "the recommended experience-conditioned prior for any n x n map: GANQLearning(prior="
                   "'conditional'), the cond_any row",
    CONDITIONAL_4X4: "the experience-conditioned prior of 4x4 maps only: GANQLearning(prior='conditional_4x4'), "
                     "the cond_pull row",
}


def shipped_priors() -> list[dict[str, Any]]:
    """The shipped priors, read from their JSON files (no tensor is loaded).

    :return: one dict per prior: ``name`` (what opens it), ``file`` (the checkpoint stem's name), ``format``,
        ``sizes`` (the map sizes it serves, in words), ``kib`` (the tensor file's size), ``sha256`` (of the
        tensor file) and ``purpose``.
    """
    from gan_transfer.jsonio import read_json
    from gan_transfer.prior.conditional_gan import CONDITIONAL_NAME
    from gan_transfer.prior.grid_conditional import GRID_NAME
    from gan_transfer.prior.policy_gan import DEFAULT_NAME, default_prior_path

    folder = default_prior_path().parent
    entries = []
    for name, stem in (("default", DEFAULT_NAME), ("conditional", GRID_NAME), (CONDITIONAL_4X4, CONDITIONAL_NAME)):
        tensors, meta_path = checkpoint_paths(folder / stem)
        meta = read_json(meta_path, "shipped prior metadata")
        if meta.get("any_size"):
            trained = sorted(int(n) for n in meta.get("dataset", {}).get("n_train_by_size", {}))
            sizes = f"any n x n (trained {trained[0]}x{trained[0]}-{trained[-1]}x{trained[-1]})" if trained \
                else "any n x n"
        else:
            sizes = f"{meta['size']}x{meta['size']} only"
        entries.append({"name": name, "file": stem, "format": meta.get("format"), "sizes": sizes,
                        "kib": round(tensors.stat().st_size / 1024), "sha256": str(meta.get("tensors_sha256", "")),
                        "purpose": SHIPPED_PURPOSES[name]})
    return entries


def prior_loaders() -> dict[str, Any]:
    """The registry ``format -> loader``: which function opens a checkpoint whose JSON declares that format."""
    from gan_transfer.prior import conditional_gan, grid_conditional, mixture, policy_gan

    return {
        policy_gan.FORMAT: policy_gan.load_prior,
        conditional_gan.FORMAT: conditional_gan.load_conditional_prior,
        grid_conditional.FORMAT: grid_conditional.load_grid_prior,
        mixture.FORMAT: mixture.load_mixture_prior,
    }


def prior_classes() -> dict[str, type[TablePrior]]:
    """The registry ``format -> class``: which prior class rebuilds tensors and metadata of that format
    (``from_tensors``, e.g. a prior stored inside an agent's zip)."""
    from gan_transfer.prior import conditional_gan, grid_conditional, mixture, policy_gan

    return {
        policy_gan.FORMAT: policy_gan.PolicyGAN,
        conditional_gan.FORMAT: conditional_gan.ConditionalPolicyGAN,
        grid_conditional.FORMAT: grid_conditional.GridConditionalGAN,
        mixture.FORMAT: mixture.MixturePrior,
    }


def load_any_prior(
    path: str | os.PathLike | Any = "default", expected_n_states: int | None = None, device: str | torch.device = "cpu"
) -> Any:
    """A prior from a checkpoint, opened by the loader of the format its JSON declares, or a prior object as it is.

    The JSON is read with a bounded size and nesting (:mod:`gan_transfer.jsonio`) to pick the loader;
    the loader then checks every field and the tensor file's header before anything is allocated.

    :param path: ``"default"`` (the shipped unconditional prior), ``"conditional"`` (the shipped
        any-size conditional one), ``"conditional_4x4"`` (the shipped 4x4-only conditional one), a
        checkpoint stem or file (a mixture prior's too), a folder holding one checkpoint, or a prior object.
    :param expected_n_states: the env's states: refuse a prior of another size (an any-size prior answers
        for this one's side).
    :return: a ``PolicyGAN``, a :class:`ConditionalPolicyGAN`, a ``GridConditionalGAN`` or a ``MixturePrior``.
    :raises ValueError: an unreadable JSON, an unknown format, or any check of the loader.
    """
    from gan_transfer.prior.conditional_gan import load_conditional_prior
    from gan_transfer.prior.grid_conditional import fit_size, load_grid_prior
    from gan_transfer.prior.policy_gan import load_prior

    if isinstance(path, TablePrior):
        prior = path
    elif isinstance(path, str) and path == "conditional":
        prior = load_grid_prior(path, device=device)
    elif isinstance(path, str) and path == CONDITIONAL_4X4:
        prior = load_conditional_prior("conditional", device=device)
    elif isinstance(path, str) and path == "default":
        prior = load_prior(path, device=device)
    elif isinstance(path, (str, Path)):
        stem = Path(path)
        if stem.is_dir():
            stem = find_checkpoint(stem)
        if not checkpoint_paths(stem)[1].is_file():
            return load_prior(stem, expected_n_states, device=device)  # names the missing file
        fmt = checkpoint_format(stem)
        loaders = prior_loaders()
        if fmt not in loaders:
            raise ValueError(
                f"prior metadata {checkpoint_paths(stem)[1]}: field 'format' is {fmt!r}; "
                f"known prior formats are {sorted(loaders)}"
            )
        prior = loaders[fmt](stem, device=device)
    else:
        raise ValueError(f"prior must be a path, 'default', 'conditional' or a prior object; got {type(path).__name__}")
    if expected_n_states is not None:
        prior = fit_size(prior, expected_n_states)
        prior.check_fits(expected_n_states)
    return prior
