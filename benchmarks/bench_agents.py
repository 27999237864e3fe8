"""Speed of the SB3 agents against a tight loop over the same SB3 machinery.

Baseline, written out below (:func:`tight_loop`): the same ``DummyVecEnv([Monitor(env)])`` that
``learn`` wraps the env in, a scalar Python TD update on a table of Python lists, an epsilon-greedy
choice per step with Python's ``random`` (the same linear epsilon schedule), the action passed as
a numpy array (the VecEnv API), and a no-op callback's ``update_locals(locals())`` and ``on_step()``
each step (what ``learn(callback=None)`` calls). No numpy call per step but the env's own. Here the
callback got the loop's own locals at ``on_training_start``, so ``update_locals`` refreshes that dict
in place; ``learn`` does the same (``q_learning._share_locals``) instead of copying every local into
``learn``'s dict, as SB3's algorithms do.

Then ``QLearning.learn`` (defaults, ``log_interval=None``) and ``GANQLearning.learn`` with the pair
update on every step (warm-up 0, the shipped prior's discriminator). Runs are interleaved (tight,
QLearning, GAN) ``--repeats`` times in one process; the script prints each run, the medians, the
ratio of the medians, the median of the per-repeat ratios, and the machine's load average before
and after. Steps/s are over the process's CPU time (``time.process_time``), so time the process
spends waiting for a core on a shared machine is not counted; the figures are still only comparable
within one run: quote ratios. Targets: ``QLearning.learn`` >= 0.9 of the tight loop; ``GANQLearning``
pair >= 3,000 steps/s.

    OMP_NUM_THREADS=1 python benchmarks/bench_agents.py [--timesteps 20000] [--repeats 11]

``--eval-cost`` measures instead what the agents' exact evaluation in a TensorBoard run costs (the exact
greedy success, its fraction of the optimum and the policy image every ``eval_freq`` timesteps, default
``"auto"``): on 8x8 and 16x16 maps, ``QLearning.learn`` with ``tensorboard_log`` and its default
``eval_freq`` against the same run with ``eval_freq=0``, interleaved ``--repeats`` times, each run
``--evals`` intervals long. It prints the CPU seconds the evaluations took (timed one by one) as a share
of the run's, and the ratio of the medians of the two runs; target: at most 5 %.

    OMP_NUM_THREADS=1 python benchmarks/bench_agents.py --eval-cost [--repeats 5] [--evals 10]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import ConvertCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning
from gan_transfer.presets import TUNED_Q
from gan_transfer.prior import PolicyGAN, load_prior

ENV_KWARGS = dict(map_seed=3, reward="sparse")


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", **ENV_KWARGS)


def tight_loop(total: int, seed: int) -> float:
    """The baseline (QLearning's defaults, in plain Python); returns steps/s."""
    venv = DummyVecEnv([lambda: Monitor(make_env())])
    venv.seed(seed)
    n_states, n_actions = int(venv.observation_space.n), int(venv.action_space.n)
    q = [[0.0] * n_actions for _ in range(n_states)]
    rng = random.Random(seed)
    schedule = LinearSchedule(TUNED_Q["exploration_initial_eps"], TUNED_Q["exploration_final_eps"],
                              TUNED_Q["exploration_fraction"])
    lr, gamma = TUNED_Q["learning_rate"], TUNED_Q["gamma"]
    owner = SimpleNamespace(num_timesteps=0, get_env=lambda: venv, logger=configure(None, [""]))
    callback = ConvertCallback(None)  # what learn(callback=None) runs
    callback.init_callback(owner)  # type: ignore[arg-type]
    start = time.process_time()
    callback.on_training_start(locals(), globals())
    obs = venv.reset()
    while owner.num_timesteps < total:
        eps = schedule(1.0 - owner.num_timesteps / total)
        s = int(obs[0])
        row = q[s]
        a = rng.randrange(n_actions) if rng.random() < eps else row.index(max(row))
        new_obs, rewards, dones, infos = venv.step(np.array([a]))
        owner.num_timesteps += 1
        if dones[0]:
            nxt, boot = int(infos[0]["terminal_observation"]), float(infos[0].get("TimeLimit.truncated", False))
        else:
            nxt, boot = int(new_obs[0]), 1.0
        row[a] += lr * (float(rewards[0]) + gamma * max(q[nxt]) * boot - row[a])
        obs = new_obs
        callback.update_locals(locals())
        if not callback.on_step():
            break
    return total / (time.process_time() - start)


def timed_learn(model: QLearning, total: int) -> float:
    start = time.process_time()
    model.learn(total, log_interval=None)
    return total / (time.process_time() - start)


def thesis_sized_prior() -> tuple[PolicyGAN, str]:
    try:
        return load_prior("default"), "shipped default"
    except FileNotFoundError:
        # speed does not depend on the weights: the thesis architecture with random ones
        prior = PolicyGAN(size=4)
        prior.untrained = True
        return prior, "thesis architecture, random weights (default prior not shipped)"


def eval_cost_run(size: int, total: int, seed: int, eval_freq: int | str, log_dir: str) -> tuple[float, list[float]]:
    """One TensorBoard run of ``QLearning``: CPU seconds of ``learn`` and of each evaluation (the first one
    includes the map's exact optimum, computed once)."""
    env = gym.make("RandomisedFrozenLake-v0", size=size, map_seed=90_001, reward="sparse")
    model = QLearning(env, seed=seed, tensorboard_log=log_dir, eval_freq=eval_freq)
    spent: list[float] = []
    evaluate = model._evaluate_exactly

    def timed() -> int:
        start = time.process_time()
        try:
            return evaluate()
        finally:
            spent.append(time.process_time() - start)

    model._evaluate_exactly = timed  # type: ignore[method-assign]
    start = time.process_time()
    model.learn(total, log_interval=None)
    return time.process_time() - start, spent


def eval_cost(repeats: int, evals: int, seed: int) -> None:
    """The ``--eval-cost`` measurement (see the module's docstring)."""
    import tempfile

    from gan_transfer.callbacks import auto_eval_freq

    for size in (8, 16):
        every = auto_eval_freq(size * size)
        total = every * evals
        share, on, off, first, later = [], [], [], [], []
        with tempfile.TemporaryDirectory() as log_dir:
            for rep in range(repeats):
                seconds, spent = eval_cost_run(size, total, seed + rep, "auto", log_dir)
                on.append(seconds)
                share.append(sum(spent) / seconds)
                first.append(spent[0])
                later.append(statistics.median(spent[1:]))
                off.append(eval_cost_run(size, total, seed + rep, 0, log_dir)[0])
                print(f"{size}x{size} run {rep}: {len(spent)} evaluations, {sum(spent):.3f} s of {seconds:.2f} s "
                      f"({100 * share[-1]:.2f} %; the first {1e3 * first[-1]:.1f} ms, then {1e3 * later[-1]:.2f} ms "
                      f"each); eval_freq=0: {off[-1]:.2f} s")
        with_eval, without = statistics.median(on), statistics.median(off)
        print(f"{size}x{size}: eval_freq auto = {every:,}, {total:,} steps; evaluations' share of learn: median "
              f"{100 * statistics.median(share):.2f} % (target <= 5 %); an evaluation "
              f"{1e3 * statistics.median(later):.2f} ms (the first, with the map's optimum, "
              f"{1e3 * statistics.median(first):.1f} ms); median learn "
              f"{with_eval:.2f} s with, {without:.2f} s without (ratio {with_eval / without:.3f})")
    print(load())


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-cost", action="store_true",
                        help="measure the exact evaluation's share of a TensorBoard run instead (8x8, 16x16)")
    parser.add_argument("--evals", type=int, default=10, help="--eval-cost: evaluation intervals per run")
    args = parser.parse_args()
    if args.eval_cost:
        eval_cost(args.repeats, args.evals, args.seed)
        return
    prior, prior_label = thesis_sized_prior()
    print(f"prior: {prior_label}; discriminator hidden {prior.discriminator_hidden}; "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; {load()}")
    runs: dict[str, list[float]] = {"tight": [], "qlearning": [], "gan_pair": []}
    for rep in range(args.repeats):
        runs["tight"].append(tight_loop(args.timesteps, args.seed + rep))
        runs["qlearning"].append(timed_learn(QLearning(make_env(), seed=args.seed + rep), args.timesteps))
        gan = GANQLearning(make_env(), prior=prior, prior_update="pair", prior_warmup_episodes=0, seed=args.seed + rep)
        runs["gan_pair"].append(timed_learn(gan, args.timesteps // 3))
        print(f"run {rep}: " + ", ".join(f"{k} {v[-1]:,.0f} steps/s" for k, v in runs.items()))
    median = {k: statistics.median(v) for k, v in runs.items()}
    for name in runs:
        ratio = median[name] / median["tight"]
        print(f"{name:10s} median {median[name]:9,.0f} steps/s   ratio to the tight loop {ratio:.3f}")
    paired = statistics.median(q / t for q, t in zip(runs["qlearning"], runs["tight"]))
    print(f"QLearning.learn / tight loop: {median['qlearning'] / median['tight']:.3f} (ratio of the medians of "
          f"{args.repeats}), {paired:.3f} (median of the per-repeat ratios); target >= 0.9")
    print(f"GANQLearning pair: {median['gan_pair']:,.0f} steps/s (target >= 3,000); {load()}")


if __name__ == "__main__":
    main()
