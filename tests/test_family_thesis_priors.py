"""The thesis's priors on a task family on FrozenLake's grid: the dataset, the train-* commands' ``--family``, the
family identity a prior records, the refusals, and the thesis's rows in the families preset on a small run."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from gan_transfer.benchmark.families import resolve_family
from gan_transfer.cli import main
from gan_transfer.dataset import build_dataset, load_dataset
from gan_transfer.families.lake_grid import HELD_OUT, check_lake_grid, identity, train_layouts
from gan_transfer.families.registry import get_family

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "clustered_lake.py"
LAKE = f"{EXAMPLE}:ClusteredLake"
#: a tiny Q-learning build: seconds
TINY = ["--episodes", "20", "--restarts", "1", "--workers", "1", "--quiet"]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def lake():
    return resolve_family(LAKE)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A 4x4 ClusteredLake dataset and the three dataset priors trained on it through the CLI."""
    root = tmp_path_factory.mktemp("lake")
    assert main(["dataset", "--family", LAKE, "--size", "4", "--n-maps", "12", *TINY, "--out", str(root / "ds")]) == 0
    ds = str(root / "ds")
    assert main(["train-prior", "--dataset", ds, "--family", LAKE, "--epochs", "2", "--no-tensorboard", "--quiet",
                 "--out", str(root / "gan")]) == 0
    assert main(["train-conditional-prior", "--dataset", ds, "--family", LAKE, "--epochs", "1", "--masks-per-map",
                 "2", "--quiet", "--out", str(root / "cond")]) == 0
    assert main(["train-mixture-prior", "--dataset", ds, "--family", LAKE, "--components", "1", "--max-iter", "3",
                 "--out", str(root / "mix")]) == 0
    return root


@pytest.mark.slow  # builds the module's dataset and its three priors (about 15 s on a loaded machine)
def test_a_family_dataset_holds_its_training_layouts_and_records_the_family(built, lake):
    ds = load_dataset(built / "ds")
    assert ds.family == identity(lake) and ds.family["family"] == "ClusteredLake"
    assert ds.config["maps"]["source"] == "family" and ds.config["maps"]["excluded_test_layouts"] == HELD_OUT
    assert ds.map_ids == ["".join(m) for m in train_layouts(lake, 4, 12)]  # the family's train set, in seed order
    held_out = {lake.canonical_id(m) for m in lake.layout_set(4, "test", HELD_OUT)}
    assert not held_out & {lake.canonical_id(m) for m in ds.maps}  # nor a transpose of one
    assert ds.q_tables.shape == (12, 16, 4) and len(ds.train_idx) + len(ds.test_idx) == 12


@pytest.mark.slow  # the module's dataset and priors: seconds each, more on a loaded machine
def test_each_prior_records_the_family_and_is_refused_elsewhere(built, lake):
    from gan_transfer.benchmark.priors import load_slot

    stems = {"gan": built / "gan" / "policy_gan_4x4", "conditional": built / "cond" / "conditional_4x4",
             "mixture": built / "mix" / "mixture_4x4"}
    kinds = {"gan": "unconditional", "conditional": "conditional", "mixture": "mixture"}
    for slot, stem in stems.items():
        meta = json.loads(Path(f"{stem}.json").read_text())
        assert meta["dataset"]["family"] == identity(lake), slot
        assert f"--family {LAKE}" in meta["training"]["command"], slot
        assert load_slot(str(stem), slot, kinds[slot], family=lake).family == identity(lake)
        with pytest.raises(ValueError, match="made on task family 'ClusteredLake', not on FrozenLake's maps"):
            load_slot(str(stem), slot, kinds[slot])  # the FrozenLake benchmark's slot
    import gymnasium as gym

    from gan_transfer import GANQLearning

    with pytest.raises(ValueError, match="made on task family 'ClusteredLake', not on FrozenLake's maps"):
        GANQLearning(gym.make("RandomisedFrozenLake-v0", size=4), prior=str(stems["gan"]))
    shipped = load_slot("default", "gan", "unconditional")  # FrozenLake's priors record no family, as ever
    assert shipped.family is None and "family" not in shipped.dataset_info
    with pytest.raises(ValueError, match="made on FrozenLake's maps .*, not on task family 'ClusteredLake'"):
        shipped.check_trained_family(lake)


