"""The lockstep engine's random streams: one SplitMix64 counter stream (:mod:`gan_transfer.rng`) per run.

Each run's stream is keyed by ``(seed, map id)``.

Draw ``j`` of a stream is a pure function of the run's key and ``j``, so a run's numbers do not depend
on which other runs share its batch. The generator's noise of a conditional prior's re-query is seeded
by :func:`noise_seed`, a pure function of its arguments too.
"""

from __future__ import annotations

import hashlib

import numpy as np

from gan_transfer.rng import GOLDEN, splitmix64_mix

#: draws per run per step: the explore coin, the random action, the slip outcome
DRAWS_PER_STEP = 3


def run_key(seed: int, map_id: str) -> int:
    """The 64-bit key of one run's random stream, a stable hash of ``(seed, map id)``.

    :param seed: the run's seed.
    :param map_id: the run's map id.
    :return: an unsigned 64-bit integer.
    """
    digest = hashlib.blake2b(f"lockstep:{int(seed)}:{map_id}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def noise_seed(*parts: object) -> int:
    """A torch-compatible seed (``[0, 2**63)``) that is a stable hash of ``parts``.

    :param parts: what the seed depends on (e.g. a salt, a run's seed, a timestep).
    :return: the seed.
    """
    digest = hashlib.blake2b(":".join(map(str, parts)).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def stream_uniforms(keys: np.ndarray, counter: int, n: int) -> np.ndarray:
    """Draws ``counter .. counter+n-1`` of every run's stream as uniforms in [0, 1).

    :param keys: ``[R]`` uint64 stream keys (:func:`run_key`).
    :param counter: index of the first draw.
    :param n: draws per run.
    :return: ``[R, n]`` float64.
    """
    idx = (np.arange(counter, counter + n, dtype=np.uint64) + np.uint64(1)) * GOLDEN
    with np.errstate(over="ignore"):
        z = splitmix64_mix(keys[:, None] + idx[None, :])
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))
