"""Maps: validation, generation, exact enumeration, splits."""

from pathlib import Path

import numpy as np
import pytest

from gan_transfer.envs import all_valid_maps, generate_map, is_valid_map, map_id, split_maps, validate_map

REFERENCE = Path(__file__).resolve().parents[2] / "shared" / "reference" / "thesis_maps_4x4.txt"


def test_enumeration_counts():
    assert len(all_valid_maps(2)) == 3
    assert len(all_valid_maps(3)) == 51
    maps = all_valid_maps(4)
    assert len(maps) == 3828
    assert len({map_id(m) for m in maps}) == 3828
    assert all(is_valid_map(m) for m in maps[::50])


@pytest.mark.slow
def test_enumeration_5x5_is_exact_on_a_sample():
    maps = all_valid_maps(5)
    assert len(maps) == 1_225_194
    ids = {map_id(m) for m in maps}
    rng = np.random.default_rng(0)
    # boards drawn uniformly: membership in the enumeration must equal validity
    for _ in range(300):
        cells = ["S"] + list(rng.choice(["F", "H"], 23)) + ["G"]
        rows = tuple("".join(cells[i * 5 : (i + 1) * 5]) for i in range(5))
        assert (map_id(rows) in ids) == is_valid_map(rows)


def test_enumeration_refuses_large_sizes():
    with pytest.raises(ValueError, match="enumerates sizes up to 5"):
        all_valid_maps(6)


@pytest.mark.skipif(not REFERENCE.exists(), reason="shared reference data not present")
def test_enumeration_against_the_thesis_list():
    theirs = REFERENCE.read_text().split()
    assert len(theirs) == 3828
    ours = {map_id(m) for m in all_valid_maps(4)}
    assert set(theirs) <= ours
    assert ours - set(theirs) == {"SHHFFFFFFHFFHHFG"}


def test_is_valid_map_is_iterative_on_large_maps():
    rows = ["S" + "F" * 63] + ["H" * 63 + "F" for _ in range(62)] + ["H" * 63 + "G"]
    assert is_valid_map(rows)
    blocked = ["S" + "F" * 63] + ["H" * 64] + ["F" * 63 + "G" for _ in range(62)]
    assert not is_valid_map(blocked)


def test_generate_map_is_seeded_and_valid():
    a = generate_map(4, 0.8, np.random.default_rng(3))
    b = generate_map(4, 0.8, np.random.default_rng(3))
    assert a == b and is_valid_map(a)
    assert a[0][0] == "S" and a[-1][-1] == "G"
    draws = {generate_map(6, 0.6, np.random.default_rng(s)) for s in range(20)}
    assert len(draws) > 10
    assert all(is_valid_map(m) for m in draws)


def test_thesis_schedule_raises_p_after_failures():
    # with p tiny the fixed schedule almost never finds a path; the thesis schedule climbs to 1
    rows = generate_map(8, 0.05, np.random.default_rng(0), schedule="thesis")
    assert is_valid_map(rows)
    assert generate_map(3, 1.0, 0, schedule="fixed") == ("SFF", "FFF", "FFG")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(size=1), "smallest supported size is 2"),
        (dict(size=4, p=0.0), r"must be in \(0, 1\]"),
        (dict(size=4, p=1.5), r"must be in \(0, 1\]"),
        (dict(size=4, schedule="linear"), "unknown schedule"),
    ],
)
def test_generate_map_rejects_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        generate_map(**kwargs)


@pytest.mark.parametrize(
    ("desc", "message"),
    [
        (["SFFF", "FHF", "FFFH", "HFFG"], "map row 1 has length 3, expected 4"),
        (["SFFF", "FXFH", "FFFH", "HFFG"], "unknown letters"),
        (["FFFF", "FHFH", "FFFH", "HFFG"], "0 S"),
        (["SFFS", "FHFH", "FFFH", "HFFG"], "2 S"),
        (["SFFF", "FHFH", "FFFH", "HFFF"], "0 G"),
        (["SFFF", "FHFH", "FFFG", "HFFG"], "2 G"),
        (["SHFF", "HFFF", "FFFF", "FFFG"], "no path"),
        (["S"], "smallest supported size is 2"),
        (["SFF", "FFG"], "only square maps"),
    ],
)
def test_validate_map_names_the_problem(desc, message):
    with pytest.raises(ValueError, match=message):
        validate_map(desc)
    assert not is_valid_map(desc)


def test_split_is_deterministic_disjoint_and_sized():
    maps = all_valid_maps(4)
    train, test = split_maps(maps, 0.2, seed=0)
    assert len(test) == 765 and len(train) == 3828 - 765
    assert not {map_id(m) for m in train} & {map_id(m) for m in test}
    again = split_maps(list(reversed(maps)) + maps[:10], 0.2, seed=0)
    assert again == (train, test)
    other = split_maps(maps, 0.2, seed=1)
    assert other[1] != test
    with pytest.raises(ValueError, match="test_fraction"):
        split_maps(maps, 1.0)


def test_fixed_schedule_gives_up_with_a_clear_error_instead_of_looping_forever(monkeypatch: pytest.MonkeyPatch) -> None:
    import gan_transfer.envs.maps as maps_module

    monkeypatch.setattr(maps_module, "MAX_FIXED_DRAWS", 50)
    with pytest.raises(ValueError, match="no valid 16x16 map in 50 draws with p=0.1"):
        maps_module.generate_map(16, 0.1, rng=0, schedule="fixed")
    assert maps_module.generate_map(4, 0.8, rng=0, schedule="fixed")[0][0] == "S"
