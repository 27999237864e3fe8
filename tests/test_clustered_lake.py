"""The example family ``examples/clustered_lake.py``: its generator as specified, loaded from its file, checked."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from gan_transfer.envs.maps import generate_map
from gan_transfer.families.check import main as check_main
from gan_transfer.families.frozen_lake import FrozenLakeFamily
from gan_transfer.families.loader import load_family_file, resolve_family

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "clustered_lake.py"
SPEC = f"{EXAMPLE}:ClusteredLake"


@pytest.fixture(scope="module")
def family():
    return load_family_file(SPEC)


def hole_share(maps) -> float:
    return float(np.mean([("".join(m)).count("H") / len(m) ** 2 for m in maps]))


def mean_lake(maps) -> float:
    sizes = []
    for m in maps:
        labels, n = ndimage.label(np.array([list(r) for r in m]) == "H")
        sizes += np.bincount(labels.ravel())[1:].tolist()
    return float(np.mean(sizes))


def test_the_example_is_short_and_touches_no_package_file():
    assert len(EXAMPLE.read_text().splitlines()) <= 80
    tracked = subprocess.run(["git", "ls-files", "gan_transfer"], cwd=ROOT, capture_output=True, text=True).stdout
    assert "clustered" not in tracked


@pytest.mark.parametrize("size", [4, 6, 8])
def test_hole_share_matches_generate_maps_and_holes_come_in_lakes(family, size):
    draws = 1500
    lakes = [family.generate(size, [7, size, i]) for i in range(draws)]
    rng = np.random.default_rng([8, size])
    independent = [generate_map(size, rng=rng) for _ in range(draws)]
    assert abs(hole_share(lakes) - hole_share(independent)) < 0.005
    assert all(family.check_layout(m) == m for m in lakes[:100])  # valid: S and G connected
    assert mean_lake(lakes) > 1.3 * mean_lake(independent)


def test_the_family_runs_on_frozen_lakes_rules_with_its_own_sets(family):
    assert family.name == "ClusteredLake" and isinstance(family, FrozenLakeFamily)
    assert family.n_layouts(6) is None and family.is_split(6)
    # FrozenLake's independent-tiles sampler is not this family's prior: not inherited
    assert FrozenLakeFamily.conditional_sampler(family, 6) is None
    train = family.layout_set(6, "train", 30)
    assert train == family.layout_set(6, "train", 30) and len(set(train)) == 30
    test = family.layout_set(6, "test", 30, exclude=train)
    assert not set(train) & set(test)
    with pytest.raises(ValueError, match="supports sizes \\[4, 6, 8\\]"):
        family.generate(5, 0)


def test_loader_refuses_bad_specs(tmp_path):
    with pytest.raises(ValueError, match="FILE.py:NAME"):
        load_family_file(str(EXAMPLE))
    with pytest.raises(ValueError, match="not a Python file"):
        load_family_file(f"{tmp_path / 'nope.py'}:X")
    with pytest.raises(ValueError, match="defines no 'Lakes'"):
        load_family_file(f"{EXAMPLE}:Lakes")
    with pytest.raises(ValueError, match="not a TaskFamily"):
        load_family_file(f"{EXAMPLE}:HOLE_SHARE")
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('boom')\n")
    with pytest.raises(ValueError, match="running .* failed: RuntimeError: boom"):
        load_family_file(f"{broken}:X")
    assert resolve_family("FrozenLake").name == "FrozenLake"


def test_check_command_writes_its_summary(tmp_path, capsys):
    check_main(["--family", SPEC, "--size", "4", "--n", "20", "--out", str(tmp_path / "out")])
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["family"]["family"] == "ClusteredLake" and summary["split"]
    assert set(summary["sets"]) == {"train", "validation", "test"}
    assert 0.0 < summary["sets"]["test"]["optimal_success"] <= 1.0
    assert sum(summary["crosscheck_endings"].values()) == 45
    ids = json.loads((tmp_path / "out" / "layouts.json").read_text())
    assert len(set(ids["train"]) | set(ids["validation"]) | set(ids["test"])) == 60
    with pytest.raises(SystemExit):
        check_main(["--family", SPEC, "--size", "5"])
    assert "supports sizes" in capsys.readouterr().err


def test_the_example_runs_as_a_script():
    out = subprocess.run([sys.executable, str(EXAMPLE)], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.count("S") == 3 and out.stdout.count("G") == 3
