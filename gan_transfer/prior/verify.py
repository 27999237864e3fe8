"""The thesis's checks of a trained Policy GAN (chapter 5), recomputed exactly, beside better-posed ones.

The thesis reports mean discriminator scores on test, "half-trained" (5,000 episodes) and random
tables, and how many of 1,000 generated tables "solve" at least one test map, meaning they reach
80 % of that map's Q-learning score. That criterion is degenerate: on a test map whose Q-learning
table has greedy success 0, every table reaches 80 % of 0. Beside it we print the same count against
80 % of each map's exact optimum, with uniform ``[0, 1)`` tables (the range of real Q-values) as the
control, and the mean over test maps of the best of the 1,000 tables. Every value is exact
(``evaluate_greedy``), never sampled.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gan_transfer.envs.model import evaluate_greedy, optimal_value
from gan_transfer.prior.policy_gan import PolicyGAN, check_disjoint

#: The thesis's figures (chapter 5).
THESIS = {
    "d_test": 0.79,
    "d_half_trained": 0.66,
    "d_random": 0.008,
    "solve_q_learning_generated": 826,
    "solve_q_learning_random": 23,
}
#: Share of the reference score a table must reach on a map to "solve" it.
SOLVE_FRACTION = 0.8
#: The half-trained runs use seed ``offset + seed``, a stream no dataset built with a small seed shares.
HALF_TRAINED_SEED_OFFSET = 10_000
#: Tables per ``evaluate_greedy`` cross call: bounds memory to ~``n_maps x chunk`` values.
_EVAL_CHUNK = 250


def stage_printer(stream: Any = None) -> Callable[[str], None]:
    """A progress reporter: ``report("what starts now")`` prints ``verify-prior [  4.2 s] what starts now``
    (seconds since the reporter was made) to ``stream`` (default ``sys.stderr``), flushed at once."""
    t0 = time.perf_counter()

    def report(stage: str) -> None:
        print(f"verify-prior [{time.perf_counter() - t0:6.1f} s] {stage}", file=stream or sys.stderr, flush=True)

    return report


def uniform_tables(n: int, n_states: int, seed: int) -> np.ndarray:
    """``n`` tables uniform in ``[0, 1)``: the range of real Q-values, the random control."""
    return np.random.default_rng(seed).random((n, n_states, 4))


def cross_values(maps: Sequence[str], tables: np.ndarray, reward: str = "sparse",
                 progress: Callable[[str], None] | None = None) -> np.ndarray:
    """Exact greedy value of every table on every map, ``[n_maps, n_tables]``, in chunks of tables.

    :param progress: called after each chunk but the last with how many tables are done (``None``: silent).
    """
    out = np.empty((len(maps), len(tables)))
    for lo in range(0, len(tables), _EVAL_CHUNK):
        out[:, lo : lo + _EVAL_CHUNK] = evaluate_greedy(maps, tables[lo : lo + _EVAL_CHUNK], reward=reward, cross=True)
        if progress is not None and lo + _EVAL_CHUNK < len(tables):
            progress(f"  {lo + _EVAL_CHUNK:,} of {len(tables):,} tables")
    return out


def solve_counts(values: np.ndarray, reference: np.ndarray, fraction: float = SOLVE_FRACTION) -> int:
    """How many tables reach ``fraction`` of ``reference[m]`` on at least one map ``m``.

    :param values: ``[n_maps, n_tables]`` exact values.
    :param reference: ``[n_maps]`` the score to reach a share of.
    """
    reached = values >= fraction * reference[:, None]
    return int(reached.any(axis=0).sum())


@dataclass
class VerifyResult:
    """The figures of :func:`verify_prior` (means over test maps unless named otherwise)."""

    n_test_maps: int
    n_samples: int
    d_train: float
    d_test: float
    d_half_trained: float
    d_random: float
    d_generated: float
    solve_q_learning_generated: int
    solve_q_learning_random: int
    q_learning_zero_maps: int
    solve_q_learning_nonzero_generated: int
    solve_q_learning_nonzero_random: int
    solve_optimum_generated: int
    solve_optimum_random: int
    best_generated: float
    best_random: float
    mean_optimum: float
    mean_q_learning: float
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict of every figure."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def verify_prior(
    prior: PolicyGAN,
    test_maps: Sequence[str],
    test_tables: np.ndarray,
    q_learning_values: np.ndarray | None = None,
    optimum: np.ndarray | None = None,
    train_tables: np.ndarray | None = None,
    half_trained_tables: np.ndarray | None = None,
    n_samples: int = 1000,
    seed: int = 0,
    half_trained_episodes: int = 5000,
    q_learning_config: dict[str, Any] | None = None,
    reward: str = "sparse",
    progress: Callable[[str], None] | None = None,
) -> VerifyResult:
    """Run the thesis's checks and ours.

    :param prior: the trained prior.
    :param test_maps: ids of the held-out maps (must be disjoint from the prior's training maps).
    :param test_tables: ``[n_maps, n_states, 4]`` their Q-learning tables (the dataset's).
    :param q_learning_values: ``[n_maps]`` exact greedy value of those tables (computed if ``None``).
    :param optimum: ``[n_maps]`` exact optimum (computed if ``None``).
    :param train_tables: the prior's train tables, for ``d_train`` (``nan`` if ``None``).
    :param half_trained_tables: tables after ``half_trained_episodes`` episodes; trained here with
        the dataset engine (one restart) if ``None``.
    :param n_samples: generated and random tables each.
    :param seed: seed of the samples, the random tables (``seed + 1``) and the half-trained runs
        (``HALF_TRAINED_SEED_OFFSET + seed``).
    :param half_trained_episodes: the thesis's 5,000.
    :param q_learning_config: keyword arguments of ``train_q_learning`` for the half-trained tables
        (the dataset's learning rate, discount, reward ...).
    :param reward: the reward the values are computed under (``"sparse"``: success probability).
    :param progress: called with the name of each stage as it starts (see :func:`stage_printer`); ``None``: silent.
    :return: a :class:`VerifyResult`.
    """
    say = progress or (lambda stage: None)
    test_maps = [str(m) for m in test_maps]
    test_tables = np.asarray(test_tables, dtype=np.float64)
    if test_tables.shape != (len(test_maps), prior.n_states, 4):
        expected = (len(test_maps), prior.n_states, 4)
        raise ValueError(f"test tables have shape {test_tables.shape}; expected {expected}")
    check_disjoint(prior, test_maps)
    if q_learning_values is None or optimum is None:
        say(f"exact values of the {len(test_maps)} test maps' tables and optima")
    if q_learning_values is None:
        q_learning_values = evaluate_greedy(test_maps, test_tables, reward=reward)
    if optimum is None:
        optimum = optimal_value(test_maps, reward=reward)
    q_learning_values, optimum = np.asarray(q_learning_values), np.asarray(optimum)
    if half_trained_tables is None:
        from gan_transfer.dataset.engine import train_q_learning

        config = dict(q_learning_config or {})
        # an offset seed: seed 0 would replay the first 5,000 episodes of the dataset's own run 0
        config.update(episodes=int(half_trained_episodes), restarts=1, seed=HALF_TRAINED_SEED_OFFSET + int(seed))
        say(f"half-trained tables: Q-learning, {int(half_trained_episodes):,} episodes on each of the "
            f"{len(test_maps)} test maps")
        half_trained_tables = train_q_learning(test_maps, **config).q_tables
    say(f"sampling {n_samples:,} generated and {n_samples:,} uniform random tables")
    generated = prior.sample(n_samples, seed=seed)
    random = uniform_tables(n_samples, prior.n_states, seed=seed + 1)
    say(f"exact success of every generated table on every test map ({n_samples * len(test_maps):,} values)")
    gen_values = cross_values(test_maps, generated, reward, progress)
    say(f"exact success of every random table on every test map ({n_samples * len(test_maps):,} values)")
    rnd_values = cross_values(test_maps, random, reward, progress)
    say("discriminator scores")
    nonzero = q_learning_values > 0
    result = VerifyResult(
        n_test_maps=len(test_maps),
        n_samples=int(n_samples),
        d_train=float(prior.score(train_tables).mean()) if train_tables is not None else float("nan"),
        d_test=float(prior.score(test_tables).mean()),
        d_half_trained=float(prior.score(half_trained_tables).mean()),
        d_random=float(prior.score(random).mean()),
        d_generated=float(prior.score(generated).mean()),
        solve_q_learning_generated=solve_counts(gen_values, q_learning_values),
        solve_q_learning_random=solve_counts(rnd_values, q_learning_values),
        q_learning_zero_maps=int((~nonzero).sum()),
        solve_q_learning_nonzero_generated=solve_counts(gen_values[nonzero], q_learning_values[nonzero]),
        solve_q_learning_nonzero_random=solve_counts(rnd_values[nonzero], q_learning_values[nonzero]),
        solve_optimum_generated=solve_counts(gen_values, optimum),
        solve_optimum_random=solve_counts(rnd_values, optimum),
        best_generated=float(gen_values.max(axis=1).mean()),
        best_random=float(rnd_values.max(axis=1).mean()),
        mean_optimum=float(optimum.mean()),
        mean_q_learning=float(q_learning_values.mean()),
        extra={
            "half_trained_episodes": int(half_trained_episodes),
            "mean_half_trained": float(evaluate_greedy(test_maps, half_trained_tables, reward=reward).mean()),
            "mean_generated": float(gen_values.mean()),
            "mean_random": float(rnd_values.mean()),
        },
    )
    say("done")
    return result


def verify_dataset(prior: PolicyGAN, dataset: Any, n_samples: int = 1000, seed: int = 0,
                   progress: bool | Callable[[str], None] = False) -> VerifyResult:
    """:func:`verify_prior` on a ``Dataset``'s test split, with its stored exact values and Q-learning config.

    :param progress: ``True``: each stage printed to stderr as it starts (:func:`stage_printer`); or a callable.
    """
    ids = [str(i) for i in dataset.map_ids]
    test_idx, train_idx = np.asarray(dataset.test_idx), np.asarray(dataset.train_idx)
    config = dict(getattr(dataset, "config", {}) or {})
    reward = "sparse"
    greedy = getattr(dataset, "greedy_value", {}) or {}
    opt = getattr(dataset, "optimal_value", {}) or {}
    keys = ("learning_rate", "gamma", "epsilon", "max_steps", "reward", "failure_penalty")
    q_config = {k: config[k] for k in keys if config.get(k) is not None}  # value iteration has no such keys
    result = verify_prior(
        prior,
        [ids[i] for i in test_idx],
        dataset.q_tables[test_idx],
        q_learning_values=np.asarray(greedy[reward])[test_idx] if reward in greedy else None,
        optimum=np.asarray(opt[reward])[test_idx] if reward in opt else None,
        train_tables=dataset.q_tables[train_idx],
        n_samples=n_samples,
        seed=seed,
        q_learning_config=q_config,
        reward=reward,
        progress=stage_printer() if progress is True else (progress or None),
    )
    result.extra["tables"] = str(config.get("solver", "q-learning"))
    return result


def format_report(result: VerifyResult) -> str:
    """The figures as a table: the thesis's checks beside ours, then the meaningful versions.

    The note that the thesis's "solve" count is degenerate, and the counts restricted to maps whose
    table scores above 0, are printed only when some test map's table has greedy success 0 (otherwise
    the restricted counts equal the thesis's and the note does not apply).
    """
    r, n, x = result, result.n_samples, result.extra
    src = x.get("tables", "Q-learning")  # what made the test tables: the dataset's solver

    def row(label: str, thesis: str, ours: str) -> str:
        return f"{label:<60} {thesis:>9} {ours:>12}"

    lines = [
        f"Policy GAN checks on {r.n_test_maps} test maps; {n} generated and {n} uniform [0,1) tables; exact values",
        row("check", "thesis", "ours"),
        row(f"mean D on test-map {src} tables", f"{THESIS['d_test']:.3f}", f"{r.d_test:.3f}"),
        row(
            f"mean D on half-trained tables ({x['half_trained_episodes']} episodes)",
            f"{THESIS['d_half_trained']:.3f}",
            f"{r.d_half_trained:.3f}",
        ),
        row("mean D on random tables (ours: uniform [0,1))", f"{THESIS['d_random']:.3f}", f"{r.d_random:.3f}"),
        row(
            f"generated reaching 80% of {src} score on >= 1 map",
            str(THESIS["solve_q_learning_generated"]),
            str(r.solve_q_learning_generated),
        ),
        row(
            f"random reaching 80% of {src} score on >= 1 map",
            str(THESIS["solve_q_learning_random"]),
            str(r.solve_q_learning_random),
        ),
    ]
    if r.q_learning_zero_maps:
        lines += [
            f"  (degenerate: {r.q_learning_zero_maps} of {r.n_test_maps} test maps have a {src} table with greedy "
            "success 0, which every table 'reaches')",
            "meaningful versions (no thesis figure):",
            row(f"generated reaching 80% of {src}, maps scoring > 0", "", str(r.solve_q_learning_nonzero_generated)),
            row(f"random reaching 80% of {src}, maps scoring > 0", "", str(r.solve_q_learning_nonzero_random)),
        ]
    else:
        lines.append("meaningful versions (no thesis figure):")
    lines += [
        row("mean D on train tables", "", f"{r.d_train:.3f}"),
        row("mean D on generated tables", "", f"{r.d_generated:.3f}"),
        row(
            "generated reaching 80% of the exact optimum on >= 1 map",
            "",
            f"{r.solve_optimum_generated} ({100 * r.solve_optimum_generated / n:.1f}%)",
        ),
        row(
            "uniform random reaching 80% of the exact optimum on >= 1",
            "",
            f"{r.solve_optimum_random} ({100 * r.solve_optimum_random / n:.1f}%)",
        ),
        row(f"best of {n} per test map, generated (mean success)", "", f"{r.best_generated:.4f}"),
        row(f"best of {n} per test map, uniform random (mean success)", "", f"{r.best_random:.4f}"),
        row("mean success of one generated table", "", f"{x['mean_generated']:.4f}"),
        row("mean success of one uniform random table", "", f"{x['mean_random']:.4f}"),
        row(f"mean success of the test maps' {src} tables", "", f"{r.mean_q_learning:.4f}"),
        row("mean success of the half-trained tables", "", f"{x['mean_half_trained']:.4f}"),
        row("mean exact optimum of the test maps", "", f"{r.mean_optimum:.4f}"),
    ]
    return "\n".join(lines)
