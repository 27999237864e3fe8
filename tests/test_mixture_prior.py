"""The Gaussian-mixture prior: fit, score, gradient, sampling, safe checkpoints, CLI, devices."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gan_transfer.cli import main
from gan_transfer.dataset import build_dataset, load_dataset
from gan_transfer.envs.maps import all_valid_maps, map_id
from gan_transfer.envs.model import optimal_q_tables
from gan_transfer.prior import PolicyGAN, check_disjoint
from gan_transfer.prior.checkpoint import checkpoint_paths
from gan_transfer.prior.device import resolve_device
from gan_transfer.prior.mixture import MIXTURE_LOSSES, MixturePrior, is_mixture_checkpoint, load_mixture_prior

S = 16


@pytest.fixture(scope="module")
def data() -> dict:
    """Value-iteration tables of 200 4x4 maps: 160 train, 40 test."""
    maps = all_valid_maps(4)
    pick = np.random.default_rng(0).choice(len(maps), 200, replace=False)
    chosen = [maps[i] for i in pick]
    tables = optimal_q_tables(chosen)
    ids = [map_id(m) for m in chosen]
    return {"train": tables[:160], "test": tables[160:], "train_ids": ids[:160], "test_ids": ids[160:]}


@pytest.fixture(scope="module")
def prior(data: dict) -> MixturePrior:
    return MixturePrior(size=4, n_components=3).fit(
        data["train"], seed=0, test_tables=data["test"], train_map_ids=data["train_ids"],
        test_map_ids=data["test_ids"], command="pytest fixture",
    )  # fmt: skip


def _loss(prior: MixturePrior, q: np.ndarray, loss: str) -> float:
    if loss == "nll":
        return -float(prior.log_density(q))
    s = prior.score(q)
    return (1.0 - s) ** 2 if loss == "squared" else 1.0 - s


def test_shapes_scores_and_record(prior: MixturePrior, data: dict) -> None:
    samples = prior.sample(7, seed=1)
    assert samples.shape == (7, S, 4) and samples.dtype == np.float64
    assert prior.score(samples).shape == (7,)
    assert isinstance(prior.score(samples[0]), float)
    assert prior.score(samples.reshape(7, 1, S, 4)).shape == (7, 1)
    assert prior.log_density(samples).shape == (7,)
    train_scores = prior.score(data["train"])
    assert np.all((train_scores >= 0) & (train_scores <= 1))
    # calibration: the train tables' 5 % quantile of log-density scores 0.5, so 95 % score above it
    assert np.mean(train_scores > 0.5) == pytest.approx(0.95, abs=0.02)
    random_scores = prior.score(np.random.default_rng(0).random((50, S, 4)))
    assert random_scores.max() < 0.01 < np.median(prior.score(data["test"]))
    final = prior.training_info["final"]
    assert final["test_log_density"] is not None and final["train_score"] > 0.7
    assert prior.train_map_ids == sorted(data["train_ids"]) and prior.test_map_ids == sorted(data["test_ids"])
    np.testing.assert_allclose(prior.mean_table, data["train"].mean(axis=0))
    assert not prior.untrained and prior.numpy_discriminator() is prior


@pytest.mark.parametrize("loss", MIXTURE_LOSSES)
def test_grad_matches_finite_differences_and_torch(prior: MixturePrior, data: dict, loss: str) -> None:
    q = data["test"][:2] + 0.01 * np.random.default_rng(1).standard_normal((2, S, 4))
    g = prior.grad(q, loss)
    assert g.shape == q.shape
    eps = 1e-6
    for i in range(2):
        for s, a in ((0, 0), (5, 2), (14, 1), (3, 3)):
            e = np.zeros((S, 4))
            e[s, a] = eps
            fd = (_loss(prior, q[i] + e, loss) - _loss(prior, q[i] - e, loss)) / (2 * eps)
            assert g[i, s, a] == pytest.approx(fd, rel=1e-4, abs=1e-7)
    np.testing.assert_allclose(prior.grad(q[0], loss), g[0])
    gt = prior.grad_torch(torch.from_numpy(q), loss)
    assert gt.dtype == torch.float64 and gt.shape == q.shape
    np.testing.assert_allclose(gt.numpy(), g, rtol=1e-9, atol=1e-12)


def test_grad_is_a_descent_direction(prior: MixturePrior, data: dict) -> None:
    q = data["test"][:5] + 0.05
    for loss in MIXTURE_LOSSES:
        g = prior.grad(q, loss)
        step = 1e-3 / max(np.abs(g).max(), 1e-12)
        before = np.array([_loss(prior, t, loss) for t in q])
        after = np.array([_loss(prior, t, loss) for t in q - step * g])
        assert np.all(after <= before) and np.any(after < before)


def test_sampling_is_seeded_and_matches_the_mixture(prior: MixturePrior) -> None:
    np.testing.assert_array_equal(prior.sample(20, seed=3), prior.sample(20, seed=3))
    assert not np.array_equal(prior.sample(20, seed=3), prior.sample(20, seed=4))
    big = prior.sample(6000, seed=0).reshape(6000, -1)
    mean = prior.weights @ prior.means
    np.testing.assert_allclose(big.mean(axis=0), mean, atol=0.02)
    # the samples' covariance is the mixture's: within components P^-1, plus the spread of the means
    cov = sum(w * (np.linalg.inv(u @ u.T) + np.outer(m - mean, m - mean))
              for w, u, m in zip(prior.weights, prior.precisions_cholesky, prior.means))
    np.testing.assert_allclose(np.cov(big.T), cov, atol=0.01)


def test_checkpoint_round_trip_and_refusals(prior: MixturePrior, tmp_path) -> None:
    tensor_path, meta_path = prior.save(tmp_path)
    assert tensor_path.name == "mixture_4x4.safetensors" and is_mixture_checkpoint(tensor_path)
    loaded = load_mixture_prior(tmp_path, expected_n_states=S)
    q = prior.sample(4, seed=9)
    np.testing.assert_array_equal(loaded.score(q), prior.score(q))
    np.testing.assert_array_equal(loaded.grad(q), prior.grad(q))
    np.testing.assert_array_equal(loaded.sample(4, seed=2), prior.sample(4, seed=2))
    assert loaded.train_map_ids == prior.train_map_ids and loaded.metadata()["calibration"] == prior.metadata()[
        "calibration"]
    with pytest.raises(ValueError, match="3x3|states"):
        load_mixture_prior(tmp_path, expected_n_states=9)
    # an SB3-zip-style trip through to_tensors / metadata (JSON) alone
    again = MixturePrior.from_tensors(prior.to_tensors(), json.loads(json.dumps(prior.metadata())))
    np.testing.assert_array_equal(again.log_density(q), prior.log_density(q))
    tensors, meta = prior.to_tensors(), prior.metadata()
    bad = dict(tensors, weights=tensors["weights"] * 2)
    with pytest.raises(ValueError, match="sum to 1"):
        MixturePrior.from_tensors(bad, meta)
    chol = tensors["precisions_cholesky"].clone()
    chol[0, 3, 1] = 0.5
    with pytest.raises(ValueError, match="upper triangular"):
        MixturePrior.from_tensors(dict(tensors, precisions_cholesky=chol), meta)
    with pytest.raises(ValueError, match="shape"):
        MixturePrior.from_tensors(dict(tensors, means=tensors["means"][:2]), meta)
    with pytest.raises(ValueError, match="format"):
        MixturePrior.from_tensors(tensors, dict(meta, format="gan_transfer.policy_gan"))
    with pytest.raises(ValueError, match="unexpected"):
        MixturePrior.from_tensors(dict(tensors, extra=torch.zeros(1)), meta)
    blob = bytearray(tensor_path.read_bytes())
    blob[-1] ^= 1
    tensor_path.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="sha256"):
        load_mixture_prior(tmp_path)
    pickled = tmp_path / "prior.pkl"
    pickled.write_bytes(b"\x80\x04.")
    with pytest.raises(ValueError, match="pickle"):
        load_mixture_prior(pickled)


def test_bad_input_is_refused(prior: MixturePrior, data: dict) -> None:
    with pytest.raises(ValueError, match="n_components"):
        MixturePrior(size=4, n_components=0)
    with pytest.raises(ValueError, match="reg_covar"):
        MixturePrior(size=4, reg_covar=0.0)
    with pytest.raises(ValueError, match="loss"):
        prior.grad(data["test"][:1], loss="cube")
    with pytest.raises(ValueError, match="shape"):
        prior.score(np.zeros((3, 9, 4)))
    with pytest.raises(ValueError, match="NaN"):
        prior.grad(np.full((S, 4), np.nan))
    with pytest.raises(ValueError, match="cannot fit"):
        MixturePrior(size=4, n_components=5).fit(data["train"][:4])
    with pytest.raises(ValueError, match="both"):
        MixturePrior(size=4, n_components=1).fit(data["train"][:3], test_tables=data["test"][:1],
                                                 train_map_ids=data["train_ids"][:3],
                                                 test_map_ids=data["train_ids"][:1])
    with pytest.raises(ValueError, match="expected an integer"):
        prior.sample(0)
    with pytest.raises(ValueError, match="states"):
        prior.check_fits(9)


def test_check_disjoint_uses_the_recorded_split(prior: MixturePrior, data: dict) -> None:
    check_disjoint(prior, data["test_ids"])
    with pytest.raises(ValueError, match="training set"):
        check_disjoint(prior, data["train_ids"][:3])


def test_cli_fits_a_dataset(tmp_path, capsys) -> None:
    ds_dir = tmp_path / "ds"
    build_dataset(ds_dir, size=3, solver="value-iteration", progress=False, workers=1)
    out = tmp_path / "mix"
    assert main(["train-mixture-prior", "--dataset", str(ds_dir), "--components", "2", "--seed", "1",
                 "--out", str(out)]) == 0
    assert "2 components" in capsys.readouterr().out
    prior = load_mixture_prior(out)
    ds = load_dataset(ds_dir)
    assert prior.size == 3 and prior.n_components == 2 and prior.dataset_info["n_train"] == len(ds.train_idx)
    assert prior.test_map_ids == sorted(ds.map_ids[i] for i in ds.test_idx)
    meta = json.loads(checkpoint_paths(out / "mixture_3x3")[1].read_text())
    assert "train-mixture-prior" in meta["training"]["command"] and "value-iteration" in meta["dataset"]["command"]
    assert main(["train-mixture-prior", "--dataset", str(ds_dir), "--components", "2", "--out", str(out)]) == 2
    assert "exist" in capsys.readouterr().err


def test_device_names_are_checked() -> None:
    assert resolve_device("cpu") == torch.device("cpu") and resolve_device(None) == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="not a torch device|not supported"):
        resolve_device("tpu9")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA"):
            resolve_device("cuda")
        with pytest.raises(ValueError, match="no CUDA"):
            PolicyGAN(size=4, device="cuda")
        with pytest.raises(ValueError, match="no CUDA"):
            MixturePrior(size=4, device="cuda:0")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_mixture_grad_on_cuda_matches_cpu(prior: MixturePrior, data: dict) -> None:
    q = data["test"][:8]
    cpu = prior.grad(q)
    prior.to("cuda")
    try:
        gpu = prior.grad_torch(torch.from_numpy(q).cuda()).cpu().numpy()
    finally:
        prior.to("cpu")
    np.testing.assert_allclose(gpu, cpu, rtol=1e-7, atol=1e-10)


@pytest.mark.slow
def test_benchmark_runs_the_mixture_rows(tmp_path) -> None:
    from gan_transfer.benchmark import PRESETS, Preset, run_benchmark
    from gan_transfer.benchmark.specs import MIXTURE_METHODS
    from gan_transfer.envs.maps import split_maps

    train, test = split_maps(all_valid_maps(4), 0.2, 0)
    gan = PolicyGAN(size=4, seed=0)  # untrained weights: the runner's plumbing is under test
    gan.train_map_ids = [map_id(m) for m in train]
    gan.test_map_ids = [map_id(m) for m in test]
    gan.mean_table = np.full((16, 4), 0.1)
    mix = MixturePrior(size=4, n_components=2).fit(optimal_q_tables(train[:150]), seed=0,
                                                   train_map_ids=[map_id(m) for m in train[:150]])
    methods = ("vanilla", "disc_pair", "mix_pair", "search_gan", "search_mixture", "hybrid_exact",
               "hybrid_exact_mixture")
    tiny = Preset("tiny_mix", n_maps=2, seeds=1, timesteps=1000, eval_every=500, methods=methods, search_ns=(1, 10),
                  search_episodes=2, search_exact_max=10, hybrid_n=3, hybrid_exact_n=10, n_boot=50)
    with pytest.raises(ValueError, match="mixture prior"):
        run_benchmark(tiny, out=tmp_path / "none", prior=gan, progress=False)
    assert not any(m in PRESETS[p].methods for p in ("quick", "standard", "thesis", "8x8") for m in MIXTURE_METHODS)
    res = run_benchmark(tiny, out=tmp_path / "a", prior=gan, mixture_prior=mix, progress=False)
    text = res.report.read_text()
    assert "Gaussian-mixture prior (non-adversarial baseline)" in text and "| disc_pair | mix_pair |" in text
    for m in methods:
        assert (res.out / "runs" / f"{m}__seed0.npz").is_file()
    with np.load(res.out / "runs" / "search_mixture__seed0.npz") as f:
        assert f["search_exact_success"].shape == (2, 2) and np.all(f["search_exact_success"] >= 0)
    # the mixture's result files are keyed by the mixture: another mixture is refused, not mixed in
    other = MixturePrior(size=4, n_components=1).fit(optimal_q_tables(train[:150]), seed=0,
                                                     train_map_ids=[map_id(m) for m in train[:150]])
    with pytest.raises(ValueError, match="another configuration"):
        run_benchmark(tiny, out=tmp_path / "a", prior=gan, mixture_prior=other, progress=False)


def test_gan_q_learning_takes_a_mixture_prior_and_keeps_it_in_its_zip(prior: MixturePrior, data: dict,
                                                                      tmp_path) -> None:
    import gymnasium as gym

    from gan_transfer.agents import GANQLearning
    from gan_transfer.callbacks import PriorScoreCallback
    from gan_transfer.envs.maps import as_map

    rows = as_map(data["test_ids"][0])
    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
    prior.save(tmp_path)
    for given in (prior, str(tmp_path / "mixture_4x4")):
        agent = GANQLearning(env, prior=given, prior_update="pair", prior_warmup_episodes=0, seed=0)
        assert isinstance(agent.prior, MixturePrior)
    callback = PriorScoreCallback(freq=100)
    agent.learn(600, callback=callback)
    assert len(callback.scores) == 6 and all(0.0 <= s <= 1.0 for s in callback.scores)
    agent.save(tmp_path / "agent.zip")
    loaded = GANQLearning.load(tmp_path / "agent.zip", env=env)
    assert isinstance(loaded.prior, MixturePrior)
    q = prior.sample(3, seed=5)
    np.testing.assert_array_equal(loaded.prior.grad(q), prior.grad(q))
    np.testing.assert_array_equal(loaded.q_table, agent.q_table)
    search = GANQLearning(env, prior=prior, init="global_search", n_samples=20, search_scoring="exact", seed=0)
    search.learn(100)
    assert search.search_result
