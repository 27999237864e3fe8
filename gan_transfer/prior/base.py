"""What every prior over Q-tables shares: its map size and the checks on the tables handed to it."""

from __future__ import annotations

import abc
import hashlib
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.envs.model import N_ACTIONS
from gan_transfer.prior.checkpoint import TensorLayout, ids_sha256, save_checkpoint


def _jsonable(value: Any) -> Any:
    """Plain JSON types for a config dict (numpy scalars and arrays, tuples, paths)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist()) if value.size <= 64 else f"<array {value.shape}>"
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def data_sha256(q_tables: np.ndarray, map_ids: Sequence[str] | None) -> str:
    """sha256 of a dataset's tables (float64, C order) followed by its map ids joined by newlines."""
    h = hashlib.sha256(np.ascontiguousarray(q_tables, dtype=np.float64).tobytes())
    if map_ids is not None:
        h.update("\n".join(map_ids).encode())
    return h.hexdigest()


def dataset_family(data: Any) -> dict[str, Any] | None:
    """The task family a dataset or training set records (``config["maps"]["family"]`` of a dataset built with
    ``family=``, ``config["family"]`` of the any-size prior's training set); ``None``: FrozenLake's maps."""
    config = getattr(data, "config", None)
    if not isinstance(config, dict):
        return None
    maps = config.get("maps")
    return config.get("family") or (maps.get("family") if isinstance(maps, dict) else None)


