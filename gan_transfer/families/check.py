"""``gan-transfer check-family`` (or ``python -m gan_transfer.families.check``): a task family through the contract.

For a family (``--family``: a registered name or ``FILE.py:NAME``) and a size: its named sets (train,
validation and test, each held out by content and symmetry from the ones before; or every layout of an unsplit
family), the checked exact model of every layout, the exact optimum (return and success within the step limit),
the model against the family's env over whole episodes (:mod:`gan_transfer.families.crosscheck`), and what the
knowledge rule learns from random episodes. It writes ``summary.json`` (and the sets' layout ids) to
``runs/families/<family>_<size>_<N>/`` (or ``--out``), prints the summary and ends with one line, ``PASS`` (exit
0) or ``FAIL`` and what broke (exit 1: the contract's error, or the family's own exception, as one line, no
traceback). An argument the family refuses (a size it lacks) is a usage error (exit 2).

The summary is a function of the family, the size, ``--n`` and ``--seed``: the same seed writes the same
``summary.json`` (the episodes' actions, FrozenLake's slips and the knowledge check's episodes all come from it;
the time taken is printed, not written).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.families import exact
from gan_transfer.families.base import ALL, TaskFamily, layout_id
from gan_transfer.families.check_args import add_arguments
from gan_transfer.families.crosscheck import check_family
from gan_transfer.families.loader import resolve_family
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
        for k in range(KNOWLEDGE_EPISODES):
            # the first reset seeds the env's own stream (FrozenLake's slips): the check is a function of the seed
            state, _ = env.reset(seed=int(seed) if k == 0 else None)
            done = False
            while not done:
                nxt, reward, terminated, truncated, _ = env.step(int(rng.integers(family.n_actions)))
                tracker.observe(state, nxt, reward, terminated)
                state, done = nxt, terminated or truncated
    finally:
        env.close()
    return float(np.mean(tracker.codes != len(family.knowledge_codes) - 1))


def seeded_envs(family: TaskFamily, layouts: Sequence[tuple[str, ...]], seed: int) -> list[Any]:
    """The layouts' envs, each reset once with its own seed from ``seed`` (a stochastic env's stream, FrozenLake's
    slips, then follows the seed through the unseeded resets of the episodes after)."""
    envs = []
    for i, layout in enumerate(layouts):
        env = family.make_env(layout)
        env.reset(seed=int(seed) * 1_000 + i)
        envs.append(env)
    return envs


def run_check(family: TaskFamily, size: int, n: int, seed: int = 0) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Everything :mod:`gan_transfer.families.check` measures (JSON-ready), and the sets' layout ids.

    :param family: the family.
    :param size: the layouts' side.
    :param n: layouts per set (an unsplit family: all of its layouts).
    :param seed: seed of the episodes (actions, the envs' own streams): the same seed, the same summary.
    :return: ``(summary, {set: layout ids})``; the time taken is ``summary["seconds"]``, the one figure that is
        not a function of the arguments.
    """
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
        checked = layouts[:CROSSCHECKED]
        endings += check_family(family, checked, seed=seed, envs=seeded_envs(family, checked, seed))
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


def run(args: argparse.Namespace) -> int:
    """Check the family the parsed ``args`` name; print the summary and the ``PASS``/``FAIL`` line.

    :return: 0 (pass) or 1 (the contract failed: the line says how).
    :raises ValueError: a bad argument (the family cannot be read, a size it lacks, an unwritable ``--out``),
        before any check.
    """
    family = resolve_family(args.family) if isinstance(args.family, str) else args.family
    size = family.check_size(family.sizes[0] if args.size is None else args.size)
    out = check_output_dir(args.out or _next_folder(Path("runs") / "families", f"{family.name}_{size}"), "--out")
    where = f"task family {family.name} at {size}x{size}"
    try:
        summary, ids = run_check(family, size, args.n, args.seed)
    except Exception as err:  # the family's code is the user's: its error is the check's finding, one line
        print(f"FAIL: {where}: {type(err).__name__}: {err}")
        return 1
    seconds = summary.pop("seconds")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    write_text_atomic(out / "layouts.json", json.dumps(ids, indent=1) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "family"}, indent=2))
    print(f"wrote {out / 'summary.json'} and {out / 'layouts.json'}")
    sets = ", ".join(f"{name} {v['layouts']}" for name, v in summary["sets"].items())
    episodes = sum(summary["crosscheck_endings"].values())
    print(f"PASS: {where}: sets {sets}; every layout's model checked; the env agreed with the model on every step of "
          f"{episodes} episodes; seed {args.seed}; {seconds:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m gan_transfer.families.check``: the same as ``gan-transfer check-family``."""
    parser = argparse.ArgumentParser(prog="python -m gan_transfer.families.check", description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ValueError, OSError) as err:
        parser.error(str(err))  # exits 2
        raise  # not reached


if __name__ == "__main__":
    raise SystemExit(main())
