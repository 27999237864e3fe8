"""8x8 maps end to end: sampled dataset, the 200-step limit through the env and the exact model, priors of
64x4 tables, the lockstep engine with a prior term, and the CUDA paths (skipped without a GPU)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer.dataset import build_dataset
from gan_transfer.engine import PriorTerm, run_lockstep
from gan_transfer.envs.maps import generate_map, is_valid_map
from gan_transfer.envs.model import build_model, evaluate_greedy, optimal_q_tables
from gan_transfer.envs.task import frozen_lake_task
from gan_transfer.prior import PolicyGAN
from gan_transfer.prior.mixture import MixturePrior

S = 64
TINY_GAN = {"size": 8, "generator_hidden": (32, 64), "discriminator_hidden": (64, 32), "z_dim": 8}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """30 distinct sampled 8x8 maps, 150 episodes, 1 restart (the thesis's other settings)."""
    out = tmp_path_factory.mktemp("ds8")
    return build_dataset(out, size=8, n_maps=30, episodes=150, restarts=1, seed=0, workers=1, progress=False)


def test_sampled_dataset(dataset) -> None:
    assert dataset.n_maps == 30 and len(set(dataset.map_ids)) == 30
    assert dataset.q_tables.shape == (30, S, 4)
    assert all(is_valid_map(m) and len(m) == 8 for m in dataset.maps)
    cfg = dataset.config
    assert cfg["max_steps"] == 200 and cfg["size"] == 8
    assert cfg["maps"] == {"source": "sampled", "n_maps": 30, "p": 0.8, "schedule": "thesis", "map_seed": 0}
    assert len(dataset.train_idx) + len(dataset.test_idx) == 30 and len(dataset.test_idx) == 6
    # the exact values stored are the 200-step ones
    model = build_model(dataset.maps)
    np.testing.assert_allclose(dataset.greedy_value["sparse"],
                               evaluate_greedy(model, dataset.q_tables, "sparse", max_steps=200))
    assert np.all(dataset.optimal_value["sparse"] >= dataset.greedy_value["sparse"] - 1e-12)


def test_step_limit_200_in_env_and_model() -> None:
    rows = generate_map(8, rng=np.random.default_rng(5))
    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse", max_episode_steps=200)
    assert frozen_lake_task(env).max_steps == 200
    q = optimal_q_tables([rows])[0]
    exact_200 = evaluate_greedy([rows], q, "sparse", max_steps=200)[0]
    exact_100 = evaluate_greedy([rows], q, "sparse", max_steps=100)[0]
    policy = np.argmax(q, axis=1)
    wins, lengths, n = 0, [], 600
    env.reset(seed=11)
    for _ in range(n):
        s, _ = env.reset()
        t = 0
        while True:
            s, r, term, trunc, _ = env.step(int(policy[s]))
            t += 1
            if term or trunc:
                wins += r > 0
                lengths.append((t, trunc))
                break
    sd = np.sqrt(exact_200 * (1 - exact_200) / n)
    assert abs(wins / n - exact_200) < 4 * sd + 1e-9
    assert exact_200 >= exact_100
    # episodes end at 200 steps at the latest, and only the 200-step ones are truncated
    assert max(t for t, _ in lengths) <= 200
    assert all(t == 200 for t, trunc in lengths if trunc)
    assert any(t > 100 for t, _ in lengths)


@pytest.mark.slow
def test_priors_on_64x4_tables(dataset) -> None:
    torch.manual_seed(0)
    train = dataset.q_tables[dataset.train_idx]
    gan = PolicyGAN(**TINY_GAN)
    gan.fit(dataset, epochs=3, batch_size=8, seed=0)
    assert gan.sample(4, seed=0).shape == (4, S, 4)
    assert gan.grad(train[:3]).shape == (3, S, 4)
    assert gan.numpy_discriminator().grad(train[0]).shape == (S, 4)
    gan.check_fits(S)
    mix = MixturePrior(size=8, n_components=2).fit(dataset, seed=0)
    assert mix.sample(4, seed=0).shape == (4, S, 4)
    g = mix.grad(train[:3])
    assert g.shape == (3, S, 4) and np.all(np.isfinite(g))
    assert np.all(mix.score(dataset.q_tables[dataset.test_idx]) > mix.score(np.random.default_rng(0).random((6, S, 4))))
    assert mix.test_map_ids == sorted(dataset.map_ids[i] for i in dataset.test_idx)


def test_lockstep_with_a_mixture_term_on_8x8(dataset) -> None:
    mix = MixturePrior(size=8, n_components=1).fit(dataset, seed=0)
    maps = [dataset.maps[i] for i in dataset.test_idx[:2]]
    term = PriorTerm(lambda q: mix.grad(q), "pair", beta=0.5, max_step=0.1)
    res = run_lockstep(maps, [0, 1, 0, 1], [0, 0, 1, 1], 2000, 1000, learning_rate=0.8, gamma=0.95, epsilon=0.1,
                       max_steps=200, prior=term)
    assert res.success.shape == (4, 3) and res.prior_calls == 2000
    assert 0 < res.prior_step_max <= 0.1 + 1e-12 and np.all(np.isfinite(res.q_tables))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_gan_training_and_lockstep_gradient_on_cuda(dataset) -> None:
    from gan_transfer.benchmark.priors import prior_grad_fn

    gan = PolicyGAN(**TINY_GAN, device="cuda").fit(dataset, epochs=2, batch_size=8, seed=0)
    assert gan.training_info["device"].startswith("cuda")
    q = dataset.q_tables[:4]
    gpu = prior_grad_fn(gan)(q)
    cpu = gan.to("cpu").grad(q)
    np.testing.assert_allclose(gpu, cpu, rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_benchmark_on_8x8_maps(dataset, tmp_path) -> None:
    import json
    from dataclasses import replace

    from gan_transfer.benchmark import PRESETS, run_benchmark

    gan = PolicyGAN(**TINY_GAN).fit(dataset, epochs=2, batch_size=8, seed=0)
    preset = replace(PRESETS["8x8"], n_maps=2, seeds=1, timesteps=1000, eval_every=500, search_ns=(1, 10),
                     search_exact_max=10, hybrid_exact_n=10, n_boot=50,
                     methods=("vanilla", "disc_pair_untrained", "search_gan", "search_uniform", "hybrid_exact"))
    res = run_benchmark(preset, out=tmp_path / "b8", prior=gan, progress=False)
    config = json.loads((res.out / "config.json").read_text())
    assert config["job"]["max_steps"] == 200
    assert "Map size 8x8" in res.report.read_text()
    with np.load(res.out / "runs" / "search_gan__seed0.npz") as f:
        maps = [dataset.maps[dataset.map_ids.index(str(i))] for i in f["map_ids"]]
        chosen = f["chosen"][:, -1]
        tables = gan.sample(10, seed=0)
        exact = evaluate_greedy(maps, tables[chosen], "sparse", max_steps=200)
        np.testing.assert_allclose(f["search_success"][:, -1], exact)
    with pytest.raises(ValueError, match="8x8"):
        run_benchmark(preset, out=tmp_path / "b4", prior=PolicyGAN(size=4), progress=False)
