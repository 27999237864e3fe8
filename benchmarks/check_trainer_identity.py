"""Train each neural prior briefly from fixed seeds and hash every tensor and the loss log.

The three neural priors (:class:`~gan_transfer.prior.policy_gan.PolicyGAN`,
:class:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN` and
:class:`~gan_transfer.prior.grid_conditional.GridConditionalGAN`) share one training loop
(:mod:`gan_transfer.prior.trainer`). This script pins what that loop computes: each prior is trained
for a few epochs or steps on small data (the any-size prior on its own training-set builder with few
maps), one torch thread, and the sha256 of every tensor of the trained prior and of its loss log is
compared with the reference hashes in ``tests/data/trainer_hashes.json`` (recorded on the code before
the loop was shared). Any change to the random draws' order or to the arithmetic shows up as a
differing hash.

``python benchmarks/check_trainer_identity.py`` compares (exit status 1 on a difference);
``--write`` records the hashes instead (only when the training code is meant to change its numbers).

Hashes hold on one machine only: torch's CPU kernels (``ATEN_CPU_CAPABILITY``, MKL's code path) change the last
bits of float32 sums. The test suite therefore compares the values themselves, within :data:`RTOL`/:data:`ATOL`,
with ``tests/data/trainer_reference.npz`` (every tensor and the loss log; ``--write-values`` records it), and
the loss log's lengths exactly; the hashes are for refactors checked bit for bit on one machine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "trainer_hashes.json"
VALUES = REFERENCE.with_name("trainer_reference.npz")
#: float32 training over a few hundred steps: the kernels' rounding grows to ~3e-6 relative (tensors), ~1e-6 (losses)
RTOL, ATOL = 1e-4, 1e-5


@dataclass
class SmallDataset:
    """The fields of ``gan_transfer.dataset.Dataset`` that the priors' ``fit`` reads."""

    maps: list
    q_tables: np.ndarray
    train_idx: np.ndarray
    test_idx: np.ndarray
    map_ids: list = field(default_factory=list)
    config: dict = field(default_factory=dict)
    path: Any = None


def small_dataset(n_maps: int = 120) -> SmallDataset:
    """Every 25th valid 4x4 map's discounted Q* (gamma 0.95), split 100 train / rest test."""
    from gan_transfer.envs.maps import all_valid_maps, map_id
    from gan_transfer.envs.model import optimal_q_tables

    maps = list(all_valid_maps(4)[::25][:n_maps])
    q = optimal_q_tables(maps, gamma=0.95)
    idx = np.arange(len(maps))
    return SmallDataset(maps=maps, q_tables=q, train_idx=idx[:100], test_idx=idx[100:],
                        map_ids=[map_id(m) for m in maps], config={"solver": "value-iteration", "split_seed": 0})


def tensor_hashes(prior: Any) -> dict[str, str]:
    """sha256 of every tensor of ``prior.to_tensors()`` (its raw bytes, with dtype and shape)."""
    out = {}
    for name, t in sorted(prior.to_tensors().items()):
        a = t.detach().cpu().contiguous().numpy()
        h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
        out[name] = h.hexdigest()
    return out


def history_hash(history: dict[str, list[float]]) -> str:
    """sha256 of the loss log: each key, then its values as float64 bytes, in the log's order."""
    h = hashlib.sha256()
    for key, values in history.items():
        h.update(key.encode() + b"\0")
        h.update(np.asarray(values, dtype=np.float64).tobytes())
    return h.hexdigest()


def _record(prior: Any) -> dict[str, Any]:
    return {"tensors": tensor_hashes(prior), "history": history_hash(prior.history),
            "history_lengths": {k: len(v) for k, v in prior.history.items()}}


def _values(prior: Any) -> dict[str, np.ndarray]:
    out = {f"tensor:{k}": t.detach().cpu().numpy().copy() for k, t in sorted(prior.to_tensors().items())}
    out.update({f"history:{k}": np.asarray(v, dtype=np.float64) for k, v in prior.history.items()})
    return out


def train_policy_gan(data: SmallDataset) -> Any:
    """A small Policy GAN, 20 epochs (with held-out tables for ``d_test``)."""
    from gan_transfer.prior.policy_gan import PolicyGAN

    train, test = data.q_tables[data.train_idx], data.q_tables[data.test_idx]
    prior = PolicyGAN(size=4, generator_hidden=(32, 32), discriminator_hidden=(32, 16), z_dim=8)
    return prior.fit(train, epochs=20, batch_size=16, seed=3, test_tables=test)


def train_conditional(data: SmallDataset) -> Any:
    """A small conditional Policy GAN, 15 epochs (validation split, simulated and random masks)."""
    from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN

    prior = ConditionalPolicyGAN(generator_hidden=(32, 32), discriminator_hidden=(32, 16), z_dim=8, l1_weight=100.0)
    return prior.fit(data, epochs=15, batch_size=16, seed=5, masks_per_map=4, max_explore_timesteps=300)


