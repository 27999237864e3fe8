"""The layout prior of a task family: a learnt belief over the unknown cells, planned on with the family's rules.

A :class:`FamilyPrior` reads an agent's knowledge (the family's knowledge codes, ``unknown`` included), gives a
belief over each unknown cell's tile type from its :class:`~gan_transfer.prior.family_networks.BeliefNetwork`
(known cells are certain), and plans on it with the family's rules
(:func:`gan_transfer.engine.belief_planner.plan_on_belief`, the per-cell-marginal planner). It calls no
generator and no sampler at query time: the network is all it learnt, from the family's training layouts only
(:mod:`gan_transfer.prior.family_train`).

A checkpoint is a safetensors file beside a JSON file (:mod:`gan_transfer.prior.checkpoint`); the JSON names the
family, the sizes it serves, the classes, the architecture, the training and validation layout ids, the
training command and the selection record. :func:`load_family_prior` reads every field with its type and range
checked and compares the tensors the architecture implies with the file's header before reading it; nothing is
unpickled. Using a checkpoint of one family on another, or at a size it was not trained for, is a
``ValueError`` naming both.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gan_transfer.families.base import TaskFamily
from gan_transfer.prior.checkpoint import (
    TensorLayout,
    check_format,
    checkpoint_paths,
    load_checkpoint,
    save_checkpoint,
    tensor_specs,
)
from gan_transfer.prior.family_limits import MAX_CODES, MAX_DEPTH, MAX_WIDTH  # noqa: F401 (re-exported)
from gan_transfer.prior.family_networks import BeliefNetwork, belief_params
from gan_transfer.prior.limits import MAX_MAP_SIZE, check_params, get_field, int_field

#: what ``metadata["format"]`` says of a family prior
FORMAT = "gan_transfer.family_prior"
FORMAT_VERSION = 1
#: most layout ids a checkpoint's JSON may list (per set)
MAX_IDS = 100_000


def _names(meta: dict[str, Any], field: str, source: str, low: int, high: int) -> tuple[str, ...]:
    value = get_field(meta, field, source)
    if (not isinstance(value, list) or not low <= len(value) <= high
            or not all(isinstance(v, str) and 0 < len(v) <= 64 for v in value) or len(set(value)) != len(value)):
        raise ValueError(f"{source}: field {field!r} must be a list of {low}..{high} distinct short names")
    return tuple(value)


def _fields(meta: dict[str, Any], source: str) -> dict[str, Any]:
    """The checked architecture fields of a family prior's metadata."""
    check_format(meta, FORMAT, FORMAT_VERSION, "task-family prior", source)
    family = get_field(meta, "family", source)
    if not isinstance(family, str) or not 0 < len(family) <= 200:
        raise ValueError(f"{source}: field 'family' must be the family's name")
    codes = _names(meta, "knowledge_codes", source, 2, MAX_CODES)
    classes = _names(meta, "classes", source, 1, MAX_CODES)
    if not set(classes) <= set(codes[:-1]):
        raise ValueError(f"{source}: classes {list(classes)} must be knowledge codes of {list(codes[:-1])}")
    sizes = get_field(meta, "sizes", source)
    if (not isinstance(sizes, list) or not 1 <= len(sizes) <= MAX_MAP_SIZE
            or not all(isinstance(s, int) and not isinstance(s, bool) and 2 <= s <= MAX_MAP_SIZE for s in sizes)):
        raise ValueError(f"{source}: field 'sizes' must list layout sides in 2..{MAX_MAP_SIZE}")
    width = int_field(meta, "width", source, 1, MAX_WIDTH)
    depth = int_field(meta, "depth", source, 0, MAX_DEPTH)
    check_params(belief_params(len(codes), len(classes), width, depth), "width", source)
    return {"family": family, "knowledge_codes": codes, "classes": classes, "sizes": tuple(sizes),
            "width": width, "depth": depth}


def tensor_layout(meta: dict[str, Any], source: str) -> TensorLayout:
    """The tensors a family prior's metadata implies (checked fields; the network is built on the meta device)."""
    f = _fields(meta, source)
    with torch.device("meta"):
        net = BeliefNetwork(len(f["knowledge_codes"]), len(f["classes"]), f["width"], f["depth"])
    return TensorLayout(tensor_specs(net.state_dict()))


def check_finite_tensors(tensors: dict[str, torch.Tensor], source: str) -> None:
    """Refuse a belief network with a NaN or infinite weight: its beliefs would be NaN, and a plan on them fails
    only when first queried (in the families benchmark, after every other row ran).

    :param tensors: the network's tensors by name.
    :param source: where they came from (a file), named in the error.
    :raises ValueError: naming the source and the first such tensor.
    """
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise ValueError(f"{source}: tensor {name!r} of the layout prior holds NaN or infinite values")


