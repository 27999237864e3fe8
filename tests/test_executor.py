"""The benchmark's executors: one process, a process pool and a local Ray cluster write the same run files, for a
FrozenLake preset and the families preset; a failed job is named by its row and seed, and finished results stay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gan_transfer.benchmark import families as fb
from gan_transfer.benchmark import run_benchmark
from gan_transfer.benchmark.executor import JobRunner, default_workers
from gan_transfer.distributed import JobFailed

#: a FrozenLake preset, tiny: prior-free, GAN-prior, search, conditional-prior and model-based rows
FROZEN = dict(methods=["vanilla", "l2_pair", "disc_pair", "search_gan", "cond_pull", "model_based"], n_maps=3,
              seeds=2, timesteps=1000, eval_every=500, report=False, progress=False)
#: the families preset, tiny: a MiniGrid family and the example family (written in a file: each worker runs it)
FAMILIES = dict(families=["LavaCrossingS9N2", fb.EXAMPLE_FAMILY], sizes=(9, 6), n_layouts=2, seeds=2, timesteps=300,
                rows=("vanilla", "model_based", "psrl"), report=False)


def _run_files(root: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every run file under ``root``, its arrays but the wall-clock ``seconds`` (a measurement, not a result)."""
    out = {}
    for path in sorted(root.rglob("runs/*.npz")):
        with np.load(path, allow_pickle=False) as z:
            out[str(path.relative_to(root))] = {k: z[k] for k in z.files if k != "seconds"}
    return out


def _both_presets(root: Path, executor: str | JobRunner) -> dict[str, dict[str, np.ndarray]]:
    run_benchmark("quick", out=root / "quick", executor=executor, **FROZEN)
    fb.run_families(out=root / "families", executor=executor, **FAMILIES)
    return _run_files(root)


def _assert_same(a: dict[str, dict[str, np.ndarray]], b: dict[str, dict[str, np.ndarray]]) -> None:
    assert sorted(a) == sorted(b) and len(a) == 2 * 6 + 2 * 2 * 3
    for name, arrays in a.items():
        assert sorted(arrays) == sorted(b[name]), name
        for key, value in arrays.items():
            nan = value.dtype.kind == "f"  # search rows have no online curve: NaN, the same NaN in both
            assert np.array_equal(value, b[name][key], equal_nan=nan), (name, key)


@pytest.fixture(scope="module")
def one_process(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, np.ndarray]]:
    runner = JobRunner("process", workers=1)
    return _both_presets(tmp_path_factory.mktemp("one"), runner)


def test_the_pool_writes_the_files_of_one_process(one_process, tmp_path: Path) -> None:
    runner = JobRunner("process", workers=2)
    try:
        pooled = _both_presets(tmp_path, runner)  # one pool of two workers serves both presets
    finally:
        runner.close()
    _assert_same(one_process, pooled)


def test_a_local_ray_cluster_writes_the_files_of_one_process(one_process, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'gan-transfer[distributed]')")
    if ray.is_initialized():
        pytest.skip("Ray is initialised in this process already: its cluster is not a fresh local one")
    runner = JobRunner("ray", workers=2)
    try:
        try:
            runner._run_ray([], lambda job, result: None)  # start the local cluster, or say why it cannot
        except Exception as err:  # noqa: BLE001 - any reason Ray cannot start here is the skip's reason
            pytest.skip(f"a local Ray cluster cannot start on this machine: {type(err).__name__}: {err}")
        rayed = _both_presets(tmp_path, runner)
    finally:
        runner.close()
    _assert_same(one_process, rayed)


