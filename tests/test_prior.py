"""Tests of the Policy GAN prior: shapes, determinism, gradients, safe checkpoints, the shipped default."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from gan_transfer.prior import NumpyDiscriminator, PolicyGAN, check_disjoint, load_prior
from gan_transfer.prior.checkpoint import checkpoint_paths, decode_ids, encode_ids, ids_sha256, save_checkpoint
from gan_transfer.prior.policy_gan import default_prior_path

S = 16
TINY = dict(generator_hidden=(32, 32), discriminator_hidden=(32, 16), z_dim=8)


def _ids(n: int, offset: int) -> list[str]:
    """Distinct 16-letter ids (not real maps: the prior only stores and compares them)."""
    return ["S" + format(i + offset, "014b").replace("0", "F").replace("1", "H") + "G" for i in range(n)]


def _tables(n: int, rng: np.random.Generator) -> np.ndarray:
    """Structured 'learnt-looking' tables: a shared pattern, small noise, in [0, 1)."""
    pattern = np.linspace(0.05, 0.9, S * 4).reshape(S, 4)
    return np.clip(pattern + 0.05 * rng.standard_normal((n, S, 4)), 0.0, 0.99)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def data() -> dict:
    rng = np.random.default_rng(0)
    return {
        "train": _tables(120, rng),
        "test": _tables(30, rng),
        "train_ids": _ids(120, 0),
        "test_ids": _ids(30, 1000),
    }


@pytest.fixture(scope="module")
def prior(data: dict) -> PolicyGAN:
    p = PolicyGAN(**TINY)
    return p.fit(
        data["train"],
        epochs=15,
        batch_size=32,
        seed=0,
        test_tables=data["test"],
        train_map_ids=data["train_ids"],
        test_map_ids=data["test_ids"],
        command="pytest fixture",
    )


def test_shapes_and_history(prior: PolicyGAN, data: dict) -> None:
    samples = prior.sample(5, seed=1)
    assert samples.shape == (5, S, 4) and samples.dtype == np.float64
    assert np.all(np.abs(samples) <= 1.0)
    assert prior.score(samples).shape == (5,)
    assert prior.score(samples[0]).shape == ()
    assert prior.score(samples.reshape(5, 1, S, 4)).shape == (5, 1)
    scores = prior.score(samples)
    assert np.all((scores >= 0) & (scores <= 1))
    for loss in ("squared", "linear"):
        assert prior.grad(samples, loss).shape == samples.shape
        assert prior.grad(samples[0], loss).shape == (S, 4)
    assert prior.mean_table.shape == (S, 4)
    np.testing.assert_allclose(prior.mean_table, data["train"].mean(axis=0))
    assert set(prior.history) == {"d_loss", "g_loss", "d_real", "d_fake", "d_test"}
    assert all(len(v) == 15 for v in prior.history.values())
    assert prior.metadata()["training"]["epochs"] == 15


def test_same_seed_same_samples(prior: PolicyGAN, data: dict) -> None:
    np.testing.assert_array_equal(prior.sample(7, seed=3), prior.sample(7, seed=3))
    assert not np.array_equal(prior.sample(7, seed=3), prior.sample(7, seed=4))
    again = PolicyGAN(**TINY).fit(
        data["train"],
        epochs=15,
        batch_size=32,
        seed=0,
        test_tables=data["test"],
        train_map_ids=data["train_ids"],
        test_map_ids=data["test_ids"],
    )
    np.testing.assert_array_equal(again.sample(7, seed=3), prior.sample(7, seed=3))
    other = PolicyGAN(**TINY).fit(data["train"], epochs=15, batch_size=32, seed=1)
    assert not np.array_equal(other.sample(7, seed=3), prior.sample(7, seed=3))


def test_save_load_round_trip(prior: PolicyGAN, tmp_path: Path) -> None:
    tensor_path, meta_path = prior.save(tmp_path / "p")
    assert tensor_path.name == "p.safetensors" and meta_path.name == "p.json"
    q = np.random.default_rng(5).random((9, S, 4))
    for path in (tmp_path / "p", tensor_path, meta_path, tmp_path):
        loaded = load_prior(path)
        np.testing.assert_array_equal(loaded.score(q), prior.score(q))
        np.testing.assert_array_equal(loaded.sample(4, seed=2), prior.sample(4, seed=2))
        for loss in ("squared", "linear"):
            np.testing.assert_array_equal(loaded.grad(q, loss), prior.grad(q, loss))
        np.testing.assert_array_equal(loaded.mean_table, prior.mean_table)
        assert loaded.train_map_ids == prior.train_map_ids and loaded.test_map_ids == prior.test_map_ids
        assert loaded.metadata() == prior.metadata()
    meta = json.loads(meta_path.read_text())
    assert meta["dataset"]["test_ids_sha256"] == ids_sha256(prior.test_map_ids)
    assert meta["q_scale"]["low"] == -1.0 and meta["architecture"]["z_dim"] == 8
    rebuilt = PolicyGAN.from_tensors(prior.to_tensors(), json.loads(json.dumps(prior.metadata())))
    np.testing.assert_array_equal(rebuilt.grad(q), prior.grad(q))


def test_grad_matches_finite_differences(prior: PolicyGAN) -> None:
    q = np.random.default_rng(6).random((S, 4)) * 0.8
    nd = prior.numpy_discriminator()
    eps = 1e-6
    for loss in ("squared", "linear"):
        ref_loss = (lambda d: (1 - d) ** 2) if loss == "squared" else (lambda d: 1 - d)
        fd = np.zeros((S, 4))
        for idx in np.ndindex(S, 4):
            up, down = q.copy(), q.copy()
            up[idx] += eps
            down[idx] -= eps
            fd[idx] = (ref_loss(nd.score(up)) - ref_loss(nd.score(down))) / (2 * eps)
        np.testing.assert_allclose(nd.grad(q, loss), fd, rtol=1e-5, atol=1e-9)
        # the torch path is float32: agreement to float32 precision
        np.testing.assert_allclose(prior.grad(q, loss), fd, rtol=2e-3, atol=1e-6 * np.abs(fd).max())


def test_scaling_is_applied_inside(data: dict) -> None:
    """With a non-identity Q scale, samples land in that range and grad is in Q units (chain rule)."""
    p = PolicyGAN(q_range=(-0.5, 2.0), seed=3, **TINY)
    assert np.all((p.sample(50, seed=0) >= -0.5) & (p.sample(50, seed=0) <= 2.0))
    q = data["test"][0]
    eps = 1e-3
    idx = (3, 2)
    up, down = q.copy(), q.copy()
    up[idx] += eps
    down[idx] -= eps
    fd = ((1 - p.score(up)) ** 2 - (1 - p.score(down)) ** 2) / (2 * eps)
    assert p.grad(q)[idx] == pytest.approx(fd, rel=2e-2)
    np.testing.assert_allclose(p.numpy_discriminator().grad(q), p.grad(q), rtol=1e-4, atol=1e-7)
    auto = PolicyGAN(q_range="auto", **TINY)
    with pytest.raises(ValueError, match="not been fitted"):
        auto.sample(1)
    auto.fit(data["train"] * 3.0, epochs=1, batch_size=32)
    assert auto.q_low < 3.0 * data["train"].min() and auto.q_high > 3.0 * data["train"].max()


def test_numpy_path_matches_torch(prior: PolicyGAN) -> None:
    nd = prior.numpy_discriminator()
    assert isinstance(nd, NumpyDiscriminator)
    tables = np.concatenate([prior.sample(5, seed=9), np.random.default_rng(1).random((5, S, 4))])
    torch_scores = prior.score(tables)
    for i, q in enumerate(tables):
        assert nd.score(q) == pytest.approx(torch_scores[i], rel=1e-5, abs=1e-7)
        for loss in ("squared", "linear"):
            np.testing.assert_allclose(nd.grad(q, loss), prior.grad(q, loss), rtol=1e-4, atol=1e-7)
    with pytest.raises(ValueError, match="one table"):
        nd.grad(tables)
    with pytest.raises(ValueError, match="unknown prior loss"):
        nd.grad(tables[0], "cubic")


def test_grad_torch_batched(prior: PolicyGAN) -> None:
    q = torch.rand(6, S, 4)
    g = prior.grad_torch(q, "squared")
    assert g.shape == q.shape and g.dtype == torch.float32
    np.testing.assert_allclose(g.numpy(), prior.grad(q.numpy().astype(np.float64)), rtol=1e-6)


def test_untrained_like_and_disjoint(prior: PolicyGAN, data: dict) -> None:
    control = PolicyGAN.untrained_like(prior, seed=11)
    assert control.untrained and control.metadata()["untrained"]
    assert (control.q_low, control.q_high) == (prior.q_low, prior.q_high)
    assert control.generator_hidden == prior.generator_hidden
    np.testing.assert_array_equal(control.mean_table, prior.mean_table)
    assert not np.allclose(control.score(data["test"]), prior.score(data["test"]))
    np.testing.assert_array_equal(
        control.score(data["test"]), PolicyGAN.untrained_like(prior, seed=11).score(data["test"])
    )
    check_disjoint(prior, data["test_ids"])
    check_disjoint(control, data["test_ids"][:5])
    with pytest.raises(ValueError, match="were in the prior's training set"):
        check_disjoint(prior, data["test_ids"] + data["train_ids"][:2])
    with pytest.raises(ValueError, match="records no training map ids"):
        check_disjoint(PolicyGAN(**TINY), data["test_ids"])


def test_ids_round_trip() -> None:
    ids = _ids(5, 7)[::-1]
    assert decode_ids(encode_ids(ids)) == sorted(ids)
    assert ids_sha256(ids) == ids_sha256(sorted(ids))
    with pytest.raises(ValueError, match="several lengths"):
        encode_ids(["SG", "SFFG"])


def test_bad_fit_input(data: dict) -> None:
    p = PolicyGAN(**TINY)
    with pytest.raises(ValueError, match="epochs"):
        p.fit(data["train"], epochs=0)
    with pytest.raises(ValueError, match="batch_size"):
        p.fit(data["train"], epochs=1, batch_size=1)
    with pytest.raises(ValueError, match="shape"):
        p.fit(np.zeros((10, 9, 4)), epochs=1)
    with pytest.raises(ValueError, match="outside q_range"):
        p.fit(data["train"] + 1.5, epochs=1)
    with pytest.raises(ValueError, match="both the train and the test"):
        p.fit(
            data["train"][:3], epochs=1, test_tables=data["test"][:3], train_map_ids=_ids(3, 0), test_map_ids=_ids(3, 2)
        )
    with pytest.raises(ValueError, match="unknown prior loss"):
        p.grad(data["test"], loss="cubic")
    with pytest.raises(ValueError, match="NaN"):
        p.score(np.full((S, 4), np.nan))


class _CreatesFile:
    """Unpickling this object would create ``path``: the loader must never get that far."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def test_pickle_is_never_unpickled(prior: PolicyGAN, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    payload = pickle.dumps(_CreatesFile(marker))
    # a pickle under a pickle suffix, a pickle in place of the tensors, a pickle whose hash the JSON matches
    (tmp_path / "evil.pt").write_bytes(payload)
    (tmp_path / "evil.pkl").write_bytes(payload)
    for name in ("evil.pt", "evil.pkl"):
        with pytest.raises(ValueError, match="never loaded"):
            load_prior(tmp_path / name)
    tensor_path, meta_path = prior.save(tmp_path / "swapped")
    tensor_path.write_bytes(payload)
    with pytest.raises(ValueError, match="not a valid safetensors file"):  # its header is refused unread
        load_prior(tensor_path)
    meta = json.loads(meta_path.read_text())
    import hashlib

    meta["tensors_sha256"] = hashlib.sha256(payload).hexdigest()
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="not a valid safetensors file"):
        load_prior(tensor_path)
    meta_path.write_bytes(payload)
    with pytest.raises(ValueError, match="not UTF-8|not valid JSON"):
        load_prior(tensor_path)
    torch.save({"x": _CreatesFile(marker)}, tmp_path / "torch_save.pt")
    with pytest.raises(ValueError):
        load_prior(tmp_path / "torch_save.pt")
    assert not marker.exists()