@pytest.mark.slow  # the module's dataset and priors: seconds each, more on a loaded machine
def test_train_commands_check_the_dataset_family(built, tmp_path, capsys):
    ds = str(built / "ds")
    for command in (["train-prior", "--no-tensorboard"], ["train-conditional-prior"], ["train-mixture-prior"]):
        assert main([*command, "--dataset", ds, "--family", "FrozenLake", "--out", str(tmp_path / "x")]) == 2
        assert "was made on task family 'ClusteredLake', not on FrozenLake's maps" in capsys.readouterr().err
    assert main(["verify-prior", "--dataset", ds, "--prior", "default", "--samples", "2"]) == 2
    assert "made on FrozenLake's maps" in capsys.readouterr().err
    assert "tune searches on FrozenLake's validation maps" in main_err(["tune", "--dataset", ds], capsys)
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_a_family_off_the_grid_is_refused_before_any_work(tmp_path, capsys):
    missing = str(tmp_path / "no_dataset")  # never read: the family is refused first
    cases = [
        ["dataset", "--family", "LavaGapS6", "--n-maps", "3", "--out", str(tmp_path / "d")],
        ["train-prior", "--dataset", missing, "--family", "LavaGapS6", "--out", str(tmp_path / "p")],
        ["train-conditional-prior", "--dataset", missing, "--family", "LavaGapS6", "--out", str(tmp_path / "p")],
        ["train-mixture-prior", "--dataset", missing, "--family", "LavaGapS6", "--out", str(tmp_path / "p")],
        ["train-any-size-prior", "--family", "LavaGapS6", "--sizes", "6", "--out", str(tmp_path / "p" / "any")],
        ["benchmark", "--preset", "families", "--family", "LavaGapS6", "--methods", "cond_pull", "--out",
         str(tmp_path / "b")],
    ]
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "has 3 actions and 144 states at size 6 (4 per cell)" in err, argv
        assert "N_ACTIONS = 4 and n_states = size**2" in err, argv
    assert "takes --n-layouts" in main_err(["dataset", "--family", "LavaGapS6", "--n-maps", "3", "--out",
                                            str(tmp_path / "d")], capsys)
    assert not any(tmp_path.iterdir())


def main_err(argv, capsys) -> str:
    assert main(argv) == 2
    return capsys.readouterr().err


def test_a_family_with_rules_of_its_own_is_refused():
    from gan_transfer.families.minigrid import MiniGridFamily

    with pytest.raises(ValueError, match="3 actions"):
        check_lake_grid(MiniGridFamily("LavaGapS5"), 5, "--family")
    assert check_lake_grid(get_family("FrozenLake"), 6, "--family") == 6
    with pytest.raises(ValueError, match="slip model"):
        check_lake_grid(get_family("FrozenLake", is_slippery=False), 4, "--family")


def test_frozen_lake_named_explicitly_builds_todays_dataset_bit_for_bit(tmp_path):
    base = ["dataset", "--size", "3", *TINY]
    assert main([*base, "--out", str(tmp_path / "today")]) == 0
    assert main([*base, "--family", "FrozenLake", "--out", str(tmp_path / "named")]) == 0
    build_dataset(tmp_path / "api", size=3, episodes=20, restarts=1, workers=1, progress=False,
                  family=get_family("FrozenLake"))
    today = sha256(tmp_path / "today" / "dataset.npz")
    assert sha256(tmp_path / "named" / "dataset.npz") == today == sha256(tmp_path / "api" / "dataset.npz")
    assert load_dataset(tmp_path / "named").family is None
    assert json.loads((tmp_path / "named" / "dataset.json").read_text())["config"] == \
        json.loads((tmp_path / "today" / "dataset.json").read_text())["config"]


def test_family_dataset_options_refused(tmp_path, capsys):
    out = ["--out", str(tmp_path / "d")]
    for argv, message in ((["--family", LAKE, "--n-maps", "3"], "supports sizes [4, 6, 8]: pass --size"),
                          (["--family", LAKE, "--size", "4", "--n-maps", "3", "--p", "0.5"], "--p draws FrozenLake's"),
                          (["--family", LAKE, "--size", "4", "--n-maps", "3", "--map-seed", "2"], "--map-seed"),
                          (["--family", LAKE, "--size", "4", "--n-maps", "3", "--n-layouts", "3"], "--n-layouts")):
        assert message in main_err(["dataset", *argv, *out], capsys), argv
    with pytest.raises(ValueError, match="give n_maps"):
        build_dataset(tmp_path / "api", size=4, family=resolve_family(LAKE), progress=False)


@pytest.mark.slow  # three small training sets: about 7 s on a loaded machine
def test_the_any_size_training_set_takes_the_family_layouts(lake):
    from gan_transfer.prior.grid_data import build_training_set
    from gan_transfer.prior.grid_train import command_line

    data = build_training_set(sizes=(4, 6), n_maps=3, masks_per_map=1, check_maps=2, family=lake)
    assert data.info()["family"] == identity(lake)
    assert data.ids("train") == {n: ["".join(m) for m in train_layouts(lake, n, 3)] for n in (4, 6)}
    assert data.held_out == {"val": {}, "test": {}}
    today = build_training_set(sizes=(5,), n_maps=2, masks_per_map=1, check_maps=1)
    named = build_training_set(sizes=(5,), n_maps=2, masks_per_map=1, check_maps=1, family=get_family("FrozenLake"))
    assert "family" not in today.info() and named.ids("train") == today.ids("train")
    assert np.array_equal(named.tables[5], today.tables[5]) and np.array_equal(named.masks[5], today.masks[5])
    import argparse

    from gan_transfer.prior import grid_train

    parser = argparse.ArgumentParser()
    grid_train.add_arguments(parser)
    plain = command_line(parser.parse_args(["--out", "p"]), "gan-transfer train-any-size-prior")
    assert command_line(parser.parse_args(["--out", "p", "--family", "FrozenLake"]), "x").endswith(
        plain.removeprefix("gan-transfer train-any-size-prior"))
    assert command_line(parser.parse_args(["--out", "p", "--family", LAKE]), "x").endswith(f"--family {LAKE}")


