"""Every command-line error is argparse's usage line plus one error line naming the flag, exit status 2, raised
before any work and before anything is written; a checkpoint is never overwritten without ``--overwrite``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gan_transfer.cli import main

REPO = Path(__file__).resolve().parents[1]
OUT = "<out>"  # replaced by a fresh path under tmp_path in each case

# (subcommand and its least arguments, the bad arguments, the flag the error must name)
BAD = {
    "info": [
        (["--size", "1"], "--size"), (["--size", "3000"], "--size"), (["--size", "x"], "--size"),
        (["--map-seed", "-1"], "--map-seed"), (["--map-seed", "1.5"], "--map-seed"),
    ],
    "dataset": [
        (["--size", "1"], "--size"), (["--episodes", "0"], "--episodes"), (["--workers", "0"], "--workers"),
        (["--test-fraction", "1.5"], "--test-fraction"), (["--split-seed", "-1"], "--split-seed"),
        (["--learning-rate", "nan"], "--learning-rate"), (["--epsilon", "2"], "--epsilon"),
        (["--chunk-size", "0"], "--chunk-size"), (["--size", "64", "--n-maps", "10000"], "--n-maps"),
        (["--size", "5"], "--n-maps"),
        (["--seed", "1e100"], "--seed"),
    ],
    "train-prior": [
        (["--generator-hidden", "1e9"], "--generator-hidden"), (["--z-dim", "1e9"], "--z-dim"),
        (["--epochs", "0"], "--epochs"), (["--batch-size", "0"], "--batch-size"), (["--threads", "0"], "--threads"),
        (["--device", "bogus"], "--device"), (["--seed", "-1"], "--seed"),
    ],
    "verify-prior": [
        (["--samples", "1e9"], "--samples"), (["--samples", "0"], "--samples"), (["--seed", "-1"], "--seed"),
        (["--prior", ""], "--prior"), (["--samples", "ten"], "--samples"),
    ],
    "benchmark": [
        (["--methods", ""], "--methods"), (["--methods", "vanilla,,vanilla_tuned"], "--methods"),
        (["--seeds", "0"], "--seeds"), (["--n-maps", "0"], "--n-maps"), (["--timesteps", "x"], "--timesteps"),
        (["--torch-threads", "-1"], "--torch-threads"), (["--device", "bogus"], "--device"),
        (["--cross-check", "-1"], "--cross-check"), (["--eval-every", "0"], "--eval-every"),
        (["--sizes", "1"], "--sizes"), (["--sizes", "4,4"], "--sizes"),
        (["--timesteps", "1000000000", "--eval-every", "1"], "--eval-every"),
    ],
    "demo": [
        (["--tb-timesteps", "0"], "--tb-timesteps"), (["--tb-timesteps", "-5"], "--tb-timesteps"),
        (["--tb-timesteps", "1.5"], "--tb-timesteps"), (["--tb-timesteps", "nan"], "--tb-timesteps"),
        (["--out", ""], "--out"),
    ],
    "train-conditional-prior": [
        (["--learning-rate", "0"], "--learning-rate"), (["--l1-weight", "nan"], "--l1-weight"),
        (["--val-fraction", "1"], "--val-fraction"), (["--masks-per-map", "0"], "--masks-per-map"),
        (["--name", "a/b"], "--name"), (["--device", "bogus"], "--device"), (["--epochs", "0"], "--epochs"),
        (["--masks-per-map", "1e9"], "--masks-per-map"),
    ],
    "train-any-size-prior": [
        (["--steps", "0"], "--steps"), (["--batch-size", "0"], "--batch-size"), (["--l1-weight", "nan"], "--l1-weight"),
        (["--device", "bogus"], "--device"), (["--seed", "-1"], "--seed"), (["--max-seconds", "-1"], "--max-seconds"),
        (["--max-seconds", "0"], "--max-seconds"), (["--max-seconds", "nan"], "--max-seconds"),
        (["--torch-threads", "-1"], "--torch-threads"), (["--masks-per-map", "1e9"], "--masks-per-map"),
        (["--sizes", "4,x"], "--sizes"), (["--sizes", ""], "--sizes"), (["--n-maps", "100000"], "--n-maps"),
    ],
    "train-family-prior": [
        (["--epochs", "0"], "--epochs"), (["--widths", "0"], "--widths"), (["--n-train", "0"], "--n-train"),
        (["--masks-per-layout", "1e9"], "--masks-per-layout"), (["--seed", "-1"], "--seed"),
        (["--sizes", "100"], "--sizes"), (["--n-train", "100000", "--masks-per-layout", "1000"], "--n-train"),
    ],
    "check-family": [
        (["--n", "0"], "--n"), (["--n", "x"], "--n"), (["--seed", "-1"], "--seed"), (["--seed", "1e12"], "--seed"),
        (["--size", "1"], "--size"), (["--size", "x"], "--size"),
    ],
    "train-mixture-prior": [
        (["--components", "1e6"], "--components"), (["--components", "0"], "--components"),
        (["--reg-covar", "0"], "--reg-covar"), (["--max-iter", "0"], "--max-iter"), (["--n-init", "0"], "--n-init"),
        (["--seed", "-1"], "--seed"),
    ],
    "tune": [
        (["--timesteps", "0"], "--timesteps"), (["--seeds", "0"], "--seeds"),
        (["--learning-rate", "0"], "--learning-rate"), (["--epochs", "0"], "--epochs"),
        (["--val-fraction", "2"], "--val-fraction"), (["--name", "a/b"], "--name"),
        (["--generator-hidden", "0"], "--generator-hidden"),
    ],
    "tune-baselines": [
        (["--sizes", "1"], "--sizes"), (["--sizes", ""], "--sizes"), (["--n-maps", "0"], "--n-maps"),
        (["--seeds", "0"], "--seeds"), (["--budget", "-1"], "--budget"),
        (["--prior-4x4", "missing-prior"], "missing-prior"), (["--prior-4x4", "default"], "--prior-4x4"),
    ],
}
# what each subcommand needs besides the bad arguments; OUT is where it would write
BASE = {
    "info": [],
    "dataset": ["--quiet", "--out", OUT],
    "train-prior": ["--dataset", "missing-dataset", "--quiet", "--out", OUT],
    "verify-prior": ["--dataset", "missing-dataset", "--json", OUT],
    "benchmark": ["--quiet", "--out", OUT],
    "demo": ["--quiet", "--out", OUT],
    "train-conditional-prior": ["--dataset", "missing-dataset", "--quiet", "--out", OUT],
    "train-any-size-prior": ["--out", OUT],
    "train-mixture-prior": ["--dataset", "missing-dataset", "--out", OUT],
    "train-family-prior": ["--family", "LavaCrossingS9N2", "--out", OUT],
    "check-family": ["--family", "LavaGapS5", "--out", OUT],
    "tune": ["--dataset", "missing-dataset", "--quiet", "--work", OUT],
    "tune-baselines": ["--quiet", "--work", OUT, "--record", f"{OUT}.json"],
}
CASES = [(command, bad, flag) for command, cases in BAD.items() for bad, flag in cases]


def assert_usage_error(err: str, command: str, flag: str) -> None:
    """argparse's usage line (wrapped), then exactly one ``gan-transfer <command>: error:`` line naming ``flag``."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert lines[0].startswith(f"usage: gan-transfer {command} "), err
    assert all(line.startswith(" ") for line in lines[1:-1]), err  # the usage's continuation lines only
    assert lines[-1].startswith(f"gan-transfer {command}: error: ") and flag in lines[-1], err
    assert sum("error:" in line for line in lines) == 1, err


