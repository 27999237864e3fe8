"""A Gaussian-mixture prior over flattened Q-tables: the non-adversarial baseline for every GAN claim.

In the spirit of Tirinzoni et al. (NeurIPS 2018), the distribution of solved Q-tables is modelled by
a mixture of ``K`` full-covariance Gaussians over the ``n_states * 4`` entries of a table, fitted by
EM (scikit-learn's ``GaussianMixture``) on a dataset's train split. The mixture plugs in where the
agents and the benchmark use a :class:`~gan_transfer.prior.PolicyGAN`:

- ``sample(n, seed)``: tables drawn from the mixture (global search, hybrid);
- ``log_density(q)``: the exact log-density;
- ``score(q)`` in ``[0, 1]``: ``sigmoid((log p(q) - c) / T)``, a squashed log-density calibrated on
  the train tables (``c`` their 5th percentile of log-density, ``T`` its standard deviation), so the
  median train table scores about 0.84, the role ``D(Q)`` plays for the GAN. Callers that treat the
  score as "how learnt does this table look" (callbacks, the ``(1 - score)^2`` loss) work unchanged;
  the raw log-density, unbounded and in nats that grow with the table size, would not;
- ``grad(q, loss)``: ``dL/dQ`` in Q scale for ``L = (1 - score)^2`` (``"squared"``, the GAN's loss in
  the author's code), ``1 - score`` (``"linear"``) or ``-log p(q)`` (``"nll"``, the plain gradient of
  the negative log-density: unbounded, of order ``(q - mu) / variance``).

Everything after fitting is numpy (float64): loading, sampling and scoring need no scikit-learn. The
parameters travel as tensors (weights, means, the upper-triangular Cholesky factors ``U_k`` of the
precision matrices, ``P_k = U_k U_k^T``, scikit-learn's convention) plus JSON metadata, in a
safetensors checkpoint or inside an SB3 zip; nothing is pickled.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gan_transfer.prior.base import TablePrior, _jsonable
from gan_transfer.prior.checkpoint import (
    TensorLayout,
    check_format,
    check_layout,
    checkpoint_format,
    checkpoint_paths,
    decode_ids,
    encode_ids,
    find_checkpoint,
    load_checkpoint,
    tensor_specs,
)
from gan_transfer.prior.defaults import MIXTURE_REG_COVAR
from gan_transfer.prior.device import resolve_device
from gan_transfer.prior.limits import (
    MAX_MIXTURE_PARAMS,
    check_params,
    constant_field,
    float_field,
    int_field,
    optional_bool,
    optional_dict,
    size_field,
    text_fields,
)
from gan_transfer.prior.networks import N_ACTIONS
from gan_transfer.prior.policy_gan import check_disjoint
from gan_transfer.version import __version__

FORMAT = "gan_transfer.mixture_prior"
FORMAT_VERSION = 1
MIXTURE_LOSSES = ("squared", "linear", "nll")
#: Variance added to every covariance's diagonal, in Q scale (a standard deviation of about 0.03).
#: Entries that never change across the train tables (terminal states' rows stay 0) would otherwise
#: get variances near 0 and a gradient of order ``1 / variance`` there.
DEFAULT_REG_COVAR = MIXTURE_REG_COVAR
#: Quantile of the train tables' log-density that scores 0.5.
CALIBRATION_QUANTILE = 0.05
_LOG_2PI = float(np.log(2.0 * np.pi))
_CHUNK = 4096

__all__ = ["FORMAT", "MIXTURE_LOSSES", "MixturePrior", "check_disjoint", "is_mixture_checkpoint", "load_mixture_prior"]


def _check_loss(loss: str) -> str:
    if loss not in MIXTURE_LOSSES:
        raise ValueError(f"unknown mixture prior loss {loss!r}; expected one of {MIXTURE_LOSSES}")
    return loss


def _sigmoid(z: np.ndarray) -> np.ndarray:
    out = np.empty_like(z)
    pos = z >= 0
    out[pos] = 1.0 / (1.0 + np.exp(-z[pos]))
    ez = np.exp(z[~pos])
    out[~pos] = ez / (1.0 + ez)
    return out


class MixturePrior(TablePrior):
    """A Gaussian mixture over ``[n_states, 4]`` Q-tables of one map size.

    :param size: side of the maps (the tables have ``size * size`` states).
    :param n_components: number of Gaussians ``K``.
    :param reg_covar: variance added to each covariance's diagonal when fitting (Q scale).
    :param device: torch device of :meth:`grad_torch` (the numpy methods always run on the CPU).
    """

    _stem_prefix = "mixture"
    _label = "mixture prior"

    conditional = False

    def __init__(
        self,
        size: int = 4,
        n_components: int = 8,
        reg_covar: float = DEFAULT_REG_COVAR,
        device: str | torch.device = "cpu",
    ) -> None:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
            raise ValueError(f"size is {size!r}; expected an integer >= 2")
        if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)) or n_components < 1:
            raise ValueError(f"n_components is {n_components!r}; expected an integer >= 1")
        if not (np.isfinite(reg_covar) and reg_covar > 0):
            raise ValueError(f"reg_covar is {reg_covar!r}; expected a positive number")
        self.size = int(size)
        self.n_states = self.size * self.size
        self.dim = self.n_states * N_ACTIONS
        self.n_components = int(n_components)
        self.reg_covar = float(reg_covar)
        self.device = resolve_device(device)
        self.weights = np.full(self.n_components, 1.0 / self.n_components)
        self.means = np.zeros((self.n_components, self.dim))
        self.precisions_cholesky = np.broadcast_to(np.eye(self.dim), (self.n_components, self.dim, self.dim)).copy()
        self.calibration = {"offset": 0.0, "temperature": 1.0}
        self.mean_table = np.zeros((self.n_states, N_ACTIONS))
        self.train_map_ids: list[str] = []
        self.test_map_ids: list[str] = []
        self.dataset_info: dict[str, Any] = {}
        self.training_info: dict[str, Any] = {}
        self.untrained = True
        self._refresh()

    # ----------------------------------------------------------------------------------- set-up
    def _refresh(self) -> None:
        """Constants derived from the parameters (log-normalisers, torch copies)."""
        log_det = np.log(np.diagonal(self.precisions_cholesky, axis1=1, axis2=2)).sum(axis=1)
        with np.errstate(divide="ignore"):
            self._log_norm = np.log(self.weights) + log_det - 0.5 * self.dim * _LOG_2PI
        self._mu_u = np.matmul(self.means[:, None, :], self.precisions_cholesky)[:, 0, :]
        self._u_t = np.ascontiguousarray(np.swapaxes(self.precisions_cholesky, 1, 2))
        self._torch: dict[str, torch.Tensor] | None = None

    @property
    def q_scale(self) -> dict[str, Any]:
        """The mixture works on raw Q values: no scaling."""
        return {"low": None, "high": None, "mapping": "identity: the mixture models raw Q values"}

    def to(self, device: str | torch.device) -> MixturePrior:
        """Move :meth:`grad_torch`'s tensors to ``device``; returns ``self``."""
        self.device = resolve_device(device)
        self._torch = None
        return self



    # -------------------------------------------------------------------------------- training
    def fit(
        self,
        data: Any,
        seed: int = 0,
        max_iter: int = 200,
        n_init: int = 1,
        test_tables: np.ndarray | None = None,
        train_map_ids: Sequence[str] | None = None,
        test_map_ids: Sequence[str] | None = None,
        command: str | None = None,
    ) -> MixturePrior:
        """Fit the mixture by EM (scikit-learn's ``GaussianMixture``, full covariances, k-means start).

        :param data: a ``Dataset`` (its train split is fitted; its test split is scored for the record)
            or an array ``[n, n_states, 4]`` of train tables.
        :param seed: seed of the k-means initialisation.
        :param max_iter: EM iterations at most.
        :param n_init: EM runs from different starts; the best by likelihood is kept.
        :param test_tables: held-out tables scored for the record when ``data`` is an array.
        :param train_map_ids: ids of the train tables' maps when ``data`` is an array.
        :param test_map_ids: ids of the held-out maps when ``data`` is an array.
        :param command: the command line that ran this, recorded in the checkpoint.
        :return: ``self``.
        """
        if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter is {max_iter!r}; expected an integer >= 1")
        if isinstance(n_init, bool) or not isinstance(n_init, (int, np.integer)) or n_init < 1:
            raise ValueError(f"n_init is {n_init!r}; expected an integer >= 1")
        train, test, info = self._resolve_data(data, test_tables, train_map_ids, test_map_ids)
        if len(train) < self.n_components:
            raise ValueError(f"{len(train)} train tables cannot fit {self.n_components} components")
        try:
            from sklearn.mixture import GaussianMixture
        except ImportError:  # pragma: no cover - scikit-learn is the 'mixture' extra
            msg = "fitting a mixture prior needs scikit-learn: pip install 'gan-transfer[mixture]'"
            raise ImportError(msg) from None

        t0 = time.perf_counter()
        gmm = GaussianMixture(
            n_components=self.n_components, covariance_type="full", reg_covar=self.reg_covar, max_iter=int(max_iter),
            n_init=int(n_init), init_params="kmeans", random_state=int(seed),
        )  # fmt: skip
        flat = train.reshape(len(train), -1)
        gmm.fit(flat)
        self.weights = np.asarray(gmm.weights_, dtype=np.float64).copy()
        self.means = np.asarray(gmm.means_, dtype=np.float64).copy()
        self.precisions_cholesky = np.asarray(gmm.precisions_cholesky_, dtype=np.float64).copy()
        self._refresh()
        self.mean_table = train.mean(axis=0)
        self.dataset_info = info
        self.untrained = False
        log_p = self.log_density(train)
        offset = float(np.quantile(log_p, CALIBRATION_QUANTILE))
        temperature = float(max(np.std(log_p), 1e-6))
        self.calibration = {"offset": offset, "temperature": temperature,
                            "rule": f"score = sigmoid((log p - offset) / temperature); offset = the train tables' "
                                    f"{CALIBRATION_QUANTILE:g} quantile of log p, temperature = its std"}
        final: dict[str, float | None] = {
            "train_log_density": float(log_p.mean()),
            "train_score": float(self.score(train).mean()),
            "test_log_density": None,
            "test_score": None,
        }
        if test is not None and len(test):
            final["test_log_density"] = float(self.log_density(test).mean())
            final["test_score"] = float(self.score(test).mean())
        self.training_info = {
            "algorithm": "EM (sklearn.mixture.GaussianMixture), full covariances, k-means initialisation",
            "n_components": self.n_components,
            "reg_covar": self.reg_covar,
            "seed": int(seed),
            "max_iter": int(max_iter),
            "n_init": int(n_init),
            "converged": bool(gmm.converged_),
            "n_iter": int(gmm.n_iter_),
            "bic": float(gmm.bic(flat)),
            "seconds": round(time.perf_counter() - t0, 2),
            "final": final,
            "command": command,
        }
        return self

    # ------------------------------------------------------------------------------ inference
    def _component_terms(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-component log joint ``log w_k + log N(x | mu_k, P_k^-1)`` ``[n, K]`` and ``y_k = (x - mu_k) U_k``
        ``[K, n, d]`` (so ``P_k (x - mu_k) = y_k U_k^T``)."""
        y = np.matmul(flat[None], self.precisions_cholesky) - self._mu_u[:, None, :]
        return self._log_norm[None] - 0.5 * np.square(y).sum(axis=-1).T, y

    def _log_density_flat(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        joint, y = self._component_terms(flat)
        top = joint.max(axis=1, keepdims=True)
        log_p = top[:, 0] + np.log(np.exp(joint - top).sum(axis=1))
        resp = np.exp(joint - log_p[:, None])
        return log_p, resp, y

    def log_density(self, q: np.ndarray) -> np.ndarray:
        """``log p(Q)`` under the mixture (nats; the tables' entries as one vector).

        :param q: ``[n_states, 4]`` or ``[..., n_states, 4]`` in Q scale.
        :return: float64 of shape ``q.shape[:-2]``.
        """
        q = self._check_tables(q)
        flat = q.reshape(-1, self.dim)
        out = np.empty(len(flat))
        for lo in range(0, len(flat), _CHUNK):
            out[lo : lo + _CHUNK] = self._log_density_flat(flat[lo : lo + _CHUNK])[0]
        return out.reshape(q.shape[:-2])

    def _squash(self, log_p: np.ndarray) -> np.ndarray:
        return _sigmoid((log_p - self.calibration["offset"]) / self.calibration["temperature"])

    def score(self, q: np.ndarray) -> np.ndarray | float:
        """The calibrated score ``sigmoid((log p(Q) - c) / T)`` in ``[0, 1]`` (see the module docstring).

        :param q: ``[n_states, 4]`` or ``[..., n_states, 4]`` in Q scale.
        :return: float64 of shape ``q.shape[:-2]`` (a float for one table).
        """
        out = self._squash(np.atleast_1d(self.log_density(q)))
        return float(out[0]) if np.ndim(q) == 2 else out.reshape(np.shape(q)[:-2])

    def grad(self, q: np.ndarray, loss: str = "squared") -> np.ndarray:
        """``dL/dQ`` in Q scale: a descent direction of the loss (``Q -= beta * grad`` lowers it).

        :param q: ``[n_states, 4]`` or ``[..., n_states, 4]`` in Q scale.
        :param loss: ``"squared"`` (``(1 - score)^2``), ``"linear"`` (``1 - score``) or ``"nll"`` (``-log p``).
        :return: float64 array of ``q``'s shape.
        """
        _check_loss(loss)
        q = self._check_tables(q)
        flat = q.reshape(-1, self.dim)
        out = np.empty_like(flat)
        for lo in range(0, len(flat), _CHUNK):
            part = flat[lo : lo + _CHUNK]
            log_p, resp, y = self._log_density_flat(part)
            # d(-log p)/dx = sum_k r_k P_k (x - mu_k) = sum_k r_k y_k U_k^T
            g = np.matmul(resp.T[:, :, None] * y, self._u_t).sum(axis=0)
            if loss != "nll":
                s = self._squash(log_p)
                ds_dlogp = s * (1.0 - s) / self.calibration["temperature"]
                factor = 2.0 * (1.0 - s) * ds_dlogp if loss == "squared" else ds_dlogp
                g *= factor[:, None]  # dL/dx = -dL/ds * ds/dlogp * dlogp/dx, and g = -dlogp/dx
            out[lo : lo + len(part)] = g
        return out.reshape(q.shape)

    def _torch_params(self) -> dict[str, torch.Tensor]:
        if self._torch is None:
            dev = self.device
            self._torch = {
                "U": torch.as_tensor(self.precisions_cholesky, dtype=torch.float64, device=dev),
                "muU": torch.as_tensor(self._mu_u, dtype=torch.float64, device=dev),
                "log_norm": torch.as_tensor(self._log_norm, dtype=torch.float64, device=dev),
            }  # fmt: skip
        return self._torch

    def grad_torch(self, q: torch.Tensor, loss: str = "squared") -> torch.Tensor:
        """:meth:`grad` for a tensor of tables on the prior's device (float64 arithmetic; the GPU path).

        :param q: ``[..., n_states, 4]`` tensor in Q scale.
        :param loss: as for :meth:`grad`.
        :return: float64 tensor of ``q``'s shape.
        """
        _check_loss(loss)
        p = self._torch_params()
        flat = q.to(device=self.device, dtype=torch.float64).reshape(-1, self.dim)
        y = torch.einsum("nd,kde->nke", flat, p["U"]) - p["muU"][None]
        joint = p["log_norm"][None] - 0.5 * (y * y).sum(dim=-1)
        log_p = torch.logsumexp(joint, dim=1)
        resp = torch.exp(joint - log_p[:, None])
        g = torch.einsum("nk,nke,kde->nd", resp, y, p["U"])
        if loss != "nll":
            temp = self.calibration["temperature"]
            s = torch.sigmoid((log_p - self.calibration["offset"]) / temp)
            ds = s * (1.0 - s) / temp
            g = g * (2.0 * (1.0 - s) * ds if loss == "squared" else ds)[:, None]
        return g.reshape(q.shape)

    def numpy_discriminator(self) -> MixturePrior:
        """The single-table scorer the agents call every step: the mixture itself (already numpy)."""
        return self

    def sample(self, n: int, seed: int = 0) -> np.ndarray:
        """Draw ``n`` tables: a component by its weight, then ``mu_k + U_k^-T z`` with ``z`` standard normal.

        :param n: number of tables.
        :param seed: seed of the numpy generator.
        :return: ``[n, n_states, 4]`` float64 in Q scale.
        """
        from scipy.linalg import solve_triangular

        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n is {n!r}; expected an integer >= 1")
        rng = np.random.default_rng(int(seed))
        comp = rng.choice(self.n_components, size=int(n), p=self.weights / self.weights.sum())
        z = rng.standard_normal((int(n), self.dim))
        out = np.empty((int(n), self.dim))
        for k in np.unique(comp):
            rows = np.flatnonzero(comp == k)
            # Cov = P^-1 = U^-T U^-1, so U^-T z has it; U^T is lower triangular
            out[rows] = self.means[k] + solve_triangular(self.precisions_cholesky[k].T, z[rows].T, lower=True).T
        return out.reshape(int(n), self.n_states, N_ACTIONS)

    # ---------------------------------------------------------------------------- persistence
    def metadata(self) -> dict[str, Any]:
        """Everything but the tensors, as a JSON-able dict (what the checkpoint's JSON holds)."""
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "package_version": __version__,
            "size": self.size,
            "n_states": self.n_states,
            "n_actions": N_ACTIONS,
            "architecture": {"n_components": self.n_components, "covariance_type": "full",
                             "reg_covar": self.reg_covar,
                             "precision_cholesky": "upper triangular U_k with P_k = U_k U_k^T (scikit-learn's)"},
            "calibration": _jsonable(self.calibration),
            "q_scale": self.q_scale,
            "untrained": self.untrained,
            "dataset": _jsonable(self.dataset_info),
            "training": _jsonable(self.training_info),
        }  # fmt: skip

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """All tensors (mixture parameters, mean table, map ids), float64 on the CPU."""
        return {
            "weights": torch.from_numpy(np.ascontiguousarray(self.weights, dtype=np.float64)),
            "means": torch.from_numpy(np.ascontiguousarray(self.means, dtype=np.float64)),
            "precisions_cholesky": torch.from_numpy(np.ascontiguousarray(self.precisions_cholesky, dtype=np.float64)),
            "mean_table": torch.from_numpy(np.ascontiguousarray(self.mean_table, dtype=np.float64)),
            "train_map_ids": encode_ids(self.train_map_ids),
            "test_map_ids": encode_ids(self.test_map_ids),
        }

    @staticmethod
    def _fields(metadata: Any, source: str) -> dict[str, Any]:
        """The constructor's arguments and the calibration from checkpoint metadata, every field checked and
        the parameter count capped (:data:`~gan_transfer.prior.limits.MAX_MIXTURE_PARAMS`), before any
        array is allocated."""
        check_format(metadata, FORMAT, FORMAT_VERSION, "mixture prior", source)
        size, n_states = size_field(metadata, source)
        constant_field(metadata, "architecture.covariance_type", source, "full")
        constant_field(metadata, "q_scale.low", source, None)
        constant_field(metadata, "q_scale.high", source, None)
        text_fields(metadata, source, "package_version", "q_scale.mapping", "architecture.precision_cholesky")
        k = int_field(metadata, "architecture.n_components", source, 1, MAX_MIXTURE_PARAMS)
        dim = n_states * N_ACTIONS
        check_params(k * (1 + dim + dim * dim), "architecture.n_components", source, MAX_MIXTURE_PARAMS, "mixture")
        return {
            "size": size,
            "n_components": k,
            "reg_covar": float_field(metadata, "architecture.reg_covar", source, 0.0, low_open=True),
            "offset": float_field(metadata, "calibration.offset", source),
            "temperature": float_field(metadata, "calibration.temperature", source, 0.0, low_open=True),
        }

    @staticmethod
    def _layout(fields: dict[str, Any]) -> TensorLayout:
        """The tensors a mixture of these (checked) fields saves: the names and shapes of :meth:`to_tensors`."""
        n_states = fields["size"] ** 2
        k, dim = fields["n_components"], n_states * N_ACTIONS
        specs = {
            "weights": ("F64", (k,)),
            "means": ("F64", (k, dim)),
            "precisions_cholesky": ("F64", (k, dim, dim)),
            "mean_table": ("F64", (n_states, N_ACTIONS)),
        }
        return TensorLayout(specs, ("train_map_ids", "test_map_ids"), n_states)

    @classmethod
    def from_tensors(
        cls,
        tensors: dict[str, torch.Tensor],
        metadata: dict[str, Any],
        device: str | torch.device = "cpu",
        source: str = "prior metadata",
    ) -> MixturePrior:
        """Rebuild a prior from :meth:`to_tensors` and :meth:`metadata`, checking every field, name, shape and
        value before any array is allocated.

        :param source: where the metadata came from (a file name), named in every error.
        :raises ValueError: naming the first field, tensor or value that does not fit.
        """
        fields = cls._fields(metadata, source)
        check_layout(cls._layout(fields), tensor_specs(tensors), source)
        for name, t in tensors.items():
            if t.is_floating_point() and not torch.all(torch.isfinite(t)):
                raise ValueError(f"{source}: tensor {name!r} contains NaN or infinite values")
        weights = tensors["weights"].numpy().copy()
        if np.any(weights <= 0) or abs(weights.sum() - 1.0) > 1e-6:
            raise ValueError(f"{source}: mixture weights must be positive and sum to 1, got sum {weights.sum():.6g}")
        chol = tensors["precisions_cholesky"].numpy().copy()
        if np.any(np.diagonal(chol, axis1=1, axis2=2) <= 0) or np.any(np.tril(chol, -1) != 0):
            raise ValueError(f"{source}: precisions_cholesky must be upper triangular with a positive diagonal")
        dataset_info = optional_dict(metadata, "dataset", source)
        training_info = optional_dict(metadata, "training", source)
        untrained = optional_bool(metadata, "untrained", source)
        calibration = optional_dict(metadata, "calibration", source)
        calibration.update(offset=fields.pop("offset"), temperature=fields.pop("temperature"))
        prior = cls(**fields, device=device)
        prior.weights, prior.means, prior.precisions_cholesky = weights, tensors["means"].numpy().copy(), chol
        prior.calibration = calibration
        prior.mean_table = tensors["mean_table"].numpy().copy()
        for key in ("train_map_ids", "test_map_ids"):
            setattr(prior, key, decode_ids(tensors[key], f"{source}: tensor {key!r}")
                    if key in tensors and tensors[key].numel() else [])
        prior.dataset_info = dataset_info
        prior._check_recorded_ids()
        prior.training_info = training_info
        prior.untrained = untrained
        prior._refresh()
        return prior

    def __repr__(self) -> str:
        state = "untrained" if self.untrained else f"fitted on {self.dataset_info.get('n_train')} tables"
        return f"MixturePrior(size={self.size}, n_components={self.n_components}, {state})"


def is_mixture_checkpoint(path: str | os.PathLike) -> bool:
    """Whether the checkpoint named by ``path`` (stem or either file) is a mixture prior's.

    Only its JSON is read, bounded in size and nesting (:func:`~gan_transfer.prior.checkpoint.checkpoint_format`);
    a missing or unreadable JSON is not a mixture checkpoint.
    """
    if not checkpoint_paths(path)[1].is_file():
        return False
    try:
        return checkpoint_format(path) == FORMAT
    except ValueError:
        return False


def load_mixture_prior(
    path: str | os.PathLike, expected_n_states: int | None = None, device: str | torch.device = "cpu"
) -> MixturePrior:
    """Load a mixture prior from its safetensors + JSON pair, checked before anything is allocated.

    :param path: a checkpoint stem, either of its files, or a folder holding exactly one mixture checkpoint.
    :param expected_n_states: refuse a prior for another number of states (e.g. the env's).
    :param device: torch device of :meth:`MixturePrior.grad_torch`.
    :return: the prior; nothing is unpickled.
    """
    stem = Path(path)
    if stem.is_dir():
        stem = find_checkpoint(stem, is_mixture_checkpoint, what="mixture prior")
    tensors, metadata = load_checkpoint(stem, MixturePrior.tensor_layout)
    prior = MixturePrior.from_tensors(tensors, metadata, device=device, source=str(checkpoint_paths(stem)[1]))
    if expected_n_states is not None:
        prior.check_fits(expected_n_states)
    return prior