@pytest.mark.slow  # the module's dataset and priors: seconds each, more on a loaded machine
def test_thesis_rows_run_in_the_families_preset_with_the_family_priors(built, lake, tmp_path, capsys):
    from gan_transfer.benchmark import families as fb

    priors = {"gan": str(built / "gan" / "policy_gan_4x4"), "conditional": str(built / "cond" / "conditional_4x4")}
    rows = ("vanilla", "disc_pair", "cond_pull")
    (run,) = fb.run_families(out=tmp_path, families=[LAKE], sizes=[4], n_layouts=2, seeds=1, timesteps=200,
                             rows=rows, priors=priors, report=False)
    assert sorted(run.computed) == sorted((r, 0) for r in rows)
    config = json.loads((run.folder / "config.json").read_text())
    assert config["rows"]["disc_pair"]["settings"]["prior_id"] and "prior_id" not in config["rows"]["vanilla"]
    for name in ("disc_pair", "cond_pull"):
        res = fb.read_row_result(fb.result_path(run.folder, name, 0))
        assert res["success"].shape == (2, len(run.grid)) and 0 <= res["success"].min() <= res["success"].max() <= 1
    again = fb.run_family(LAKE, 4, 200, tmp_path, n_layouts=2, seeds=1, rows=rows, priors=priors)
    assert again.computed == [] and len(again.reused) == 3
    # on the command line, the rows' priors by their flags; FrozenLake's shipped prior is refused, naming its flag
    bench = ["benchmark", "--preset", "families", "--family", LAKE, "--sizes", "4", "--n-maps", "2", "--seeds", "1",
             "--timesteps", "200", "--quiet", "--out", str(tmp_path)]
    assert main([*bench, "--methods", "vanilla,disc_pair", "--prior", priors["gan"]]) == 0
    assert "disc_pair" in capsys.readouterr().out
    err = main_err([*bench, "--methods", "disc_pair"], capsys)
    assert "row 'disc_pair'" in err and "--prior 'default'" in err and "made on FrozenLake's maps" in err
    assert "--mixture-prior" in main_err([*bench, "--methods", "mix_pair"], capsys)
    assert "--prior does not apply" in main_err([*bench, "--methods", "vanilla", "--prior", priors["gan"]], capsys)
    assert "unknown families rows ['search_gan']" in main_err([*bench, "--methods", "search_gan"], capsys)


def test_a_prior_trained_on_a_held_out_layout_is_refused(lake, tmp_path):
    from gan_transfer.benchmark import families as fb
    from gan_transfer.prior import PolicyGAN

    test_ids = ["".join(m) for m in fb.held_out_layouts(lake, 4, 2)]
    train_ids = [test_ids[0], "".join(train_layouts(lake, 4, 1)[0])]
    prior = PolicyGAN(size=4, generator_hidden=[8], discriminator_hidden=[8], z_dim=2)
    prior.fit(np.random.default_rng(0).random((2, 16, 4)), epochs=1, train_map_ids=train_ids, progress_bar=False)
    prior.dataset_info["family"] = identity(lake)
    prior.save(tmp_path / "leaky")
    with pytest.raises(ValueError, match="row 'disc_pair': 1 of the 2 test maps were in the prior's training set"):
        fb.run_family(lake, 4, 200, tmp_path / "out", n_layouts=2, seeds=1, rows=("disc_pair",),
                      priors={"gan": str(tmp_path / "leaky")})
    assert not (tmp_path / "out").exists()


def test_an_unsplit_family_gives_its_distinct_layouts(tmp_path):
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    few = [("SFF", "FFF", "FFG"), ("SFF", "FHF", "FFG"), ("SHF", "FFF", "FFG"), ("SFF", "FFH", "FFG"),
           ("SFH", "FFF", "FFG")]

    class FewLakes(FrozenLakeFamily):  # five 3x3 maps, distinct up to transposition: unsplit
        name = "FewLakes"
        sizes = (3,)

        def generate(self, size, seed):
            return few[int(np.random.default_rng(seed).integers(len(few)))]

        def n_layouts(self, size):
            return len(few)

    family = FewLakes()
    ds = build_dataset(tmp_path / "few", size=3, n_maps=4, episodes=5, restarts=1, workers=1, progress=False,
                       family=family)
    assert ds.config["maps"]["set"] == "all" and ds.map_ids == ["".join(m) for m in family.all_layouts(3)[:4]]
    with pytest.raises(ValueError, match="has 5 distinct layouts at size 3; n_maps is 6"):
        build_dataset(tmp_path / "six", size=3, n_maps=6, progress=False, family=family)
    with pytest.raises(ValueError, match="unsplit at size 3"):
        train_layouts(family, 3, 2)  # the any-size prior's layouts: none would be held out
