"""``python -m gan_transfer.families.check``: put a task family through the contract, end to end.

For a family (``--family``: a registered name or ``FILE.py:NAME``) and a size: its named sets (train,
validation and test, each held out by content and symmetry from the ones before; or every layout of an unsplit
family), the checked exact model of every layout, the exact optimum (return and success within the step limit),
the model against the family's env over whole episodes (:mod:`gan_transfer.families.crosscheck`), and what the
knowledge rule learns from random episodes. It writes ``summary.json`` (and the sets' layout ids) to
``runs/families/<family>_<size>_<N>/`` (or ``--out``) and prints the summary.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.families import exact
from gan_transfer.families.base import ALL, TaskFamily, layout_id
from gan_transfer.families.crosscheck import check_family
from gan_transfer.families.loader import FAMILY_HELP, resolve_family
from gan_transfer.outputs import check_output_dir, write_text_atomic

#: layouts per set whose env is stepped against the model (every policy once)
CROSSCHECKED = 5
#: random episodes of the knowledge check
KNOWLEDGE_EPISODES = 20


def family_sets(family: TaskFamily, size: int, n: int) -> dict[str, list[tuple[str, ...]]]:
    """Train, validation and test sets of ``n`` layouts, each excluding the ones before; or the one set ``"all"``."""
    if not family.is_split(size):
        return {ALL: family.layout_set(size, ALL, 0)}
    sets: dict[str, list[tuple[str, ...]]] = {}
    for name in ("train", "validation", "test"):
        sets[name] = family.layout_set(size, name, n, exclude=[m for s in sets.values() for m in s])
    return sets


def knowledge_check(family: TaskFamily, layout: tuple[str, ...], seed: int) -> float:
    """Known share of cells after random episodes on one layout's env, learnt through the family's rule."""
    tracker = family.knowledge(len(layout))
    env = family.make_env(layout)
    rng = np.random.default_rng(seed)
    try:
        for _ in range(KNOWLEDGE_EPISODES):
            state, _ = env.reset()
            done = False
            while not done:
                nxt, reward, terminated, truncated, _ = env.step(int(rng.integers(family.n_actions)))
                tracker.observe(state, nxt, reward, terminated)
                state, done = nxt, terminated or truncated
    finally:
        env.close()
    return float(np.mean(tracker.codes != len(family.knowledge_codes) - 1))


def run_check(family: TaskFamily, size: int, n: int, seed: int = 0) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Everything :mod:`gan_transfer.families.check` measures (JSON-ready), and the sets' layout ids."""
    size = family.check_size(size)
    t0 = time.perf_counter()
    sets = family_sets(family, size, n)
    summary: dict[str, Any] = {"family": family.describe(), "size": size, "split": family.is_split(size),
                               "n_states": family.n_states(size), "n_actions": family.n_actions,
                               "max_steps": family.max_steps(size), "sets": {}}
    endings: Counter = Counter()
    for name, layouts in sets.items():
        model = family.exact_model(layouts)
        summary["sets"][name] = {
            "layouts": len(layouts),
            "optimal_return": float(exact.optimal_value(model).mean()),
            "optimal_success": float(exact.optimal_value(model, "success").mean()),
        }
        endings += check_family(family, layouts[:CROSSCHECKED], seed=seed)
    summary["crosscheck_endings"] = dict(endings)
    first = next(iter(sets.values()))[0]
    summary["known_share_after_random_episodes"] = knowledge_check(family, first, seed)
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    return summary, {name: [layout_id(m) for m in layouts] for name, layouts in sets.items()}


def _next_folder(root: Path, stem: str) -> Path:
    k = 1
    while (root / f"{stem}_{k}").exists():
        k += 1
    return root / f"{stem}_{k}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m gan_transfer.families.check", description=__doc__.splitlines()[0])
    parser.add_argument("--family", required=True, help=FAMILY_HELP)
    parser.add_argument("--size", type=int, default=None, help="layout side (default: the family's first size)")
    parser.add_argument("--n", type=int, default=20, help="layouts per set (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes' actions (default 0)")
    parser.add_argument("--out", default=None, help="output folder (default runs/families/<family>_<size>_<N>)")
    args = parser.parse_args(argv)
    if args.n < 1:
        parser.error(f"--n is {args.n}; expected at least 1")
    try:
        family = resolve_family(args.family)
        size = family.check_size(family.sizes[0] if args.size is None else args.size)
    except ValueError as err:
        parser.error(str(err))
    out = check_output_dir(args.out or _next_folder(Path("runs") / "families", f"{family.name}_{size}"))
    summary, ids = run_check(family, size, args.n, args.seed)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text_atomic(out / "layouts.json", json.dumps(ids, indent=1) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "family"}, indent=2))
    print(f"wrote {out / 'summary.json'} and {out / 'layouts.json'}")


if __name__ == "__main__":
    main()