class FamilyPrior:
    """A task family's learnt layout prior (module docs).

    :param network: the belief network.
    :param metadata: its checkpoint metadata (family, sizes, classes, architecture, provenance).
    """

    def __init__(self, network: BeliefNetwork, metadata: dict[str, Any]) -> None:
        f = _fields(metadata, "family prior metadata")
        self.network = network.eval()
        self.metadata = dict(metadata)
        self.family_name: str = f["family"]
        self.sizes: tuple[int, ...] = f["sizes"]
        self.classes: tuple[str, ...] = f["classes"]
        self.knowledge_codes: tuple[str, ...] = f["knowledge_codes"]
        self._class_codes = np.array([self.knowledge_codes.index(c) for c in self.classes])

    def check_family(self, family: TaskFamily, size: int | None = None) -> None:
        """Refuse a family (or size) this prior was not trained for.

        :raises ValueError: naming the prior's family and the one asked for (or the sizes), or the identity it was
            trained for and the family's today (:func:`~gan_transfer.families.identity.check_identity`).
        """
        if family.name != self.family_name or tuple(family.knowledge_codes) != self.knowledge_codes:
            raise ValueError(f"this layout prior was trained on task family {self.family_name!r}; it cannot serve "
                             f"task family {family.name!r}")
        if "family_describe" in self.metadata:  # its identity: another version of the family is refused
            from gan_transfer.families.identity import check_identity

            check_identity(self.metadata["family_describe"], family,
                           f"this layout prior of task family {self.family_name!r}")
        if size is not None and size not in self.sizes:
            raise ValueError(f"this layout prior of task family {self.family_name!r} serves sizes "
                             f"{list(self.sizes)}; size {size} is not one of them")

    def _codes(self, codes: np.ndarray) -> tuple[np.ndarray, int]:
        codes = np.asarray(codes)
        if codes.ndim == 1:
            codes = codes[None]
        if codes.ndim != 2 or not np.issubdtype(codes.dtype, np.integer):
            raise ValueError(f"knowledge codes must be an integer array [n, n_cells]; got {codes.dtype} "
                             f"{codes.shape}")
        size = int(round(codes.shape[1] ** 0.5))
        if size * size != codes.shape[1]:
            raise ValueError(f"knowledge codes hold {codes.shape[1]} cells, not a square layout")
        if size not in self.sizes:
            raise ValueError(f"this layout prior of task family {self.family_name!r} serves sizes "
                             f"{list(self.sizes)}; size {size} is not one of them")
        if codes.size and (codes.min() < 0 or codes.max() >= len(self.knowledge_codes)):
            raise ValueError(f"knowledge codes must lie in 0..{len(self.knowledge_codes) - 1}")
        return codes.astype(np.int64), size

    def logits(self, codes: np.ndarray) -> torch.Tensor:
        """``[n, n_classes, size, size]`` the network's logits for knowledge codes ``[n, n_cells]``."""
        codes, size = self._codes(codes)
        planes = torch.nn.functional.one_hot(torch.from_numpy(codes), len(self.knowledge_codes))
        planes = planes.to(torch.float32).reshape(len(codes), size, size, -1).permute(0, 3, 1, 2)
        return self.network(planes)

    def belief(self, codes: np.ndarray) -> np.ndarray:
        """``[n, n_cells, n_classes]`` probabilities of each cell's tile: the network's on unknown cells, certain on
        known ones (a known cell of a code outside the classes gets the first class: its outcome is known anyway).

        :param codes: ``[n, n_cells]`` (or one agent's ``[n_cells]``) knowledge codes.
        """
        codes, size = self._codes(codes)
        with torch.no_grad():
            probs = torch.softmax(self.logits(codes).to(torch.float64), dim=1)
        out = probs.permute(0, 2, 3, 1).reshape(len(codes), size * size, -1).numpy().copy()
        unknown = codes == len(self.knowledge_codes) - 1
        known_class = np.zeros(codes.shape, dtype=np.int64)
        for k, code in enumerate(self._class_codes):
            known_class[codes == code] = k
        out[~unknown] = np.eye(len(self.classes))[known_class[~unknown]]
        return out

    def plan(self, family: TaskFamily, codes: np.ndarray, gamma: float = 0.99) -> np.ndarray:
        """``[n_states, n_actions]``: the family's rules planned on this prior's belief for one agent's knowledge.

        :param family: the family (checked to be this prior's).
        :param codes: ``[n_cells]`` the agent's knowledge codes.
        :param gamma: discount of the plan.
        """
        from gan_transfer.engine.belief_planner import plan_on_belief

        _, size = self._codes(codes)
        self.check_family(family, size)
        return plan_on_belief(family, size, np.asarray(codes).reshape(-1), self.belief(codes)[0], self.classes, gamma)

    def save(self, path: str | os.PathLike) -> tuple[Path, Path]:
        """Write the checkpoint (``<path>.safetensors`` + ``<path>.json``) atomically."""
        return save_checkpoint(dict(self.network.state_dict()), self.metadata, path)


def load_family_prior(path: str | os.PathLike, family: TaskFamily | None = None) -> FamilyPrior:
    """Load a family prior's checkpoint, checked before anything is allocated (module docs); every weight must be
    finite (:func:`check_finite_tensors`).

    :param path: the checkpoint's stem or either of its files.
    :param family: if given, the family it must be of (else a ``ValueError`` naming both).
    """
    tensors, meta = load_checkpoint(path, tensor_layout)
    f = _fields(meta, str(path))
    check_finite_tensors(tensors, str(checkpoint_paths(Path(path))[0]))
    with torch.device("meta"):  # no initial draw: the tensors are the file's
        net = BeliefNetwork(len(f["knowledge_codes"]), len(f["classes"]), f["width"], f["depth"])
    net.load_state_dict({k: v.to(torch.float32) for k, v in tensors.items()}, assign=True)
    prior = FamilyPrior(net, meta)
    if family is not None:
        prior.check_family(family)
    return prior
