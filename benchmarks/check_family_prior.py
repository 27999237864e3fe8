"""A task-family layout prior's planner against the yardstick and the exact-posterior marginals, on test layouts.

Three rows, each epsilon-greedy (the yardstick's epsilon 0.05, gamma 0.99) on a plan with the family's rules,
run by the lockstep engine on the family's held-out ``test`` layouts (an unsplit family: all of its layouts):

- ``yardstick``: :class:`~gan_transfer.engine.components.ModelBasedPlanner` (unknown cells free);
- ``prior``: :class:`~gan_transfer.engine.belief_planner.BeliefPlanner` on the prior's belief;
- ``exact``: the same planner on the true conditional marginals of the family's sampler
  (:func:`gan_transfer.families.sampling.posterior_marginals`: exact for MiniGrid's families), so the two
  planner rows differ only in the belief.

Regret: the mean over the evaluation grid (every ``--eval-every`` steps to ``--timesteps``) of the optimum's exact
success minus the greedy policy's, per run; ratios of row means with a paired 95 % interval (normal, over runs).
Not the families benchmark's row (that is the ``families`` preset's); a quick check. At 2,000 steps the planners'
regrets are small (0.02-0.03) and vary much from run to run: 10 layouts x 2 seeds gave intervals of +-0.45 on the
ratios, so the defaults are 50 layouts x 4 seeds (about +-0.07).

    python benchmarks/check_family_prior.py --family LavaCrossingS9N3 --prior gan_transfer/prior/pretrained/family_...
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from gan_transfer.engine import KnowledgeTracking, ModelBasedPlanner, run_lockstep
from gan_transfer.engine.belief_planner import BeliefPlanner
from gan_transfer.families import exact
from gan_transfer.families.loader import resolve_family
from gan_transfer.families.sampling import posterior_marginals
from gan_transfer.prior.family_prior import load_family_prior


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--family", required=True, help="a registered family name or FILE.py:NAME")
    p.add_argument("--prior", required=True, help="the prior's checkpoint")
    p.add_argument("--size", type=int, default=None, help="layout side (default: the family's first)")
    p.add_argument("--n-layouts", type=int, default=50, help="test layouts (default: %(default)s)")
    p.add_argument("--seeds", type=int, default=4, help="seeds per layout (default: %(default)s)")
    p.add_argument("--timesteps", type=int, default=2000, help="budget (default: %(default)s)")
    p.add_argument("--eval-every", type=int, default=20, help="evaluation interval (default: %(default)s)")
    p.add_argument("--no-exact", action="store_true", help="skip the exact-marginals row")
    args = p.parse_args()
    family = resolve_family(args.family)
    size = family.sizes[0] if args.size is None else family.check_size(args.size)
    prior = load_family_prior(args.prior, family)
    prior.check_family(family, size)
    layouts = (family.layout_set(size, "test", args.n_layouts) if family.is_split(size)
               else family.all_layouts(size))
    n = len(layouts)
    run_layouts, seeds = np.tile(np.arange(n), args.seeds), np.repeat(np.arange(args.seeds), n)
    optimum = exact.optimal_value(family.exact_model(layouts), "success")[run_layouts]
    classes = tuple(family.knowledge_codes[:-1])
    rows = {"yardstick": lambda: ModelBasedPlanner(gamma=0.99),
            "prior": lambda: BeliefPlanner(prior.belief, prior.classes, gamma=0.99)}
    if not args.no_exact:
        rng = np.random.default_rng(0)  # an estimate's draws where the marginals are not exact (the example's)
        rows["exact"] = lambda: BeliefPlanner(lambda c: posterior_marginals(family, size, c, rng)[0], classes,
                                              gamma=0.99)
    regret, seconds = {}, {}
    for name, make in rows.items():
        t0 = time.perf_counter()
        res = run_lockstep(layouts, run_layouts, seeds, args.timesteps, args.eval_every, gamma=0.99, epsilon=0.05,
                           td=False, family=family, components=[KnowledgeTracking(), make()])
        seconds[name] = round(time.perf_counter() - t0, 1)
        regret[name] = (optimum[:, None] - res.success).mean(axis=1)

    def ratio(a: str, b: str) -> list[float]:
        x, y = regret[a], regret[b]
        r = x.mean() / y.mean()
        # delta method on the paired means
        d = (x - r * y) / y.mean()
        half = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
        return [round(float(r), 3), round(float(r - half), 3), round(float(r + half), 3)]

    out = {"family": family.name, "size": size, "layouts": n, "seeds": args.seeds, "timesteps": args.timesteps,
           "mean_regret": {k: round(float(v.mean()), 4) for k, v in regret.items()}, "seconds": seconds,
           "prior/yardstick": ratio("prior", "yardstick")}
    if "exact" in regret:
        out["prior/exact"] = ratio("prior", "exact")
        out["exact/yardstick"] = ratio("exact", "yardstick")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
