"""Every example runs end to end with small budgets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gan_transfer.envs import all_valid_maps
from gan_transfer.envs.model import optimal_q_tables
from gan_transfer.prior import PolicyGAN
from gan_transfer.prior.checkpoint import checkpoint_paths
from gan_transfer.prior.policy_gan import default_prior_path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_example(name: str, *args: str) -> str:
    result = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    return result.stdout


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == [
        "clustered_lake.py", "clustered_lake_sampler.py", "gan_prior_unseen_map.py", "sb3_callbacks.py",
        "train_vanilla.py"
    ]  # clustered_lake.py: tests/test_clustered_lake.py; clustered_lake_sampler.py: tests/test_family_samplers.py


def test_train_vanilla(tmp_path):
    out = run_example("train_vanilla.py", "--timesteps", "3000", "--out", str(tmp_path))
    assert "loaded agent predicts the same actions: True" in out
    assert (tmp_path / "qlearning_frozenlake.zip").is_file()


def test_sb3_callbacks(tmp_path):
    out = run_example("sb3_callbacks.py", "--timesteps", "4000", "--eval-freq", "1000", "--threshold", "-1",
                      "--out", str(tmp_path))
    assert "stopped after 1,000 of 4,000 timesteps" in out
    assert (tmp_path / "best" / "best_model.zip").is_file()


@pytest.mark.slow
def test_gan_prior_unseen_map_with_a_tiny_prior(tmp_path):
    tables = optimal_q_tables(all_valid_maps(4)[:40], gamma=0.95)
    prior = PolicyGAN(size=4, generator_hidden=(32,), discriminator_hidden=(32, 16), z_dim=8)
    prior.fit(tables, epochs=3, batch_size=16, seed=0, train_map_ids=["".join(m) for m in all_valid_maps(4)[:40]])
    stem = tmp_path / "tiny"
    prior.save(stem)
    out = run_example("gan_prior_unseen_map.py", "--prior", str(stem), "--timesteps", "3000", "--eval-freq", "1000",
                      "--logdir", str(tmp_path / "tb"))
    for name in ("vanilla", "gan_pair", "hybrid"):
        assert f"{name}" in out and (tmp_path / "tb" / f"{name}_1").is_dir()


@pytest.mark.slow
@pytest.mark.skipif(not checkpoint_paths(default_prior_path())[0].is_file(),
                    reason="the shipped default prior is not in this tree yet")
def test_gan_prior_unseen_map_with_the_default_prior(tmp_path):
    out = run_example("gan_prior_unseen_map.py", "--timesteps", "2000", "--eval-freq", "1000",
                      "--logdir", str(tmp_path / "tb"))
    assert "hybrid" in out