def test_truncated_and_mismatched_checkpoints(prior: PolicyGAN, tmp_path: Path) -> None:
    tensor_path, meta_path = prior.save(tmp_path / "p")
    good_tensors, good_meta = tensor_path.read_bytes(), meta_path.read_text()
    tensor_path.write_bytes(good_tensors[: len(good_tensors) // 2])
    with pytest.raises(ValueError, match="truncated"):
        load_prior(tmp_path / "p")
    tensor_path.write_bytes(good_tensors)
    meta_path.write_text(good_meta[: len(good_meta) // 2])
    with pytest.raises(ValueError, match="not valid JSON"):
        load_prior(tmp_path / "p")
    meta_path.write_text(good_meta)
    with pytest.raises(ValueError, match="16 states"):
        load_prior(tmp_path / "p", expected_n_states=64)
    with pytest.raises(ValueError, match="environment has 9 states"):
        prior.check_fits(9)
    for edit, message in (
        (lambda m: m.update(size=8, n_states=64), "shape"),
        (lambda m: m["architecture"].update(discriminator_hidden=[64, 16]), "shape"),
        (lambda m: m["architecture"].pop("z_dim"), "'architecture.z_dim' is missing"),
        (lambda m: m.update(format_version=99), "format version"),
        (lambda m: m.update(format="something.else"), "not a Policy GAN"),
    ):
        meta = json.loads(good_meta)
        edit(meta)
        meta_path.write_text(json.dumps(meta))
        with pytest.raises(ValueError, match=message):
            load_prior(tmp_path / "p")
    tensors = prior.to_tensors()
    tensors["test_map_ids"] = encode_ids(_ids(30, 5000))
    save_checkpoint(tensors, prior.metadata(), tmp_path / "ids")
    with pytest.raises(ValueError, match="do not match the metadata's test_ids_sha256"):
        load_prior(tmp_path / "ids")
    (tmp_path / "ids.json").unlink()
    meta_path.unlink()
    with pytest.raises(FileNotFoundError):
        load_prior(tmp_path / "p")
    with pytest.raises(ValueError, match="holds 0 prior checkpoints"):
        load_prior(tmp_path)


@pytest.mark.slow
def test_shipped_default_passes_the_checks() -> None:
    """The shipped 4x4 prior tells test tables from random ones and samples better-than-random tables."""
    if not checkpoint_paths(default_prior_path())[0].is_file():
        pytest.skip("the shipped default prior (gan_transfer/prior/pretrained/) has not been trained yet")
    from gan_transfer.dataset.engine import train_q_learning
    from gan_transfer.envs import all_valid_maps, map_id, split_maps
    from gan_transfer.envs.model import optimal_value
    from gan_transfer.prior.verify import cross_values, solve_counts, uniform_tables

    prior = load_prior("default", expected_n_states=16)
    info = prior.dataset_info
    config = info["config"]
    # the split from the JSON, over all valid maps, must be the one stored in the checkpoint
    _, test = split_maps(all_valid_maps(4), config["test_fraction"], info["split_seed"])
    test_ids = [map_id(m) for m in test]
    assert ids_sha256(test_ids) == info["test_ids_sha256"] and sorted(test_ids) == prior.test_map_ids
    check_disjoint(prior, test_ids)
    # the dataset's own test tables, recomputed: each map's stream depends only on (seed, restart, map)
    keys = (
        "episodes",
        "restarts",
        "seed",
        "learning_rate",
        "gamma",
        "epsilon",
        "max_steps",
        "reward",
        "failure_penalty",
    )
    # a third of the test maps keeps the Q-learning cost down; the mean D over them is what is tested
    tables = train_q_learning(test_ids[::3], **{k: config[k] for k in keys}).q_tables
    n = 200
    random = uniform_tables(n, 16, seed=1)
    gap = prior.score(tables).mean() - prior.score(random).mean()
    assert gap >= 0.5
    # the share criterion is over every test map (it asks for >= 1 of them)
    optimum = optimal_value(test_ids)
    share_generated = solve_counts(cross_values(test_ids, prior.sample(n, seed=0)), optimum) / n
    share_random = solve_counts(cross_values(test_ids, random), optimum) / n
    assert share_generated - share_random >= 0.15


def test_solve_counts() -> None:
    from gan_transfer.prior.verify import solve_counts

    values = np.array([[0.0, 0.5, 0.9], [0.0, 0.09, 0.1]])  # 2 maps x 3 tables
    assert solve_counts(values, np.array([1.0, 0.1])) == 2  # table 2 (both maps) and table 1 (map 1)
    assert solve_counts(values, np.array([1.0, 0.0])) == 3  # a reference of 0: every table 'reaches' it


@pytest.mark.slow
def test_cli_train_and_verify(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """train-prior and verify-prior end to end on a small 3x3 dataset (tiny networks)."""
    from gan_transfer.cli import main
    from gan_transfer.dataset import build_dataset

    build_dataset(tmp_path / "ds", size=3, episodes=200, restarts=1, workers=1, progress=False)
    out = tmp_path / "prior"
    args = ["--dataset", str(tmp_path / "ds"), "--epochs", "3", "--batch-size", "16", "--out", str(out), "--quiet"]
    tiny = ["--generator-hidden", "16", "--discriminator-hidden", "16", "--z-dim", "4", "--threads", "1"]
    assert main(["train-prior", *args, *tiny]) == 0
    assert main(["train-prior", *args, *tiny]) == 2  # refuses to overwrite
    prior = load_prior(out / "policy_gan_3x3")
    assert prior.size == 3 and len(prior.train_map_ids) + len(prior.test_map_ids) == 51
    assert prior.dataset_info["command"].startswith("gan-transfer dataset --size 3")
    assert prior.training_info["command"].startswith("gan-transfer train-prior")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {f"prior/{k}" for k in ("d_loss", "g_loss", "d_real", "d_fake", "d_test")} <= tags
    assert len(events.Scalars("prior/d_test")) == 3
    report = tmp_path / "verify.json"
    capsys.readouterr()
    assert (
        main(
            [
                "verify-prior",
                "--prior",
                str(out),
                "--dataset",
                str(tmp_path / "ds"),
                "--samples",
                "20",
                "--json",
                str(report),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "mean D on test-map q-learning tables" in text and "0.790" in text
    figures = json.loads(report.read_text())
    assert figures["n_test_maps"] == 10 and figures["n_samples"] == 20
    assert 0 <= figures["solve_optimum_random"] <= 20
