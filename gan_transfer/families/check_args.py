"""The options of the contract check, ``gan-transfer check-family`` (:mod:`gan_transfer.families.check`).

Apart from that module so that the console script's parser imports neither numba nor gymnasium (``--help`` stays
quick).
"""

from __future__ import annotations

import argparse

from gan_transfer.argtypes import bounded_int
from gan_transfer.families.loader import FAMILY_HELP

#: the most layouts per set (each set's exact model is built at once)
MAX_N = 10_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``gan-transfer check-family`` and ``python -m gan_transfer.families.check``."""
    parser.add_argument("--family", required=True, metavar="NAME|FILE.py:NAME", help=FAMILY_HELP)
    parser.add_argument("--size", type=bounded_int(2, 1_000, "size"), default=None,
                        help="layout side (default: the family's first size)")
    parser.add_argument("--n", type=bounded_int(1, MAX_N, "count"), default=20,
                        help="layouts per set (an unsplit family: all of its layouts)")
    parser.add_argument("--seed", type=bounded_int(0, 2**31 - 1, "seed"), default=0,
                        help="seed of the episodes (actions, the envs' own streams): the same seed writes the same "
                             "summary.json")
    parser.add_argument("--out", default=None, help="output folder (default: runs/families/<family>_<size>_<N>, the "
                                                    "first N not taken)")