def train_grid() -> Any:
    """A small any-size prior on the real training-set builder (4x4 maps of the shipped split, 5x5 and 6x6)."""
    from gan_transfer.prior.grid_conditional import GridConditionalGAN
    from gan_transfer.prior.grid_data import build_training_set

    data = build_training_set(sizes=(5, 6), n_maps=16, masks_per_map=2, seed=7, check_maps=4)
    prior = GridConditionalGAN(belief_hidden=(8, 8), discriminator_hidden=(8,), l1_weight=1000.0)
    return prior.fit(data, steps=40, batch_size=6, seed=7, grad_sweeps=4)


PRIORS = ("policy_gan", "conditional", "grid")


def compute(names: tuple[str, ...] = PRIORS, values: bool = False) -> dict[str, Any]:
    """Train the named priors (one torch thread, global seed 0 before each) and return their hashes.

    :param names: some of :data:`PRIORS`.
    :param values: return each prior's tensors and loss log as arrays (``{name: {key: array}}``) instead.
    """
    unknown = sorted(set(names) - set(PRIORS))
    if unknown:
        raise ValueError(f"unknown priors {unknown}; expected some of {PRIORS}")
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    trainers = {"policy_gan": lambda: train_policy_gan(small_dataset()),
                "conditional": lambda: train_conditional(small_dataset()), "grid": train_grid}
    out = {}
    try:
        for name in names:
            torch.manual_seed(0)
            prior = trainers[name]()
            out[name] = _values(prior) if values else _record(prior)
    finally:
        torch.set_num_threads(previous)
    return out


def differences(found: dict[str, Any], reference: dict[str, Any]) -> list[str]:
    """Every prior and entry (tensor, loss log) whose hash differs from the reference, as lines."""
    lines = []
    for name in sorted(set(found) | set(reference)):
        a, b = found.get(name), reference.get(name)
        if a is None or b is None:
            lines.append(f"{name}: {'missing from this run' if a is None else 'not in the reference'}")
            continue
        for part in ("history", "history_lengths"):
            if a[part] != b[part]:
                lines.append(f"{name}: {part} differs")
        for key in sorted(set(a["tensors"]) | set(b["tensors"])):
            if a["tensors"].get(key) != b["tensors"].get(key):
                lines.append(f"{name}: tensor {key} differs")
    return lines


def value_differences(found: dict[str, dict[str, np.ndarray]], reference: dict[str, dict[str, np.ndarray]],
                      rtol: float = RTOL, atol: float = ATOL) -> list[str]:
    """Every prior and entry whose values differ from the reference beyond the tolerance (shapes exactly)."""
    lines = []
    for name in sorted(set(found) | set(reference)):
        a, b = found.get(name, {}), reference.get(name, {})
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                lines.append(f"{name}: {key} {'missing from this run' if key not in a else 'not in the reference'}")
            elif a[key].shape != b[key].shape:
                lines.append(f"{name}: {key} has shape {a[key].shape}, the reference {b[key].shape}")
            elif not np.allclose(a[key], b[key], rtol=rtol, atol=atol):
                worst = float(np.max(np.abs(a[key].astype(np.float64) - b[key])))
                lines.append(f"{name}: {key} differs beyond rtol {rtol}, atol {atol} (largest {worst:.3g})")
    return lines


def load_values(path: Path = VALUES) -> dict[str, dict[str, np.ndarray]]:
    """The recorded values, per prior (read without pickles)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    with np.load(path, allow_pickle=False) as data:
        for key in data.files:
            name, entry = key.split("/", 1)
            out.setdefault(name, {})[entry] = data[key]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help=f"record the hashes in {REFERENCE} instead of comparing")
    p.add_argument("--write-values", action="store_true", help=f"record the values in {VALUES} (the suite's)")
    args = p.parse_args(argv)
    if args.write_values:
        found = compute(values=True)
        np.savez_compressed(VALUES, **{f"{n}/{k}": v for n, entries in found.items() for k, v in entries.items()})
        print(f"wrote {VALUES}")
        return 0
    found = compute()
    if args.write:
        REFERENCE.parent.mkdir(parents=True, exist_ok=True)
        REFERENCE.write_text(json.dumps(found, indent=1, sort_keys=True) + "\n")
        print(f"wrote {REFERENCE}")
        return 0
    reference = json.loads(REFERENCE.read_text())
    lines = differences(found, reference)
    for line in lines:
        print(line)
    n = sum(len(r["tensors"]) + 1 for r in found.values())
    print(f"{'DIFFERENT' if lines else 'identical'}: {n} hashes over {len(found)} priors")
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
