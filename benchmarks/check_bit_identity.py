"""Bit-for-bit digests of the engine's identity cases, for refactors checked on one machine.

The suite's identity test (``tests/test_family_rows_identity.py``) compares floats within a tolerance, so that
it holds on every CPU. A refactor that must not change a single bit is checked here instead, on one machine:
record the digests before the change, compare after it.

``python benchmarks/check_bit_identity.py --record before.json`` (before the change), then
``python benchmarks/check_bit_identity.py --compare before.json`` (after it; exit status 1 on a difference).
``--legacy`` compares with the digests recorded before the tie rule (:mod:`gan_transfer.ties`), in the recipe of
that time: on the machine that recorded them, the cases the rule does not touch still match them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_family_rows_identity import CASES  # noqa: E402

#: the digests of the code before the tie rule, recorded on the machine of the time (an AVX-512 CPU)
LEGACY = {
    'frozen_lake_family': 'db744855bf0b08fc93bfae62a3b836522102f0e1',
    'lake-model_based': '8624dd6faf8ccf0aef24',
    'lake-model_based-engine': '43a3456b2de6f0fd568b',
    'lake-optimistic': 'c7c206bf383d0d62c0f4',
    'lake-posterior_planner': '3d14adffb3b602f0090b',
    'lake-posterior_planner-engine': 'f00ceebc8b52489f265a',
    'lake-psrl': 'edf832e2189c286a688d',
    'lake-psrl-engine': 'e36e588cd41e543c28ec',
    'lake-ucb': '0ed9584e28935443db0f',
    'lake-vanilla': 'fa4902c578779e0d628d',
    'lava-belief_planner': '1b53e158ebf536c447b9',
    'lava-model_based': '25aeaabcfc27147e084a',
    'lava-model_based-engine': 'd7b1db6e2d9d124d1e04',
    'lava-optimistic': '18474365bd40fff40d02',
    'lava-posterior_planner': '7bb51e4b8d8da4d67c56',
    'lava-posterior_planner-engine': 'bc5ca288563b25a42b45',
    'lava-psrl': '76dc53122993a144d2a3',
    'lava-psrl-engine': '13d0431d7187f1277442',
    'lava-ucb': '864a13e886e698af9de0',
    'lava-vanilla': '7967464eb04bdb266314',
    'maps-l2': '91158a86f04af73cafd6',
    'maps-model_based': '433d4d9ca883e829ce00',
    'maps-optimistic': '8b39bfb10e259ccf6bf2',
    'maps-psrl': 'dbf6319a02a841da3898',
    'maps-ucb': 'd0d52a4762a7c8c6fd90',
    'maps-vanilla': '0be47abb3f476556dda3',
    'maps-proposal-conditioned-term': '06a0461f1a73d69e8c00',
    'maps-prior-term-whole': '3f7a03191d5530e587c9',
    'maps-vanilla-8x8-schedule-penalty': 'd0c66d83ef6712819b6e',
}


def digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 of a case's arrays (names, dtypes, shapes and bytes), in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}{(a.dtype.str, a.shape)}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _legacy_part(arrays: list[Any]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def legacy_digest(case: str, arrays: dict[str, np.ndarray]) -> str:
    """The digest in the recipe before the tie rule: the arrays in their order, without the greedy actions."""
    if case == "frozen_lake_family":
        return "".join(_legacy_part([v for k, v in arrays.items() if k.startswith(p) and k != f"{p}greedy"])
                       for p in ("planner_", "td_"))
    return _legacy_part([v for k, v in arrays.items() if k != "greedy"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--record", metavar="FILE", help="write every case's digest to FILE (JSON)")
    group.add_argument("--compare", metavar="FILE", help="compare every case's digest with FILE's")
    group.add_argument("--legacy", action="store_true", help="compare with the digests before the tie rule")
    args = p.parse_args(argv)
    found = {case: CASES[case]() for case in sorted(CASES)}
    if args.record:
        Path(args.record).write_text(json.dumps({c: digest(a) for c, a in found.items()}, indent=1) + "\n")
        print(f"wrote {args.record} ({len(found)} cases)")
        return 0
    if args.legacy:
        now, then = {c: legacy_digest(c, a) for c, a in found.items()}, LEGACY
    else:
        now, then = {c: digest(a) for c, a in found.items()}, json.loads(Path(args.compare).read_text())
    same = [c for c in sorted(now) if then.get(c) == now[c]]
    for case in sorted(set(now) - set(same)):
        print(f"{case}: differs")
    print(f"{len(same)} of {len(now)} cases bit-identical")
    return 0 if len(same) == len(now) else 1


if __name__ == "__main__":
    sys.exit(main())
