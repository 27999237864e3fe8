"""SplitMix64, the package's counter-based random stream, defined once (numpy only).

SplitMix64 (Steele, Lea & Flood 2014) adds a fixed odd constant to a 64-bit state and passes the
result through a bijective mixer. It passes BigCrush, needs one word of state and costs a few
instructions, which matters in loops of ~1e9 steps. Both engines use it: the dataset engine
(``gan_transfer.dataset.engine``, compiled by numba) advances one state per run, and the lockstep
engine hashes ``key + (j + 1) * GOLDEN`` to get draw ``j`` of a run directly.

uint64 arithmetic here wraps modulo 2**64, as the algorithm intends. numba and numpy arrays wrap
silently; numpy *scalars* warn on overflow, so call :func:`splitmix64_mix` on scalars only under
``np.errstate(over="ignore")`` (or compiled).
"""

from __future__ import annotations

import numpy as np

#: The state increment, ``2**64`` divided by the golden ratio (odd, so the counter has period 2**64).
GOLDEN = np.uint64(0x9E3779B97F4A7C15)
#: The mixer's two multipliers (Stafford's "Mix13" variant, as in Java's ``SplittableRandom``).
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)


def splitmix64_mix(z):
    """SplitMix64's output function: 64 well-mixed bits from a 64-bit state (a bijection).

    :param z: a uint64 scalar or array.
    :return: uint64 of the same shape.
    """
    z = (z ^ (z >> np.uint64(30))) * MIX1
    z = (z ^ (z >> np.uint64(27))) * MIX2
    return z ^ (z >> np.uint64(31))
