"""Training a task family's layout prior (:class:`~gan_transfer.prior.family_prior.FamilyPrior`).

How the belief is learnt: **supervised cross-entropy on simulated knowledge masks**, no discriminator. For each
training layout, agents explore it with the family's own knowledge rule
(:func:`gan_transfer.dataset.family.simulate_family_knowledge`: half uniformly random, half epsilon-greedy on the
layout's Q*, for a log-uniform number of steps), optionally joined by the knowledge states of planners that know
only what they saw (``planner_runs``: the yardstick's; ``refine_runs``: the prior's own planner after a first
training; :mod:`gan_transfer.prior.family_masks`), and the network is trained to predict every cell the agent
does not know from what it does (the true tile is the target). The minimiser of this loss is the conditional
distribution of a cell's tile given the knowledge, under the masks' distribution: on states whose unknown cells
say nothing more of the layout (a random walker's, a planner's) that is the family's posterior, the marginals the
exact posterior planner plans on; the Q*-greedy half's knowledge depends on the layout beyond what it shows (it
goes to the gap), which is why the planners' states help (the shipped priors' README gives the figures). A
discriminator would add a second estimate of the same quantity at the price of an unstable game; it is not used.

Layouts: the family's ``train`` set at every size, minus every layout whose content is in the validation set or
in the first :data:`HELD_OUT_TEST` of the test set (the sets' seed ranges are disjoint, their contents need not
be); validation: the ``validation`` set. An unsplit family, which has no sets: its layouts with index
``i % 5 != 4`` train, the rest validate (it is evaluated on all of its layouts, so its test is in-sample).
Settings are chosen on validation layouts: each candidate width (and, with ``refine_runs``, its refined network)
is trained with the same seed and the one of lowest validation log-loss (mean cross-entropy per unknown cell,
nats), or with ``select_by="planning_regret"`` of lowest regret of the planner on its belief on the validation
layouts, is kept; the record of every candidate is saved in the checkpoint's JSON. The test set's layouts are
read only to be kept out of training. Same arguments, same seed -> the same bytes (one torch thread).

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
from gan_transfer.prior.family_masks import planner_examples, planning_regret
from gan_transfer.prior.family_networks import BeliefNetwork
from gan_transfer.prior.family_prior import FORMAT, FORMAT_VERSION, MAX_DEPTH, MAX_WIDTH, FamilyPrior
from gan_transfer.progress import progress_log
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
    for _ in range(3):  # asked -> at most the family's count (known before drawing) -> what the set holds
        try:
            return family.layout_set(size, name, n, exclude=exclude)
        except ValueError as err:
            found = re.search(r"holds (?:only|at most) ([\d,]+) distinct", str(err))
            if found is None or int(found.group(1).replace(",", "")) in (0, n):
                raise
            n = int(found.group(1).replace(",", ""))
    return family.layout_set(size, name, n, exclude=exclude)


def _check_mask_memory(raw: dict[str, list[tuple[int, np.ndarray, np.ndarray]]], widths: Sequence[int],
                       n_classes: int) -> None:
    """The masks drawn, planners' states included, bounded by their memory
    (:func:`gan_transfer.families.limits.training_bytes`; already bounded at their worst case before any work,
    :func:`gan_transfer.families.limits.check_training_size`: this is the check of what was drawn)."""
    from gan_transfer.families.limits import MEMORY_BUDGET, training_bytes

    val = {s: len(c) for s, c, _ in raw["validation"]}
    total = sum(training_bytes(s * s, len(c), val.get(s, 0), max(widths), n_classes) for s, c, _ in raw["train"])
    if total > MEMORY_BUDGET:
        counts = {s: (len(c), val.get(s, 0)) for s, c, _ in raw["train"]}
        raise ValueError(f"the training and validation masks (per size {counts}, the planner runs' states included) "
                         f"take about {total / 2**30:.2f} GiB; at most {MEMORY_BUDGET / 2**30:.2f} GiB (memory): use "
                         "fewer --planner-runs, --masks-per-layout or layouts")


def knowledge_examples(family: TaskFamily, layouts: Sequence[Layout], per_layout: int, seed: int,
                       max_timesteps: int) -> tuple[np.ndarray, np.ndarray]:
    """Simulated knowledge masks of the layouts and each mask's full layout codes.

    :return: ``(codes [n, n_cells] uint8, truth [n, n_cells] uint8)``, ``n = len(layouts) * per_layout`` (a byte per
        cell: codes are below :data:`~gan_transfer.prior.family_limits.MAX_CODES`).
    """
    model = family.exact_model(list(layouts))
    stationary = not np.all(model.step_scale == model.step_scale[0])
    q = exact.optimal_q_tables(model, 0.95, stationary_reward=stationary)
    codes, lay = simulate_family_knowledge(family, model, q, per_layout, seed, max_timesteps)
    truth = layout_knowledge(family, list(layouts)).astype(np.uint8)[lay]
    return codes.astype(np.uint8), truth


class Masks:
    """One size's knowledge masks as the network trains on them, a byte per cell: ``codes`` ``uint8 [n, side,
    side]`` and ``targets`` ``int8 [n, side, side]`` (a cell's class, -100 where it is known: ignored). The
    network's input, one-hot planes (20 B per cell), is made per batch by :meth:`planes`, bit for bit what a whole
    set's planes would hold, so a batch trains as it did when every plane was kept.

    :param codes: the knowledge codes.
    :param targets: the targets.
    :param n_codes: the family's number of knowledge codes.
    """

    def __init__(self, codes: torch.Tensor, targets: torch.Tensor, n_codes: int) -> None:
        self.codes, self.targets, self.n_codes = codes, targets, int(n_codes)

    def __len__(self) -> int:
        return len(self.codes)

    def planes(self, idx: torch.Tensor | slice) -> torch.Tensor:
        """``float32 [b, n_codes, side, side]`` one-hot planes of the masks ``idx``."""
        codes = self.codes[idx]
        one_hot = torch.nn.functional.one_hot(codes.to(torch.int64), self.n_codes).to(torch.float32)
        return one_hot.permute(0, 3, 1, 2).contiguous()

    def target(self, idx: torch.Tensor | slice) -> torch.Tensor:
        """``int64 [b, side, side]`` targets of the masks ``idx``."""
        return self.targets[idx].to(torch.int64)

    def joined(self, other: Masks) -> Masks:
        """These masks, then ``other``'s."""
        return Masks(torch.cat([self.codes, other.codes]), torch.cat([self.targets, other.targets]), self.n_codes)


def _masks(codes: np.ndarray, truth: np.ndarray, class_of_code: np.ndarray, unknown: int, size: int,
           n_codes: int) -> Masks:
    """The masks of one size (:class:`Masks`), their targets from the true layouts (a byte per cell throughout)."""
    target = np.where(codes == unknown, class_of_code.astype(np.int8)[truth], np.int8(-100))  # -100: ignored
    shape = (len(codes), size, size)
    return Masks(torch.from_numpy(np.ascontiguousarray(codes, dtype=np.uint8).reshape(shape)),
                 torch.from_numpy(target.astype(np.int8, copy=False).reshape(shape)), n_codes)


def _log_loss(net: BeliefNetwork, data: list[Masks]) -> float:
    """The mean cross-entropy per unknown cell; each size's masks go through the network in chunks of
    :func:`gan_transfer.families.limits.validation_chunk` (one chunk for the shipped priors' validation sets: the
    same figure as one batch) and the loss is taken on their logits together."""
    from gan_transfer.families.limits import validation_chunk

    total, count = 0.0, 0
    with torch.no_grad():
        for masks in data:
            if not len(masks):
                continue
            side = masks.codes.shape[-1]
            step = validation_chunk(side * side, _width(net))
            logits = torch.cat([net(masks.planes(slice(i, i + step))) for i in range(0, len(masks), step)])
            target = masks.target(slice(None))
            loss = torch.nn.functional.cross_entropy(logits, target, ignore_index=-100, reduction="sum")
            total += float(loss)
            count += int((target != -100).sum())
    return total / max(count, 1)


def _width(net: BeliefNetwork) -> int:
    """The widest layer of a belief network (its convolutions' output channels)."""
    return max((m.out_channels for m in net.modules() if isinstance(m, torch.nn.Conv2d)), default=1)


def fit_network(train: list[Masks], validation: list[Masks],
                n_codes: int, n_classes: int, width: int, depth: int, epochs: int, batch_size: int, lr: float,
                seed: int, init: BeliefNetwork | None = None,
                log: Any = None) -> tuple[BeliefNetwork, list[float], list[float], int]:
    """Train a belief network by cross-entropy on the unknown cells (a small loop of its own), keeping the epoch of
    lowest validation log-loss.

    :param train: per size, the masks (:class:`Masks`).
    :param validation: the same of the validation layouts.
    :param init: a network to go on training (default: a new one, drawn from ``seed``).
    :param log: ``print``-like callable for a line per epoch, or ``None``.
    :return: the network at its best epoch, the mean training loss and the validation log-loss per epoch, and
        the best epoch (1-based).
    """
    torch.manual_seed(seed)
    net = BeliefNetwork(n_codes, n_classes, width, depth)
    if init is not None:
        net.load_state_dict(init.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    losses, val_losses = [], []
    best_state, best_epoch = None, 0
    for epoch_index in range(epochs):
        net.train()
        batches = [(i, idx) for i, masks in enumerate(train)
                   for idx in torch.randperm(len(masks), generator=gen).split(batch_size)]
        order = torch.randperm(len(batches), generator=gen).tolist()
        epoch = []
        for b in order:
            i, idx = batches[b]
            loss = torch.nn.functional.cross_entropy(net(train[i].planes(idx)), train[i].target(idx),
                                                     ignore_index=-100)
            opt.zero_grad()
            loss.backward()
            opt.step()
            epoch.append(float(loss.detach()))
        losses.append(float(np.mean(epoch)))
        net.eval()
        val_losses.append(_log_loss(net, validation))
        if log is not None:
            log(f"width {width}: epoch {epoch_index + 1} of {epochs}, train loss {losses[-1]:.4f}, validation "
                f"log-loss {val_losses[-1]:.4f}")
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
                             epochs: int, batch_size: int, lr: float, seed: int, planner_runs: int = 0,
                             refine_runs: int = 0, refine_epochs: int = 0, select_by: str = "log_loss",
                             validation_runs: int = 4, augment_transpose: bool = False) -> dict[str, Any]:
    """The checked arguments of :func:`train_family_prior` (a ``ValueError`` naming the first bad one), the masks
    and planner runs they ask for bounded by their memory at the worst case
    (:func:`gan_transfer.families.limits.check_training_size`)."""
    from gan_transfer.families.limits import check_training_size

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
    planner_runs, refine_runs = _int(planner_runs, "planner_runs", 0, 100), _int(refine_runs, "refine_runs", 0, 100)
    refine_epochs = _int(refine_epochs, "refine_epochs", 0, 10_000)
    if (refine_runs > 0) != (refine_epochs > 0):
        raise ValueError(f"refine_runs is {refine_runs} and refine_epochs {refine_epochs}; give both or neither")
    if select_by not in SELECTION_METRICS:
        raise ValueError(f"select_by is {select_by!r}; expected one of {list(SELECTION_METRICS)}")
    validation_runs = _int(validation_runs, "validation_runs", 1, 100)
    if len(family.knowledge_codes) < 2:
        raise ValueError(f"task family {family.name!r} names no knowledge codes")
    check_training_size(family, sizes, n_train, n_validation, masks_per_layout, widths, bool(augment_transpose),
                        planner_runs, refine_runs, validation_runs if select_by == "planning_regret" else 0)
    return {"sizes": sizes, "n_train": n_train, "n_validation": n_validation, "masks_per_layout": masks_per_layout,
            "mask_max_timesteps": mask_max_timesteps, "widths": widths, "depth": depth, "epochs": epochs,
            "batch_size": batch_size, "seed": seed, "planner_runs": planner_runs, "refine_runs": refine_runs,
            "refine_epochs": refine_epochs, "select_by": select_by, "validation_runs": validation_runs}


#: what a candidate is chosen by: its validation log-loss, or its planner's regret on the validation layouts
SELECTION_METRICS = {
    "log_loss": "validation log-loss (nats per unknown cell); the candidate of the lowest, each at its best epoch",
    "planning_regret": "validation planning regret: the mean regret of the BeliefPlanner on the candidate's belief "
                       "(epsilon 0.05, gamma 0.99, regret = optimum's exact success minus the greedy policy's, "
                       "averaged over every 20 steps to mask_max_timesteps) on the validation layouts, "
                       "validation_runs seeds each; the candidate of the lowest, the yardstick's (unknown cells "
                       "free) on the same runs beside it",
}


def _examples(family: TaskFamily, layouts: Sequence[Layout], size: int, seed: int, masks_per_layout: int,
              mask_max_timesteps: int, planner_runs: int, transpose: bool) -> tuple[np.ndarray, np.ndarray]:
    """The explorers' masks of the layouts, then the yardstick planner's states (:mod:`family_masks`), transposed
    copies after them if asked."""
    codes, truth = knowledge_examples(family, layouts, masks_per_layout, seed, mask_max_timesteps)
    if planner_runs:
        more = planner_examples(family, layouts, planner_runs, seed, mask_max_timesteps)
        codes, truth = np.concatenate([codes, more[0]]), np.concatenate([truth, more[1]])
    if transpose:
        codes, truth = (np.concatenate([x, _transposed(x, size)]) for x in (codes, truth))
    return codes, truth


def train_family_prior(family: TaskFamily, sizes: Sequence[int] | None = None, n_train: int = 1000,
                       n_validation: int = 50, masks_per_layout: int = 24, mask_max_timesteps: int = 2000,
                       widths: Sequence[int] = (16, 32), depth: int = 6, epochs: int = 8, batch_size: int = 128,
                       lr: float = 3e-3, seed: int = 0, augment_transpose: bool = False, planner_runs: int = 0,
                       refine_runs: int = 0, refine_epochs: int = 0, select_by: str = "log_loss",
                       validation_runs: int = 4, command: str = "", log: Any = None) -> FamilyPrior:
    """Train a family's layout prior on its training layouts, choosing the candidate on its validation layouts.

    :param family: the task family.
    :param sizes: the sides to serve (default: all of the family's).
    :param n_train: training layouts per size (an unsplit family: at most its own).
    :param n_validation: validation layouts per size.
    :param masks_per_layout: simulated explorers' knowledge masks per layout.
    :param mask_max_timesteps: the longest simulated exploration (and the planners' runs' length).
    :param widths: candidate widths.
    :param depth: residual blocks.
    :param epochs: passes over the training masks.
    :param batch_size: masks per step.
    :param lr: Adam's step size.
    :param seed: seed of the masks and of training.
    :param augment_transpose: also train on every training mask and layout transposed (only right for a family
        whose layouts are as likely as their transposes, e.g. MiniGrid's crossings; validation is never augmented).
    :param planner_runs: yardstick-planner runs per layout whose knowledge states join the explorers' masks, of
        the training and of the validation layouts (:mod:`gan_transfer.prior.family_masks`; 0: none).
    :param refine_runs: after the first training of a width, its own planner's runs per training layout whose
        states join the training masks, and training goes on ``refine_epochs`` epochs; the refined network is a
        candidate of its own beside the first (0: no refinement).
    :param refine_epochs: the refinement's epochs (with ``refine_runs``).
    :param select_by: ``"log_loss"`` or ``"planning_regret"`` (:data:`SELECTION_METRICS`).
    :param validation_runs: planner runs per validation layout of the planning regret.
    :param command: the command that trained it, recorded in the JSON.
    :param log: ``print``-like callable for the stages' lines (:class:`~gan_transfer.progress.ProgressLog`: the
        masks of each size, every epoch, each candidate's validation figure), or ``None``.
    :return: the chosen prior, its metadata holding the provenance and the selection record.
    :raises ValueError: for a bad argument, before any work.
    """
    checked = check_training_arguments(family, sizes, n_train, n_validation, masks_per_layout, mask_max_timesteps,
                                       widths, depth, epochs, batch_size, lr, seed, planner_runs, refine_runs,
                                       refine_epochs, select_by, validation_runs, augment_transpose)
    sizes, n_train, n_validation, masks_per_layout, mask_max_timesteps, widths, depth, epochs, batch_size, seed = (
        checked["sizes"], checked["n_train"], checked["n_validation"], checked["masks_per_layout"],
        checked["mask_max_timesteps"], checked["widths"], checked["depth"], checked["epochs"], checked["batch_size"],
        checked["seed"])
    planner_runs, refine_runs, refine_epochs = checked["planner_runs"], checked["refine_runs"], checked["refine_epochs"]
    validation_runs, select_by = checked["validation_runs"], checked["select_by"]
    start = time.perf_counter()
    torch.set_num_threads(1)
    n_codes, unknown = len(family.knowledge_codes), len(family.knowledge_codes) - 1
    raw: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {"train": [], "validation": []}
    ids: dict[str, dict[str, list[str]]] = {"train": {}, "validation": {}}
    sets: dict[str, dict[int, list[Layout]]] = {"train": {}, "validation": {}}
    say = progress_log(log)
    for s in sizes:
        train_layouts, val_layouts = family_sets(family, s, n_train, n_validation)
        for name, layouts, salt in (("train", train_layouts, 0), ("validation", val_layouts, 1)):
            say(f"{family.name} {s}x{s}: {name} masks of {len(layouts):,} layouts ({masks_per_layout} per layout"
                + (f", {planner_runs} planner runs each" if planner_runs else "") + ")")
            ids[name][str(s)] = [layout_id(x) for x in layouts]
            sets[name][s] = layouts
            codes, truth = _examples(family, layouts, s, seed * 1000 + s * 10 + salt, masks_per_layout,
                                     mask_max_timesteps, planner_runs, augment_transpose and name == "train")
            raw[name].append((s, codes, truth))
    _check_mask_memory(raw, widths, len(family.knowledge_codes) - 1)  # the planners' states, as they ran
    seen = set()
    for _, codes, truth in raw["train"]:
        seen.update(np.unique(truth[codes == unknown]).tolist())
    classes = tuple(c for i, c in enumerate(family.knowledge_codes[:-1]) if i in seen) or (
        family.knowledge_codes[0],)
    class_of_code = np.zeros(n_codes, dtype=np.int64)
    for k, c in enumerate(classes):
        class_of_code[family.knowledge_codes.index(c)] = k
    data = {name: [_masks(c, t, class_of_code, unknown, s, n_codes) for s, c, t in raw[name]] for name in raw}
    del raw
    build_s = time.perf_counter() - start
    meta: dict[str, Any] = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "family": family.name,
        "family_describe": family.describe(), "knowledge_codes": list(family.knowledge_codes),
        "classes": list(classes), "sizes": list(sizes), "width": widths[0], "depth": depth}

    def as_prior(net: BeliefNetwork, width: int) -> FamilyPrior:
        return FamilyPrior(net, {**meta, "width": width})

    def regret(belief: Any) -> np.ndarray:  # the validation runs' regrets, every size's runs in a row
        return np.concatenate([planning_regret(family, sets["validation"][s], validation_runs, seed + 7,
                                               mask_max_timesteps, belief, classes if belief else ())
                               for s in sizes])

    say(f"masks built in {build_s:.1f} s; training {len(widths)} width(s) x {epochs} epochs")
    if select_by == "planning_regret":
        say(f"yardstick's validation planning regret ({validation_runs} runs per validation layout)")
    yardstick = regret(None) if select_by == "planning_regret" else None
    record, best = [], None
    for width in widths:
        net, losses, val_losses, best_epoch = fit_network(data["train"], data["validation"], n_codes, len(classes),
                                                          width, depth, epochs, batch_size, lr, seed, log=log)
        rounds = [(net, {"width": width, "round": 1, "best_epoch": best_epoch, "losses": losses,
                         "val_losses": val_losses})]
        if refine_runs:
            say(f"width {width}: refinement, {refine_runs} runs of its planner per training layout, then "
                f"{refine_epochs} epochs")
            extra = []
            for s in sizes:
                codes, truth = planner_examples(family, sets["train"][s], refine_runs, seed * 1000 + s * 10 + 2,
                                                mask_max_timesteps, as_prior(net, width).belief, classes)
                if augment_transpose:
                    codes, truth = (np.concatenate([x, _transposed(x, s)]) for x in (codes, truth))
                extra.append(_masks(codes, truth, class_of_code, unknown, s, n_codes))
            more = [m.joined(e) for m, e in zip(data["train"], extra)]
            net2, losses2, val_losses2, best2 = fit_network(more, data["validation"], n_codes, len(classes), width,
                                                            depth, refine_epochs, batch_size, lr, seed + 1, init=net,
                                                            log=log)
            rounds.append((net2, {"width": width, "round": 2, "best_epoch": best2, "losses": losses2,
                                  "val_losses": val_losses2, "refine_masks": int(sum(len(e) for e in extra))}))
        for candidate, info in rounds:
            entry = {"width": info["width"], "validation_log_loss": round(min(info["val_losses"]), 6),
                     "best_epoch": info["best_epoch"],
                     "validation_log_loss_per_epoch": [round(x, 6) for x in info["val_losses"]],
                     "train_loss": [round(x, 6) for x in info["losses"]]}
            if refine_runs:
                entry["round"] = info["round"]
                if "refine_masks" in info:
                    entry["refine_masks"] = info["refine_masks"]
            score = entry["validation_log_loss"]
            if yardstick is not None:
                r = regret(as_prior(candidate, width).belief)
                entry["validation_planning_regret"] = round(float(r.mean()), 6)
                entry["validation_regret_vs_yardstick"] = round(float(r.mean() / max(yardstick.mean(), 1e-12)), 4)
                score = float(r.mean())
            say(f"candidate {len(record) + 1} (width {info['width']}, round {info['round']}): validation "
                f"log-loss {entry['validation_log_loss']:.4f}"
                + (f", planning regret {entry['validation_planning_regret']:.4g}" if yardstick is not None else ""))
            record.append(entry)
            if best is None or score < best[0]:
                best = (score, width, candidate, len(record) - 1)
    assert best is not None
    selection: dict[str, Any] = {"metric": SELECTION_METRICS[select_by], "candidates": record,
                                 "chosen_width": best[1], "chosen_candidate": best[3]}
    if yardstick is not None:
        selection["validation_yardstick_regret"] = round(float(yardstick.mean()), 6)
        selection["validation_runs"] = int(len(yardstick))
    meta.update({
        "width": best[1],
        "training": {"method": "cross-entropy on simulated knowledge masks (no discriminator)",
                     "n_train": n_train, "n_validation": n_validation, "masks_per_layout": masks_per_layout,
                     "mask_max_timesteps": mask_max_timesteps, "epochs": epochs, "batch_size": batch_size,
                     "lr": lr, "seed": seed, "augment_transpose": bool(augment_transpose),
                     "planner_runs": planner_runs, "refine_runs": refine_runs, "refine_epochs": refine_epochs,
                     "select_by": select_by, "validation_runs": validation_runs, "command": command,
                     "package_version": __version__,
                     "seconds": round(time.perf_counter() - start, 1), "build_seconds": round(build_s, 1)},
        "train_layout_ids": ids["train"], "validation_layout_ids": ids["validation"],
        "selection": selection,
    })
    return FamilyPrior(best[2], meta)