def test_default_workers_are_the_cores_this_process_may_use(monkeypatch) -> None:
    import os

    from gan_transfer.benchmark import executor

    monkeypatch.undo()  # the suite's own default (one worker) off: the package's
    assert executor.default_workers() == len(os.sched_getaffinity(0))
    # the command line's default is a worker per core; the API's runs in the caller's process (a script without a
    # main guard would start the benchmark again in every spawned worker)
    assert executor.command_workers(None) == executor.default_workers() and executor.command_workers(3) == 3
    assert JobRunner("process").size == 1 and JobRunner("ray").size == executor.default_workers()
    assert JobRunner("process", workers=3).at_once(2) == 2 and JobRunner("process", workers=3).at_once(9) == 3
    assert default_workers() >= 1
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers"):
            JobRunner("process", workers=bad)
    with pytest.raises(ValueError, match="workers"):
        run_benchmark("quick", workers=0)


def test_a_failed_job_is_named_and_earlier_results_are_kept(tmp_path: Path, monkeypatch) -> None:
    real = fb.run_row

    def fails_on_seed_1(family, row, layouts, seeds, grid, progress=False):
        if list(seeds) == [1]:
            raise ValueError("planted failure")
        return real(family, row, layouts, seeds, grid, progress)

    monkeypatch.setattr(fb, "run_row", fails_on_seed_1)
    with pytest.raises(JobFailed, match=r"row 'vanilla' seed 1 \(LavaCrossingS9N2 9x9, .*planted failure") as err:
        fb.run_family("LavaCrossingS9N2", 9, 200, tmp_path, n_layouts=1, seeds=2, rows=("vanilla",), workers=1)
    assert err.value.saved == 1 and "1 finished results of this call are saved" in str(err.value)
    folder = fb.family_folder(tmp_path, fb.resolve_family("LavaCrossingS9N2"), 9)
    assert fb.result_path(folder, "vanilla", 0).is_file() and not fb.result_path(folder, "vanilla", 1).exists()
    monkeypatch.setattr(fb, "run_row", real)
    again = fb.run_family("LavaCrossingS9N2", 9, 200, tmp_path, n_layouts=1, seeds=2, rows=("vanilla",), workers=1)
    assert again.reused == [("vanilla", 0)] and again.computed == [("vanilla", 1)]


FAILING_FAMILY = '''
from gan_transfer.families.frozen_lake import FrozenLakeFamily


class FailingLake(FrozenLakeFamily):
    name = "FailingLake"

    def conditional_sampler(self, size):
        def sample(codes, rng):
            raise RuntimeError("this sampler always fails")
        return sample
'''


def test_a_job_failed_in_a_worker_is_named_and_the_others_are_saved(tmp_path: Path) -> None:
    source = tmp_path / "failing_lake.py"
    source.write_text(FAILING_FAMILY)
    family = fb.resolve_family(f"{source}:FailingLake")
    with pytest.raises(JobFailed, match=r"row 'psrl' seed [01] \(FailingLake 4x4, .*this sampler always fails") as err:
        fb.run_family(family, 4, 200, tmp_path / "out", n_layouts=2, seeds=2, rows=("vanilla", "psrl"), workers=2)
    assert "Traceback" in err.value.details  # the worker's own traceback, for the command line to print
    folder = fb.family_folder(tmp_path / "out", family, 4)
    assert all(fb.result_path(folder, "vanilla", s).is_file() for s in (0, 1))  # started before the failure
    assert not fb.result_path(folder, "psrl", 0).exists() and not fb.result_path(folder, "psrl", 1).exists()


def test_the_cli_takes_workers_and_ray_for_the_families_preset(tmp_path: Path, capsys) -> None:
    from gan_transfer.cli import main

    argv = ["benchmark", "--preset", "families", "--family", "LavaCrossingS9N2", "--n-maps", "1", "--seeds", "1",
            "--timesteps", "100", "--methods", "vanilla", "--quiet", "--out", str(tmp_path / "o")]
    assert main([*argv, "--workers", "1"]) == 0
    assert main([*argv, "--executor", "ray", "--address", "127.0.0.1:1"]) == 2
    assert "no Ray cluster answers at '127.0.0.1:1'" in capsys.readouterr().err
    assert main([*argv, "--address", "127.0.0.1:1"]) == 2
    assert "pass executor 'ray'" in capsys.readouterr().err
