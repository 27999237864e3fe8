"""``gan-transfer demo``: the quick benchmark with what the README recommends beside it, and one TensorBoard run.

One benchmark run (:func:`~gan_transfer.benchmark.runner.run_benchmark`, preset ``quick``, into ``<out>``) of
the thesis's methods and controls plus the any-size experience-conditioned prior (``cond_any``: what
``GANQLearning(env, prior="conditional")`` does) and the model-based yardstick, on the same held-out maps.
:func:`demo_text` prints two tables from it: the thesis's methods, then :data:`RECOMMENDED` (``vanilla_tuned``,
the thesis's method ``disc_pair``, ``cond_any`` and the yardstick). Then one
``GANQLearning(env, prior="conditional", tensorboard_log=...)`` run on a held-out map (its exact success and
policy image in TensorBoard) and where everything went.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gan_transfer.benchmark.specs import PRESETS

#: the thesis's methods and their controls (the quick preset's rows): the first table
THESIS_ROWS = PRESETS["quick"].methods
#: what a user would run, beside the thesis's method and the yardstick: the second table
RECOMMENDED = ("vanilla_tuned", "disc_pair", "cond_any", "model_based")
#: every row the demo runs (one benchmark, so both tables are on the same maps and seeds)
DEMO_METHODS = tuple(dict.fromkeys((*THESIS_ROWS, *RECOMMENDED)))
#: the TensorBoard run's name (``<out>/tensorboard/<name>_1``)
TB_LOG_NAME = "demo_conditional"


@dataclass
class DemoResult:
    """What :func:`run_demo` returns.

    :param benchmark: the benchmark's result (report, CSVs, plots, tables).
    :param tensorboard: the folder of the TensorBoard run's event file.
    :param map_id: the held-out map of the TensorBoard run.
    :param tb_timesteps: its budget.
    :param seconds: wall-clock seconds of the whole demo.
    """

    benchmark: Any
    tensorboard: Path
    map_id: str
    tb_timesteps: int
    seconds: float


def tensorboard_example(rows: Sequence[str], log_dir: str | os.PathLike, timesteps: int = 20_000, seed: int = 0,
                        prior: Any = "conditional") -> Path:
    """Train ``GANQLearning(env, prior=prior, tensorboard_log=log_dir)`` on one map: the README's configuration.

    Its TensorBoard log holds SB3's ``rollout/*`` (the epsilon-greedy online figures), the agent's exact greedy
    success at every evaluation (``eval/exact_success``) and its policy drawn on the map.

    :param rows: the map.
    :param log_dir: TensorBoard folder.
    :param timesteps: training budget.
    :param seed: the agent's seed.
    :param prior: the prior (``"conditional"``: the shipped any-size one, the README's recommendation).
    :return: the folder of the run's event file.
    """
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)
    from gan_transfer.agents import GANQLearning

    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
    agent = GANQLearning(env, prior=prior, tensorboard_log=str(log_dir), seed=int(seed))
    agent.learn(int(timesteps), tb_log_name=TB_LOG_NAME)
    return Path(agent.logger.get_dir() or log_dir)


def run_demo(out: str | os.PathLike = "runs/demo", tb_timesteps: int = 20_000, progress: bool = True,
             publish: bool = False, workers: int | None = None) -> DemoResult:
    """Run the demo: the quick benchmark with :data:`DEMO_METHODS` into ``out``, then the TensorBoard run.

    :param out: results folder (its ``tensorboard/`` holds the TensorBoard run); a rerun resumes.
    :param tb_timesteps: the TensorBoard run's budget.
    :param progress: progress bars.
    :param publish: allow ``out`` inside the published results (:mod:`gan_transfer.publishing`).
    :param workers: the benchmark's pool (``None``: this process; ``gan-transfer demo``: one per core).
    :return: a :class:`DemoResult`.
    :raises ValueError: a bad budget or output folder, before any work.
    """
    import gan_transfer.benchmark as benchmark
    from gan_transfer.benchmark.priors import held_out_maps, load_slot
    from gan_transfer.envs.maps import map_id
    from gan_transfer.outputs import check_output_dir
    from gan_transfer.prior.grid_conditional import fit_size
    from gan_transfer.publishing import check_publish

    if isinstance(tb_timesteps, bool) or not isinstance(tb_timesteps, int) or tb_timesteps < 1:
        raise ValueError(f"--tb-timesteps is {tb_timesteps!r}; expected an integer >= 1")
    check_publish(out, publish, "--out")
    for folder, what in ((Path(out), "--out"), (Path(out) / "tensorboard", "the demo's tensorboard folder")):
        check_output_dir(folder, what)
    t0 = time.perf_counter()
    result = benchmark.run_benchmark("quick", out=out, prior="default", methods=DEMO_METHODS, progress=progress,
                                     publish=publish, workers=workers)
    rows = held_out_maps(fit_size(load_slot("conditional", "any_size", "conditional"), 16), 1)[0]  # a 4x4 test map
    tb = tensorboard_example(rows, Path(out) / "tensorboard", timesteps=tb_timesteps)
    return DemoResult(result, tb, map_id(rows), tb_timesteps, time.perf_counter() - t0)


def demo_text(result: DemoResult) -> str:
    """What ``gan-transfer demo`` prints: the two tables, then where the report, plots and TensorBoard log went."""
    from gan_transfer.benchmark.report import text_table

    bench = result.benchmark
    ran = [n for n in bench.tables if not n.startswith("_")]
    out = ["The thesis's methods and their controls:", text_table(bench.tables, [n for n in THESIS_ROWS if n in ran]),
           "", "What the README recommends (cond_any = GANQLearning(env, prior=\"conditional\")) beside the thesis's "
           "method and the model-based yardstick:",
           text_table(bench.tables, [n for n in RECOMMENDED if n in ran]), "",
           f"report   {bench.report}",
           f"curves   {bench.csv} (raw), {bench.summary} (metrics with 95 % intervals), {bench.out}/runs/ (per run)",
           f"plots    {', '.join(str(p) for p in bench.plots)}",
           f"tensorboard  {result.tensorboard} (GANQLearning(env, prior=\"conditional\"), {result.tb_timesteps:,} "
           f"timesteps on held-out map {result.map_id}: eval/exact_success and the policy image): "
           f"tensorboard --logdir {Path(bench.out) / 'tensorboard'}"]
    done = f"{len(bench.computed)} method x seed results computed"
    if bench.reused:
        done += f", reused {len(bench.reused)} finished results"
    out.append(f"time     {result.seconds:.0f} s ({done})")
    return "\n".join(out)
