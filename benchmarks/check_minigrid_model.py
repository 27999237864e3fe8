"""Check every MiniGrid family's exact model against MiniGrid's env on 1,000 seeds (or every distinct layout).

For each registered family, the layouts of seeds ``0 .. seeds - 1`` (deduplicated: a layout drawn twice is
checked once), or every distinct layout where the family has fewer (LavaGap S5/S6/S7: 3, 8, 15; the S9N1
crossings: 42). On every layout, episodes step MiniGrid's env through the wrapper and the model side by side
(:mod:`gan_transfer.families.crosscheck`: the same observations, rewards, terminated and truncated flags at
every step): one ``towards_goal`` and one ``random`` episode per layout, one ``wander`` episode (truncated) on
every tenth. Any disagreement stops the script with the step that differs.

    python benchmarks/check_minigrid_model.py [--seeds 1000] [--families LavaGapS5 ...]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from gan_transfer.families.crosscheck import ENDINGS, check_family
from gan_transfer.families.minigrid import MINIGRID_IDS
from gan_transfer.families.registry import get_family


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1000, help="seeds per family (default 1000)")
    parser.add_argument("--families", nargs="+", default=list(MINIGRID_IDS), choices=list(MINIGRID_IDS))
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error(f"--seeds is {args.seeds}; expected at least 1")
    print(f"{'family':<22}{'seeds':>7}{'layouts':>9}{'episodes':>10}" + "".join(f"{e:>12}" for e in ENDINGS)
          + f"{'seconds':>9}")
    for name in args.families:
        family = get_family(name)
        size = family.sizes[0]
        t0 = time.perf_counter()
        if family.n_layouts(size) is not None and family.n_layouts(size) < args.seeds:
            layouts, seeds = family.all_layouts(size), "all"
        else:
            layouts = list(dict.fromkeys(family.generate(size, seed) for seed in range(args.seeds)))
            seeds = str(args.seeds)
        endings: Counter = check_family(family, layouts, seed=0, policies=("towards_goal", "random"))
        endings += check_family(family, layouts[::10], seed=1, policies=("wander",))
        print(f"{name:<22}{seeds:>7}{len(layouts):>9}{sum(endings.values()):>10}"
              + "".join(f"{endings[e]:>12}" for e in ENDINGS) + f"{time.perf_counter() - t0:>9.1f}", flush=True)
    print("every step of every episode: the model's observation, reward, terminated and truncated equal the env's")


if __name__ == "__main__":
    main()
