"""Task-family datasets: layouts, exact Q*, simulated knowledge masks; saved, reloaded and checked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gan_transfer.cli import main
from gan_transfer.dataset.family import build_family_dataset, load_family_dataset
from gan_transfer.families.exact import evaluate_greedy
from gan_transfer.families.loader import load_family_file
from gan_transfer.families.registry import get_family

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "clustered_lake.py"
#: knowledge code of each tile letter (MiniGrid: floor, wall, lava, goal; FrozenLake: frozen, hole, goal)
MINIGRID_CODES = {"S": 0, "F": 0, "W": 1, "L": 2, "G": 3}
LAKE_CODES = {"S": 0, "F": 0, "H": 1, "G": 2}


def _true_codes(layouts, table) -> np.ndarray:
    return np.array([[table[c] for c in "".join(x)] for x in layouts])


def test_a_minigrid_dataset_holds_its_layouts_exact_q_and_true_knowledge(tmp_path):
    family = get_family("LavaGapS5")  # unsplit: all of its 3 layouts
    ds = build_family_dataset(tmp_path / "gap", family, 5, masks_per_layout=6, test_fraction=0.34)
    assert ds.config["set"] == "all" and ds.n_layouts == 3 and len(ds.test_idx) == 1
    assert sorted(ds.layout_ids) == sorted("".join(x) for x in family.all_layouts(5))
    assert ds.q_tables.shape == (3, family.n_states(5), 3)
    np.testing.assert_array_equal(ds.greedy_success, 1.0)
    np.testing.assert_allclose(ds.greedy_return, ds.optimal_return)
    model = family.exact_model(ds.layouts)
    np.testing.assert_allclose(evaluate_greedy(model, ds.q_tables).returns, ds.greedy_return)
    truth = _true_codes(ds.layouts, MINIGRID_CODES)[ds.knowledge_layout]
    known = ds.knowledge != 4
    assert known.any(axis=1).all() and np.all(ds.knowledge[known] == truth[known])
    assert (known.sum(axis=1) > known.sum(axis=1).min()).any()  # masks of different explorations


def test_the_example_familys_dataset_and_its_rerun(tmp_path):
    family = load_family_file(f"{EXAMPLE}:ClusteredLake")
    ds = build_family_dataset(tmp_path / "lake", family, 4, 12, seed=3)
    assert ds.n_layouts == 12 and ds.layouts == family.layout_set(4, "train", 12)
    assert np.all(ds.greedy_return <= ds.optimal_return + 1e-12) and ds.greedy_success.mean() > 0.9
    truth = _true_codes(ds.layouts, LAKE_CODES)[ds.knowledge_layout]
    known = ds.knowledge != 3
    assert np.all(ds.knowledge[known] == truth[known])
    again = build_family_dataset(tmp_path / "lake", family, 4, 12, seed=3)  # the same config: found, not rebuilt
    assert again.meta == ds.meta
    other = build_family_dataset(tmp_path / "other", family, 4, 12, seed=3)
    assert other.meta["data_sha256"] == ds.meta["data_sha256"]  # same config, same bytes
    with pytest.raises(ValueError, match="another configuration"):
        build_family_dataset(tmp_path / "lake", family, 4, 12, seed=4)


def test_loading_checks_the_data_and_the_family(tmp_path):
    family = get_family("LavaGapS5")
    build_family_dataset(tmp_path / "gap", family, 5)
    with pytest.raises(ValueError, match="made for task family identity"):
        load_family_dataset(tmp_path / "gap", get_family("LavaGapS6"))
    data = tmp_path / "gap" / "dataset.npz"
    raw = bytearray(data.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    data.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="does not match"):
        load_family_dataset(tmp_path / "gap", family)


def test_bad_family_dataset_arguments(tmp_path):
    with pytest.raises(ValueError, match="n_layouts"):
        build_family_dataset(tmp_path / "a", get_family("LavaCrossingS9N2"), 9)
    with pytest.raises(ValueError, match="unsplit"):
        build_family_dataset(tmp_path / "b", get_family("LavaGapS5"), 5, n_layouts=2)
    with pytest.raises(ValueError, match="supports sizes"):
        build_family_dataset(tmp_path / "c", get_family("LavaGapS5"), 6)


def test_the_dataset_command_takes_a_family(tmp_path, capsys):
    assert main(["dataset", "--family", "LavaGapS6", "--out", str(tmp_path / "gap")]) == 0
    assert "task family LavaGapS6, 8 layouts of size 6" in capsys.readouterr().out
    assert load_family_dataset(tmp_path / "gap", get_family("LavaGapS6")).n_layouts == 8
    assert main(["dataset", "--family", f"{EXAMPLE}:ClusteredLake", "--size", "4", "--n-layouts", "5",
                 "--masks-per-layout", "1", "--out", str(tmp_path / "lake")]) == 0
    for argv, message in ((["--family", "Nope"], "unknown task family 'Nope'"),
                          (["--family", "LavaGapS6", "--n-maps", "3"], "takes --n-layouts"),
                          (["--n-layouts", "3"], "FrozenLake's dataset takes --n-maps")):
        assert main(["dataset", *argv, "--out", str(tmp_path / "x")]) == 2
        assert message in capsys.readouterr().err
