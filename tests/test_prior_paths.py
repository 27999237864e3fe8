"""``prior=`` takes what a ``train-*`` command wrote: its ``--out`` folder, a stem or a file; nothing else, clearly."""

from __future__ import annotations

import shutil

import gymnasium as gym
import numpy as np
import pytest

from gan_transfer import GANQLearning
from gan_transfer.families.registration import register_envs
from gan_transfer.prior.family_shipped import shipped_family_priors
from gan_transfer.prior.paths import checkpoint_paths

FAMILY = "LavaCrossingS9N2"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """A folder as ``train-family-prior --family LavaCrossingS9N2 --out DIR`` leaves it (the shipped prior's pair)."""
    folder = tmp_path_factory.mktemp("prior") / "lava"
    folder.mkdir()
    for src in checkpoint_paths(shipped_family_priors()[FAMILY]):
        shutil.copy(src, folder / f"family_{FAMILY}{src.suffix}")
    return folder


def make_env():
    register_envs()
    return gym.make(f"gan_transfer/{FAMILY}-v0", layout_seed=3)


def test_the_out_folder_a_stem_and_either_file_load_the_same_prior(out) -> None:
    ids = set()
    for given in (out, str(out), out / f"family_{FAMILY}", out / f"family_{FAMILY}.json",
                  out / f"family_{FAMILY}.safetensors", "conditional"):
        ids.add(GANQLearning(make_env(), prior=given, seed=0).hyperparameters()["prior_id"])
    assert len(ids) == 1


def test_a_folder_with_other_files_takes_the_familys_pair(out, tmp_path) -> None:
    folder = tmp_path / "two"
    shutil.copytree(out, folder)
    for src in checkpoint_paths(out / f"family_{FAMILY}"):
        shutil.copy(src, folder / f"other{src.suffix}")
    GANQLearning(make_env(), prior=folder, seed=0)


@pytest.mark.parametrize("given", [".", "nowhere/lava", ""])
def test_nothing_there_is_one_error_naming_what_was_looked_for(given, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(FileNotFoundError, match=f"layout prior of task family '{FAMILY}'.*"
                                                "(holds no checkpoint|neither a folder|do not exist)"):
        GANQLearning(make_env(), prior=given)


def test_the_example_familys_folder_loads_its_prior() -> None:
    from gan_transfer.families.loader import load_family_file

    family = load_family_file("examples/clustered_lake.py:ClusteredLake")
    env = family.make_env(family.layout_set(6, "test", 1)[0])
    by_folder = GANQLearning(env, prior="examples", seed=0)
    by_stem = GANQLearning(env, prior="examples/family_ClusteredLake", seed=0)
    np.testing.assert_array_equal(by_folder.q_table, by_stem.q_table)
