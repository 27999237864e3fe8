"""Training a task family's layout prior (:class:`~gan_transfer.prior.family_prior.FamilyPrior`).

How the belief is learnt: **supervised cross-entropy on simulated knowledge masks**, no discriminator. For each
training layout, agents explore it with the family's own knowledge rule
(:func:`gan_transfer.dataset.family.simulate_family_knowledge`: half uniformly random, half epsilon-greedy on the
layout's Q*, for a log-uniform number of steps), and the network is trained to predict every cell the agent
does not know from what it does (the true tile is the target). The minimiser of this loss is the conditional
distribution of a cell's tile given the knowledge, under the masks' distribution: the exact-posterior
marginals that the exact-posterior planner plans on, which is what a prior could at best learn. A
discriminator would add a second estimate of the same quantity at the price of an unstable game; it is not used.

Layouts: the family's ``train`` set at every size, minus every layout whose content is in the validation set or
in the first :data:`HELD_OUT_TEST` of the test set (the sets' seed ranges are disjoint, their contents need not
be); validation: the ``validation`` set. An unsplit family, which has no sets: its layouts with index
``i % 5 != 4`` train, the rest validate (it is evaluated on all of its layouts, so its test is in-sample).
Settings are chosen on validation layouts: each candidate width is trained with the same seed and the one of
lowest validation log-loss (mean cross-entropy per unknown cell, nats) is kept; the record of every candidate is
saved in the checkpoint's JSON. The test set's layouts are read only to be kept out of training. Same arguments,
same seed -> the same bytes (one torch thread).

``gan-transfer train-family-prior --family NAME|FILE.py:NAME --out runs/prior/NAME`` trains and saves one
(:func:`gan_transfer.prior.family_cli.run`; ``--help`` lists the settings and their defaults, the shipped priors' own).
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from gan_transfer.dataset.family import simulate_family_knowledge
from gan_transfer.families import exact
from gan_transfer.families.base import Layout, TaskFamily, layout_id
from gan_transfer.families.sampling import layout_knowledge
from gan_transfer.prior.family_networks import BeliefNetwork
from gan_transfer.prior.family_prior import FORMAT, FORMAT_VERSION, MAX_DEPTH, MAX_WIDTH, FamilyPrior
from gan_transfer.version import __version__

#: the first layouts of the test set whose contents are kept out of training (seed ranges are disjoint, contents
#: need not be: MiniGrid's S9N2 has a few hundred distinct layouts, so its sets share most of them)
HELD_OUT_TEST = 100


def _int(value: Any, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} is {value!r}; expected an integer in {low:,}..{high:,}")
    return int(value)


def family_sets(family: TaskFamily, size: int, n_train: int, n_validation: int) -> tuple[list[Layout], list[Layout]]:
    """The training and validation layouts of one size, at most ``n_train`` and ``n_validation`` (module docs; the
    test set is never drawn)."""
    if not family.is_split(size):
        layouts = family.all_layouts(size)
        train = [x for i, x in enumerate(layouts) if i % 5 != 4][:n_train]
        validation = [x for i, x in enumerate(layouts) if i % 5 == 4][:n_validation]
        if not validation:
            validation = layouts[-1:]
        return train, validation
    validation = _up_to(family, size, "validation", n_validation, ())
    held_out = validation + _up_to(family, size, "test", HELD_OUT_TEST, ())  # contents never trained on
    return _up_to(family, size, "train", n_train, held_out), validation


def _up_to(family: TaskFamily, size: int, name: str, n: int, exclude: Sequence[Layout]) -> list[Layout]:
    """The first ``n`` layouts of a set, or all it holds where it holds fewer (MiniGrid's S9N2 has 456 in train)."""
    try:
        return family.layout_set(size, name, n, exclude=exclude)
    except ValueError as err:
        found = re.search(r"holds only (\d+) distinct", str(err))
        if found is None or int(found.group(1)) == 0:
            raise
        return family.layout_set(size, name, int(found.group(1)), exclude=exclude)


def knowledge_examples(family: TaskFamily, layouts: Sequence[Layout], per_layout: int, seed: int,
                       max_timesteps: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulated knowledge masks of the layouts and each mask's full layout codes.

    :return: ``(codes [n, n_cells] int64, truth [n, n_cells] int64)``, ``n = len(layouts) * per_layout``.
    """
    model = family.exact_model(list(layouts))
    stationary = not np.all(model.step_scale == model.step_scale[0])
    q = exact.optimal_q_tables(model, 0.95, stationary_reward=stationary)
    codes, lay = simulate_family_knowledge(family, model, q, per_layout, seed, max_timesteps)
    truth = layout_knowledge(family, list(layouts)).astype(np.int64)[lay]
    return codes.astype(np.int64), truth


def _planes(codes: np.ndarray, n_codes: int, size: int) -> torch.Tensor:
    one_hot = torch.nn.functional.one_hot(torch.from_numpy(codes), n_codes).to(torch.float32)
    return one_hot.reshape(len(codes), size, size, n_codes).permute(0, 3, 1, 2).contiguous()


def _targets(codes: np.ndarray, truth: np.ndarray, class_of_code: np.ndarray, unknown: int, size: int) -> torch.Tensor:
    target = np.where(codes == unknown, class_of_code[truth], -100)  # -100: ignored (known cells)
    return torch.from_numpy(target.reshape(len(codes), size, size))


def _log_loss(net: BeliefNetwork, data: list[tuple[torch.Tensor, torch.Tensor]]) -> float:
    total, count = 0.0, 0
    with torch.no_grad():
        for planes, target in data:
            loss = torch.nn.functional.cross_entropy(net(planes), target, ignore_index=-100, reduction="sum")
            total += float(loss)
            count += int((target != -100).sum())
    return total / max(count, 1)


def fit_network(train: list[tuple[torch.Tensor, torch.Tensor]], validation: list[tuple[torch.Tensor, torch.Tensor]],
                n_codes: int, n_classes: int, width: int, depth: int, epochs: int, batch_size: int, lr: float,
                seed: int) -> tuple[BeliefNetwork, list[float], list[float], int]:
    """Train a belief network by cross-entropy on the unknown cells (a small loop of its own), keeping the epoch of
    lowest validation log-loss.

    :param train: per size, ``(planes, targets)``.
    :param validation: the same of the validation layouts.
    :return: the network at its best epoch, the mean training loss and the validation log-loss per epoch, and
        the best epoch (1-based).
    """
    torch.manual_seed(seed)
    net = BeliefNetwork(n_codes, n_classes, width, depth)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    losses, val_losses = [], []
    best_state, best_epoch = None, 0
    for epoch_index in range(epochs):
        net.train()
        batches = [(i, idx) for i, (planes, _) in enumerate(train)
                   for idx in torch.randperm(len(planes), generator=gen).split(batch_size)]
        order = torch.randperm(len(batches), generator=gen).tolist()
        epoch = []
        for b in order:
            i, idx = batches[b]
            planes, target = train[i]
            loss = torch.nn.functional.cross_entropy(net(planes[idx]), target[idx], ignore_index=-100)
            opt.zero_grad()
            loss.backward()
            opt.step()
            epoch.append(float(loss.detach()))
        losses.append(float(np.mean(epoch)))
        net.eval()
        val_losses.append(_log_loss(net, validation))
        if best_state is None or val_losses[-1] < min(val_losses[:-1]):
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            best_epoch = epoch_index + 1
    assert best_state is not None
    net.load_state_dict(best_state)
    return net.eval(), losses, val_losses, best_epoch


def _transposed(codes: np.ndarray, size: int) -> np.ndarray:
    return codes.reshape(len(codes), size, size).transpose(0, 2, 1).reshape(len(codes), -1).copy()


def check_training_arguments(family: TaskFamily, sizes: Sequence[int] | None, n_train: int, n_validation: int,
                             masks_per_layout: int, mask_max_timesteps: int, widths: Sequence[int], depth: int,
                             epochs: int, batch_size: int, lr: float, seed: int) -> dict[str, Any]:
    """The checked arguments of :func:`train_family_prior` (a ``ValueError`` naming the first bad one)."""
    if not isinstance(family, TaskFamily):
        raise ValueError(f"family must be a TaskFamily, got {type(family).__name__}")
    sizes = tuple(family.sizes if sizes is None else sizes)
    if not sizes:
        raise ValueError(f"task family {family.name!r} names no sizes")
    sizes = tuple(family.check_size(s) for s in sizes)
    n_train, n_validation = _int(n_train, "n_train", 1, 100_000), _int(n_validation, "n_validation", 1, 100_000)
    masks_per_layout = _int(masks_per_layout, "masks_per_layout", 1, 1000)
    mask_max_timesteps = _int(mask_max_timesteps, "mask_max_timesteps", 1, 1_000_000)
    widths = tuple(_int(w, "width", 1, MAX_WIDTH) for w in widths)
    if not widths:
        raise ValueError("give at least one candidate width")
    depth, epochs = _int(depth, "depth", 0, MAX_DEPTH), _int(epochs, "epochs", 1, 10_000)
    batch_size, seed = _int(batch_size, "batch_size", 1, 1_000_000), _int(seed, "seed", 0, 2**31 - 1)
    if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not 0 < lr <= 1:
        raise ValueError(f"lr is {lr!r}; expected a number in (0, 1]")
    if len(family.knowledge_codes) < 2:
        raise ValueError(f"task family {family.name!r} names no knowledge codes")
    return {"sizes": sizes, "n_train": n_train, "n_validation": n_validation, "masks_per_layout": masks_per_layout,
            "mask_max_timesteps": mask_max_timesteps, "widths": widths, "depth": depth, "epochs": epochs,
            "batch_size": batch_size, "seed": seed}


def train_family_prior(family: TaskFamily, sizes: Sequence[int] | None = None, n_train: int = 1000,
                       n_validation: int = 50, masks_per_layout: int = 24, mask_max_timesteps: int = 2000,
                       widths: Sequence[int] = (16, 32), depth: int = 6, epochs: int = 8, batch_size: int = 128,
                       lr: float = 3e-3, seed: int = 0, augment_transpose: bool = False,
                       command: str = "") -> FamilyPrior:
    """Train a family's layout prior on its training layouts, choosing the width on its validation layouts.

    :param family: the task family.
    :param sizes: the sides to serve (default: all of the family's).
    :param n_train: training layouts per size (an unsplit family: at most its own).
    :param n_validation: validation layouts per size.
    :param masks_per_layout: simulated knowledge masks per layout.
    :param mask_max_timesteps: the longest simulated exploration.
    :param widths: candidate widths (chosen by validation log-loss).
    :param depth: residual blocks.
    :param epochs: passes over the training masks.
    :param batch_size: masks per step.
    :param lr: Adam's step size.
    :param seed: seed of the masks and of training.
    :param augment_transpose: also train on every training mask and layout transposed (only right for a family
        whose layouts are as likely as their transposes, e.g. MiniGrid's crossings; validation is never augmented).
    :param command: the command that trained it, recorded in the JSON.
    :return: the chosen prior, its metadata holding the provenance and the selection record.
    :raises ValueError: for a bad argument, before any work.
    """
    c = check_training_arguments(family, sizes, n_train, n_validation, masks_per_layout, mask_max_timesteps, widths,
                                 depth, epochs, batch_size, lr, seed)
    sizes, n_train, n_validation, masks_per_layout, mask_max_timesteps, widths, depth, epochs, batch_size, seed = (
        c["sizes"], c["n_train"], c["n_validation"], c["masks_per_layout"], c["mask_max_timesteps"], c["widths"],
        c["depth"], c["epochs"], c["batch_size"], c["seed"])
    start = time.perf_counter()
    torch.set_num_threads(1)
    unknown = len(family.knowledge_codes) - 1
    raw: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {"train": [], "validation": []}
    ids: dict[str, dict[str, list[str]]] = {"train": {}, "validation": {}}
    for s in sizes:
        train_layouts, val_layouts = family_sets(family, s, n_train, n_validation)
        for name, layouts, salt in (("train", train_layouts, 0), ("validation", val_layouts, 1)):
            ids[name][str(s)] = [layout_id(x) for x in layouts]
            codes, truth = knowledge_examples(family, layouts, masks_per_layout, seed * 1000 + s * 10 + salt,
                                              mask_max_timesteps)
            if augment_transpose and name == "train":
                codes, truth = (np.concatenate([x, _transposed(x, s)]) for x in (codes, truth))
            raw[name].append((s, codes, truth))
    seen = set()
    for _, codes, truth in raw["train"]:
        seen.update(np.unique(truth[codes == unknown]).tolist())
    classes = tuple(c for i, c in enumerate(family.knowledge_codes[:-1]) if i in seen) or (
        family.knowledge_codes[0],)
    class_of_code = np.zeros(len(family.knowledge_codes), dtype=np.int64)
    for k, c in enumerate(classes):
        class_of_code[family.knowledge_codes.index(c)] = k
    data = {name: [(_planes(c, len(family.knowledge_codes), s), _targets(c, t, class_of_code, unknown, s))
                   for s, c, t in raw[name]] for name in raw}
    build_s = time.perf_counter() - start
    record, best = [], None
    for width in widths:
        net, losses, val_losses, best_epoch = fit_network(data["train"], data["validation"],
                                                          len(family.knowledge_codes), len(classes), width, depth,
                                                          epochs, batch_size, lr, seed)
        val = min(val_losses)
        record.append({"width": width, "validation_log_loss": round(val, 6), "best_epoch": best_epoch,
                       "validation_log_loss_per_epoch": [round(x, 6) for x in val_losses],
                       "train_loss": [round(x, 6) for x in losses]})
        if best is None or val < best[0]:
            best = (val, width, net)
    assert best is not None
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "family": family.name,
        "family_describe": family.describe(), "knowledge_codes": list(family.knowledge_codes),
        "classes": list(classes), "sizes": list(sizes), "width": best[1], "depth": depth,
        "training": {"method": "cross-entropy on simulated knowledge masks (no discriminator)",
                     "n_train": n_train, "n_validation": n_validation, "masks_per_layout": masks_per_layout,
                     "mask_max_timesteps": mask_max_timesteps, "epochs": epochs, "batch_size": batch_size,
                     "lr": lr, "seed": seed, "augment_transpose": bool(augment_transpose), "command": command,
                     "package_version": __version__,
                     "seconds": round(time.perf_counter() - start, 1), "build_seconds": round(build_s, 1)},
        "train_layout_ids": ids["train"], "validation_layout_ids": ids["validation"],
        "selection": {"metric": "validation log-loss (nats per unknown cell); the width of the lowest, each "
                                "candidate at its best epoch", "candidates": record,
                      "chosen_width": best[1]},
    }
    return FamilyPrior(best[2], meta)