class TablePrior(abc.ABC):
    """The contract every prior over Q-tables keeps (GAN, conditional GAN, Gaussian mixture), with the
    size checks, table validation and train-data bookkeeping they share.

    What the agents, the benchmark and the CLI may rely on:

    - ``sample(n, seed)``: ``n`` tables ``[n, n_states, 4]`` in Q scale;
    - ``score(q)``: how much the prior believes in tables ``[..., n_states, 4]``, in [0, 1];
    - ``grad(q, loss)``: ``dL/dQ`` of that belief's loss, the shape of ``q`` (the prior terms' step);
    - ``numpy_discriminator()``: the single-table score and gradient in numpy, for step loops;
    - ``to_tensors()`` / ``metadata()`` and the classmethod ``from_tensors(tensors, metadata)``: the
      checkpoint (safetensors + JSON), checked by ``tensor_layout(metadata)`` before allocation;
    - ``conditional``: ``True`` for a prior conditioned on the agent's tile knowledge, whose
      ``sample``, ``score``, ``grad`` and ``numpy_discriminator`` then also take ``knowledge=``
      (tile codes; ``None`` is "nothing known") and which adds ``propose(knowledge, n, seed)``;
    - ``mean_table``, ``size``, ``n_states``, ``train_map_ids``, ``test_map_ids``.

    Subclasses set ``size`` and ``n_states``; ``_label`` names the prior in error messages.
    """

    size: int
    n_states: int
    #: conditioned on the agent's tile knowledge (a ``knowledge=`` argument to the methods below)
    conditional: bool = False

    @abc.abstractmethod
    def sample(self, n: int, seed: int = 0) -> np.ndarray:
        """``n`` tables ``[n, n_states, 4]`` drawn from the prior, in Q scale."""

    @abc.abstractmethod
    def score(self, q: np.ndarray) -> np.ndarray | float:
        """The prior's belief in tables ``[..., n_states, 4]``, in [0, 1]."""

    @abc.abstractmethod
    def grad(self, q: np.ndarray, loss: str = "squared") -> np.ndarray:
        """``dL/dQ`` of the belief's loss (``"squared"``: ``(1 - score)^2``), the shape of ``q``."""

    @abc.abstractmethod
    def numpy_discriminator(self) -> Any:
        """An object with ``score(q)`` and ``grad(q, loss)`` for one table, in numpy (no torch per step)."""

    @abc.abstractmethod
    def metadata(self) -> dict[str, Any]:
        """The checkpoint's JSON: format, architecture, sizes, Q scale, training data and command."""

    @abc.abstractmethod
    def to_tensors(self) -> dict[str, Any]:
        """The checkpoint's tensors (weights, mean table, map ids), for safetensors."""

    @classmethod
    @abc.abstractmethod
    def from_tensors(cls, tensors: dict[str, Any], metadata: dict[str, Any], *args: Any, **kwargs: Any) -> TablePrior:
        """The prior rebuilt from :meth:`to_tensors` and :meth:`metadata` (checked before allocation)."""

    @staticmethod
    @abc.abstractmethod
    def _fields(metadata: Any, source: str) -> dict[str, Any]:
        """The metadata's fields, each typed and range-checked (a ``ValueError`` naming ``source``)."""

    @staticmethod
    @abc.abstractmethod
    def _layout(fields: dict[str, Any]) -> TensorLayout:
        """The tensors (names, dtypes, shapes) that checked fields imply."""
    _label = "prior"
    #: file stem that :meth:`save` writes inside a folder: ``<prefix>_<n>x<n>``
    _stem_prefix = "prior"

    @classmethod
    def tensor_layout(cls, metadata: Any, source: str = "prior metadata") -> TensorLayout:
        """The tensors a checkpoint with this metadata must hold, from its checked fields (nothing is built).

        Each prior class supplies ``_fields`` (the metadata's checked fields) and ``_layout`` (the
        tensors those fields imply).

        :param metadata: the checkpoint's parsed JSON.
        :param source: the file, named in every error.
        :return: the layout :func:`~gan_transfer.prior.checkpoint.check_layout` compares a file's header with.
        :raises ValueError: naming the file and the first field that is missing, mistyped, out of range or
            declares a prior over the caps of :mod:`gan_transfer.prior.limits`.
        """
        return cls._layout(cls._fields(metadata, source))

    def save(self, path: str | os.PathLike) -> tuple[Path, Path]:
        """Write ``<stem>.safetensors`` and ``<stem>.json``.

        :param path: the stem or either file name; an existing folder gets ``<prefix>_<n>x<n>`` inside.
        :return: the two paths written.
        """
        path = Path(path)
        if path.is_dir():
            path = path / f"{self._stem_prefix}_{self.size}x{self.size}"
        return save_checkpoint(self.to_tensors(), self.metadata(), path)

    @property
    def family(self) -> dict[str, Any] | None:
        """The task family whose dataset the prior was trained on (the ``describe()`` its metadata's ``dataset``
        record holds under ``family``); ``None``: FrozenLake's maps, as every prior trained before families."""
        return (self.dataset_info or {}).get("family")

    def check_trained_family(self, family: Any, what: str = "the prior") -> None:
        """Refuse to use the prior on another family than the one it was trained on.

        :param family: the task family it is used on (``None``: FrozenLake's maps).
        :param what: the prior, for the error.
        :raises ValueError: naming both families.
        """
        from gan_transfer.families.lake_grid import check_same_family

        check_same_family(self.family, family, what)

    def _check_recorded_ids(self) -> None:
        """Refuse stored map ids whose hash differs from the one the metadata records."""
        for key, ids in (("train_ids_sha256", self.train_map_ids), ("test_ids_sha256", self.test_map_ids)):
            recorded = self.dataset_info.get(key)
            if recorded is not None and ids and recorded != ids_sha256(ids):
                raise ValueError(f"the stored map ids do not match the metadata's {key}")

    def check_fits(self, n_states: int) -> None:
        """Raise a ValueError unless the prior's tables have ``n_states`` states."""
        if int(n_states) != self.n_states:
            raise ValueError(
                f"the {self._label} is for {self.size}x{self.size} maps ({self.n_states} states), "
                f"but the environment has {n_states} states"
            )

    def _check_tables(self, q: np.ndarray, name: str = "Q-tables") -> np.ndarray:
        """``q`` as float64 ``[..., n_states, 4]``, finite, or a ValueError naming the problem."""
        q = np.asarray(q, dtype=np.float64)
        if q.ndim < 2 or q.shape[-2:] != (self.n_states, N_ACTIONS):
            raise ValueError(f"{name} have shape {q.shape}; expected (..., {self.n_states}, {N_ACTIONS})")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{name} contain NaN or infinite values")
        return q

    def _resolve_data(
        self,
        data: Any,
        test_tables: np.ndarray | None,
        train_map_ids: Sequence[str] | None,
        test_map_ids: Sequence[str] | None,
    ) -> tuple[np.ndarray, np.ndarray | None, dict[str, Any]]:
        if hasattr(data, "q_tables") and hasattr(data, "train_idx"):
            if test_tables is not None or train_map_ids is not None or test_map_ids is not None:
                raise ValueError("with a Dataset, the split comes from the dataset: drop test_tables and map ids")
            tables = self._check_tables(data.q_tables, "dataset Q-tables")
            ids = [str(i) for i in data.map_ids]
            train_idx, test_idx = np.asarray(data.train_idx), np.asarray(data.test_idx)
            train, test = tables[train_idx], tables[test_idx]
            self.train_map_ids = sorted(ids[i] for i in train_idx)
            self.test_map_ids = sorted(ids[i] for i in test_idx)
            config = dict(getattr(data, "config", {}) or {})
            info = {
                "solver": config.get("solver"),
                "reward": config.get("reward"),
                "gamma": config.get("gamma"),
                "seed": config.get("seed"),
                "split_seed": config.get("split_seed"),
                "data_sha256": data_sha256(tables, ids),
                "data_sha256_of": "float64 q_tables bytes, then the map ids joined by newlines",
                "n_maps": len(ids),
                "config": _jsonable(config),
            }
            meta = dict(getattr(data, "meta", {}) or {})
            info["file_sha256"] = meta.get("data_sha256")
            info["created"] = meta.get("created")
            info["path"] = None if getattr(data, "path", None) is None else str(data.path)
            if dataset_family(data) is not None:  # a family's dataset: its identity (FrozenLake's: none, as ever)
                info["family"] = dataset_family(data)
        else:
            train = self._check_tables(data, "train Q-tables")
            if train.ndim != 3:
                raise ValueError(f"train Q-tables have shape {train.shape}; expected (n, {self.n_states}, 4)")
            test = None if test_tables is None else self._check_tables(test_tables, "test Q-tables")
            if test is not None and test.ndim != 3:
                raise ValueError(f"test Q-tables have shape {test.shape}; expected (n, {self.n_states}, 4)")
            if train_map_ids is not None and len(train_map_ids) != len(train):
                raise ValueError(f"{len(train_map_ids)} train map ids for {len(train)} train tables")
            if test_map_ids is not None and test is not None and len(test_map_ids) != len(test):
                raise ValueError(f"{len(test_map_ids)} test map ids for {len(test)} test tables")
            self.train_map_ids = sorted(str(i) for i in train_map_ids) if train_map_ids is not None else []
            self.test_map_ids = sorted(str(i) for i in test_map_ids) if test_map_ids is not None else []
            info = {"data_sha256": data_sha256(train, None), "data_sha256_of": "float64 train tables bytes"}
        if len(train) < 2:
            raise ValueError(f"need at least 2 train tables, got {len(train)}")
        overlap = set(self.train_map_ids) & set(self.test_map_ids)
        if overlap:
            raise ValueError(f"{len(overlap)} maps are in both the train and the test split, e.g. {sorted(overlap)[0]}")
        info["n_train"] = len(train)
        info["n_test"] = 0 if test is None else len(test)
        info["train_ids_sha256"] = ids_sha256(self.train_map_ids) if self.train_map_ids else None
        info["test_ids_sha256"] = ids_sha256(self.test_map_ids) if self.test_map_ids else None
        return train, test, info
