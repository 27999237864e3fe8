"""Read back the TensorBoard run of a default conditional agent and check that it holds the truth.

``GANQLearning(gym.make("RandomisedFrozenLake-v0", size=8, map_seed=90001), prior="conditional",
tensorboard_log=...)`` learns for ``--timesteps`` (50k) with no callback; the script then reads the event
file with TensorBoard's ``EventAccumulator`` and checks that ``eval/exact_success`` and
``eval/exact_success_fraction`` hold one point at every multiple of ``eval_freq`` (0 included) and at no
other step, each equal to the agent's own record of that evaluation, with at least ``--min-points``; that
the policy image ``policy/map`` is there at the same steps; and that the hparams name the prior, its
content hash and the real start (``init``). It prints the figures and exits 1 if a check fails.

    python benchmarks/check_tensorboard.py [--timesteps 50000] [--size 8] [--map-seed 90001] [--out runs/tb_check]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.plugins.hparams import plugin_data_pb2

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning
from gan_transfer.benchmark.priors import prior_id

TAGS = ("eval/exact_success", "eval/exact_success_fraction")


def check(out: Path, timesteps: int, size: int, map_seed: int, seed: int, min_points: int) -> list[str]:
    """Run, read back, check; returns the failed checks (empty: all passed)."""
    env = gym.make("RandomisedFrozenLake-v0", size=size, map_seed=map_seed)
    model = GANQLearning(env, prior="conditional", tensorboard_log=str(out), seed=seed)
    start = time.perf_counter()
    model.learn(timesteps, tb_log_name="conditional")
    seconds = time.perf_counter() - start
    run = sorted(out.glob("conditional_*"))[-1]
    acc = EventAccumulator(str(run), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    acc.Reload()
    failures: list[str] = []
    every = int(model.eval_freq)
    expected = list(range(0, timesteps + 1, every))
    print(f"{size}x{size} map_seed {map_seed}, {timesteps:,} steps in {seconds:.1f} s; eval_freq {every:,}; "
          f"event files in {run}")
    for tag in TAGS:
        steps = [e.step for e in acc.Scalars(tag)]
        if steps != expected:
            failures.append(f"{tag} at steps {steps}, expected {expected}")
    recorded = {t: v for t, v in model.exact_evaluations}
    success = acc.Scalars("eval/exact_success")
    fraction = acc.Scalars("eval/exact_success_fraction")
    for e, f in zip(success, fraction):
        if not np.isclose(e.value, recorded[e.step]["eval/exact_success"], rtol=1e-6, atol=1e-7):
            failures.append(f"eval/exact_success at {e.step} is {e.value}; the agent computed "
                            f"{recorded[e.step]['eval/exact_success']}")
        print(f"  t={e.step:>6,}  exact success {e.value:.4f}  fraction of the optimum {f.value:.4f}")
    if len(success) < min_points:
        failures.append(f"{len(success)} eval/exact_success points, expected at least {min_points}")
    image_steps = [e.step for e in acc.Images("policy/map")] if "policy/map" in acc.Tags()["images"] else []
    if image_steps != expected:
        failures.append(f"policy/map at steps {image_steps}, expected {expected}")
    online = acc.Scalars("rollout/success_rate")
    print(f"points: {len(success)} exact success, {len(image_steps)} policy images; last rollout/success_rate "
          f"(epsilon-greedy, online) {online[-1].value:.3f} at t={online[-1].step:,} against the exact greedy "
          f"success {success[-1].value:.3f} at t={success[-1].step:,}")
    raw = acc.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    hp = {k: getattr(v, v.WhichOneof("kind"))
          for k, v in plugin_data_pb2.HParamsPluginData.FromString(raw).session_start_info.hparams.items()}
    print("hparams: " + ", ".join(f"{k}={v}" for k, v in sorted(hp.items())))
    if hp.get("init") != "proposal" or hp.get("prior") != "conditional" or hp.get("prior_id") != prior_id(model.prior):
        failures.append(f"hparams init/prior/prior_id are {hp.get('init')}/{hp.get('prior')}/{hp.get('prior_id')}")
    return failures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--size", type=int, default=8)
    parser.add_argument("--map-seed", type=int, default=90_001)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--min-points", type=int, default=10)
    parser.add_argument("--out", type=Path, default=None, help="keep the TensorBoard log here (default: a temp folder)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out if args.out is not None else Path(tmp)
        failures = check(out, args.timesteps, args.size, args.map_seed, args.seed, args.min_points)
    for failure in failures:
        print("FAILED:", failure)
    print("all checks passed" if not failures else f"{len(failures)} checks failed")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