def test_every_subcommand_has_at_least_five_bad_cases() -> None:
    import argparse

    from gan_transfer.cli import build_parser

    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(BAD) == set(action.choices) == set(BASE)
    assert all(len(cases) >= 5 for cases in BAD.values())


@pytest.mark.parametrize("command, bad, flag", CASES, ids=[f"{c} {' '.join(b)}" for c, b, _ in CASES])
def test_bad_argument_is_usage_and_one_error_line(command, bad, flag, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    argv = [command, *bad, *(a.replace(OUT, str(out)) for a in BASE[command])]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert_usage_error(err, command, flag)
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize("argv, flag", [
    (["train-any-size-prior", "--steps", "0"], "--steps"),
    (["train-any-size-prior", "--torch-threads", "-1"], "--torch-threads"),
    (["train-any-size-prior", "--n-maps", "100000"], "--n-maps"),
    (["dataset", "--split-seed", "-1", "--quiet"], "--split-seed"),
    (["tune-baselines", "--prior-4x4", "missing-prior", "--quiet"], "missing-prior"),
])
def test_bad_argument_in_a_subprocess(argv, flag, tmp_path) -> None:
    out = tmp_path / "out"
    extra = ["--out", str(out)] if argv[0] != "tune-baselines" else ["--work", str(out), "--record", f"{out}.json"]
    proc = subprocess.run([sys.executable, "-m", "gan_transfer.cli", *argv, *extra], capture_output=True, text=True,
                          cwd=REPO, timeout=120, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 2 and proc.stdout == ""
    assert_usage_error(proc.stderr, argv[0], flag)
    assert list(tmp_path.iterdir()) == []


def test_the_valid_map_counts_are_the_enumerations() -> None:
    from gan_transfer.cli import VALID_MAPS
    from gan_transfer.envs.maps import MAX_ENUMERATION_SIZE, all_valid_maps

    assert max(VALID_MAPS) == MAX_ENUMERATION_SIZE
    for size in (2, 3, 4):  # 5x5 (2**25 candidate maps) takes minutes; its count is the documented 1,225,194
        assert len(all_valid_maps(size)) == VALID_MAPS[size]


def test_the_standalone_trainer_reports_errors_the_same_way(tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "gan_transfer.prior.grid_train", "--out", str(tmp_path / "p"),
                           "--batch-size", "0"], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("usage: python -m gan_transfer.prior.grid_train ")
    assert lines[-1].startswith("python -m gan_transfer.prior.grid_train: error: argument --batch-size: ")


@pytest.mark.parametrize("stem", ["any.v1", "any", "prior.2024.final"])
def test_the_any_size_trainer_never_overwrites_a_checkpoint_it_would_write(stem, tmp_path, capsys) -> None:
    """The files checked are the files the save writes (``any.v1`` -> ``any.v1.safetensors``, never
    ``any.safetensors``); an existing one is refused before any work, kept unchanged."""
    from gan_transfer.prior.checkpoint import checkpoint_paths
    from gan_transfer.prior.grid_train import check_out

    tensors, meta = checkpoint_paths(tmp_path / stem)
    assert check_out(tmp_path / stem) == (tensors, meta) and tensors.name == f"{stem}.safetensors"
    for existing in (tensors, meta):
        existing.write_bytes(b"precious")
        rc = main(["train-any-size-prior", "--out", str(tmp_path / stem), "--steps", "1"])
        err = capsys.readouterr().err
        assert rc == 2
        assert_usage_error(err, "train-any-size-prior", "--overwrite")
        assert repr(str(existing)) in err
        assert existing.read_bytes() == b"precious"
        existing.unlink()
    assert list(tmp_path.iterdir()) == []
    assert check_out(tmp_path / stem, overwrite=True) == (tensors, meta)


def test_prior_training_commands_refuse_an_existing_checkpoint_before_training(tmp_path, capsys) -> None:
    from gan_transfer.cli import _check_checkpoint

    target = tmp_path / "x.safetensors"
    target.write_bytes(b"keep")
    with pytest.raises(ValueError, match="exists; pass --overwrite"):
        _check_checkpoint([target], overwrite=False)
    _check_checkpoint([target], overwrite=True)  # allowed, nothing written by the check
    assert target.read_bytes() == b"keep" and [p.name for p in tmp_path.iterdir()] == ["x.safetensors"]


def test_verify_prior_json_is_not_overwritten_without_the_flag(tmp_path, capsys) -> None:
    existing = tmp_path / "figures.json"
    existing.write_text("{}")
    rc = main(["verify-prior", "--dataset", "missing-dataset", "--json", str(existing)])
    err = capsys.readouterr().err
    assert rc == 2 and "--overwrite" in err and existing.read_text() == "{}"
    rc = main(["verify-prior", "--dataset", "missing-dataset", "--json", str(existing), "--overwrite"])
    assert rc == 2 and "missing-dataset" in capsys.readouterr().err  # past the check, to the (missing) dataset


def test_tune_baselines_loads_its_prior_4x4(tmp_path, capsys) -> None:
    """--prior-4x4 is opened as a checkpoint (it was passed on as a string and crashed)."""
    rc = main(["tune-baselines", "--prior-4x4", "default", "--quiet", "--work", str(tmp_path / "w"), "--record",
               str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "must be a conditional prior" in err and "AttributeError" not in err


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "3x3"
    assert main(["dataset", "--size", "3", "--solver", "value-iteration", "--quiet", "--workers", "1",
                 "--out", str(out)]) == 0
    return out


def test_tune_refuses_a_record_of_another_search_before_any_work(small_dataset, tmp_path, capsys) -> None:
    import json

    from gan_transfer.benchmark.tune import PriorTraining, _check_same_search, _data_hash, parse_grid
    from gan_transfer.dataset import load_dataset

    record = tmp_path / "record.json"
    record.write_text(json.dumps({"grid": {"l1_weight": [1.0]}, "budget": {"timesteps": 5}}))
    argv = ["tune", "--dataset", str(small_dataset), "--record", str(record), "--work", str(tmp_path / "w"), "--quiet"]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert_usage_error(err, "tune", "--overwrite")
    assert "holds another search" in err and str(record) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.json"]  # nothing trained, nothing written
    # the same search's record (a rerun) passes the check
    ds, grid, training = load_dataset(small_dataset), parse_grid(None), PriorTraining()
    same = {"grid": {k: list(v) for k, v in grid.items()}, "training": training.as_dict(),
            "budget": {"timesteps": 20_000, "eval_every": 1000, "seeds": [0, 1]},
            "dataset": {"data_sha256": _data_hash(ds)}}
    record.write_text(json.dumps(same))
    _check_same_search(record, grid, training, 20_000, 1000, 2, ds)
    with pytest.raises(ValueError, match="its seeds differ"):
        _check_same_search(record, grid, training, 20_000, 1000, 3, ds)
