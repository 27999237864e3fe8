"""The console script's robustness: output paths checked before any work, damaged results recomputed, a dead
Ray address refused within a minute, bad JSON refused, no ANSI when piped, and rc 2 without a traceback for
every bad input (in-process through ``main``, and in a subprocess where a traceback could be printed)."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
import types
import warnings
from pathlib import Path

import numpy as np
import pytest

from gan_transfer import cli
from gan_transfer.cli import main
from gan_transfer.distributed import EXECUTORS, init_ray, parse_address, probe_address, resolve_executor
from gan_transfer.outputs import atomic_write, check_output_dir, check_output_file

REPO = Path(__file__).resolve().parents[1]
# the subcommands that write a folder, each with the least it needs to get to the output check; the input
# paths do not exist, so a refusal that names --out proves the check comes before any reading or work
WRITERS = {
    "dataset": ["dataset", "--size", "2", "--quiet"],
    "train-prior": ["train-prior", "--dataset", "missing-dataset", "--quiet"],
    "train-conditional-prior": ["train-conditional-prior", "--dataset", "missing-dataset", "--quiet"],
    "train-mixture-prior": ["train-mixture-prior", "--dataset", "missing-dataset"],
    "benchmark": ["benchmark", "--prior", "missing-prior", "--quiet"],
    "demo": ["demo", "--quiet"],
}
TINY_BENCH = ["--methods", "vanilla,vanilla_tuned", "--n-maps", "2", "--seeds", "2", "--timesteps", "1000", "--quiet"]


def run_main(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    """``main(argv)`` in this process: its exit status (argparse's SystemExit for a bad argument), stdout, stderr."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exit_info:
        rc = exit_info.code
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def run_subprocess(*argv: str, env: dict | None = None, cwd: Path | None = None,
                   timeout: float = 120) -> subprocess.CompletedProcess:
    full_env = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "gan_transfer.cli", *map(str, argv)], capture_output=True, text=True,
                          env=full_env, cwd=cwd, timeout=timeout)


def free_port() -> int:
    """A port on 127.0.0.1 that nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def prior_stem(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from gan_transfer.envs import all_valid_maps, map_id, split_maps
    from gan_transfer.prior import PolicyGAN

    train, test = split_maps(all_valid_maps(4), 0.2, 0)
    prior = PolicyGAN(size=4, seed=0)  # untrained: the command's plumbing, not the GAN, is under test
    prior.train_map_ids = [map_id(m) for m in train]
    prior.test_map_ids = [map_id(m) for m in test]
    prior.mean_table = np.full((16, 4), 0.1)
    stem = tmp_path_factory.mktemp("prior") / "prior"
    prior.save(stem)
    return stem


@pytest.fixture
def unwritable_dir(tmp_path: Path):
    """A folder this process cannot create files in: a read-only one, or (as root, whom permission bits do not
    stop) /proc, where no one can create a file."""
    if hasattr(os, "geteuid") and os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
    elif Path("/proc/self").is_dir():
        yield Path("/proc")
    else:
        pytest.skip("no folder that this user cannot write")


# ----------------------------------------------------------------------------- output paths


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_out_that_is_a_file_is_refused_before_any_work(command, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    rc, out, err = run_main(capsys, *WRITERS[command], "--out", blocker)
    assert rc == 2
    assert f"gan-transfer {command}: error:" in err and "exists and is not a folder" in err and str(blocker) in err
    rc, out, err = run_main(capsys, *WRITERS[command], "--out", blocker / "sub")
    assert rc == 2 and "is a file, not a folder" in err
    assert blocker.read_text() == "not a folder"


@pytest.mark.parametrize("command", sorted(WRITERS))
def test_unwritable_out_is_refused_before_any_work(command, unwritable_dir, capsys):
    rc, out, err = run_main(capsys, *WRITERS[command], "--out", unwritable_dir / "gan-transfer-test-out")
    assert rc == 2 and "is not writable" in err and str(unwritable_dir) in err


def test_verify_prior_json_path_is_checked_first(tmp_path, capsys):
    rc, _, err = run_main(capsys, "verify-prior", "--dataset", "missing-dataset", "--json", tmp_path)
    assert rc == 2 and "is a folder, not a file" in err
    (tmp_path / "f").write_text("x")
    rc, _, err = run_main(capsys, "verify-prior", "--dataset", "missing-dataset", "--json", tmp_path / "f" / "x.json")
    assert rc == 2 and "is a file, not a folder" in err


def test_output_checks_create_nothing(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_output_dir(target) == target
    assert not (tmp_path / "a").exists() and list(tmp_path.iterdir()) == []  # the probe file is gone too
    assert check_output_file(tmp_path / "x.json") == tmp_path / "x.json"
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="empty path"):
        check_output_dir("")


def test_atomic_write_leaves_no_partial_file(tmp_path):
    path = tmp_path / "result.npz"
    path.write_bytes(b"old")

    def dies_half_way(fh) -> None:
        fh.write(b"new, but only half")
        raise KeyboardInterrupt  # a kill in the middle of the write

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, dies_half_way)
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["result.npz"]
    atomic_write(path, lambda fh: fh.write(b"new"))
    assert path.read_bytes() == b"new" and oct(path.stat().st_mode & 0o777) == oct(0o644)


# ----------------------------------------------------------------------------- the benchmark's results folder


@pytest.mark.slow
def test_benchmark_resumes_recomputes_a_damaged_file_and_says_reused_only_when_true(prior_stem, tmp_path, capsys):
    out = tmp_path / "bench"
    rc, text, _ = run_main(capsys, "benchmark", "--prior", prior_stem, "--out", out, *TINY_BENCH)
    assert rc == 0 and "4 method x seed results computed)" in text and "reused" not in text  # a fresh folder
    victim = out / "runs" / "vanilla_tuned__seed0.npz"
    victim.write_bytes(victim.read_bytes()[:100])  # cut short, as by a crash of a non-atomic writer
    rc, text, err = run_main(capsys, "benchmark", "--prior", prior_stem, "--out", out, *TINY_BENCH)
    assert rc == 0
    assert f"gan-transfer benchmark: warning: result file {str(victim)!r} is damaged" in err and "recomputing" in err
    assert "1 method x seed results computed, reused 3 finished results" in text
    # another configuration's results in the folder are refused, never mixed
    rc, _, err = run_main(capsys, "benchmark", "--prior", prior_stem, "--out", out,
                          *[a if a != "1000" else "2000" for a in TINY_BENCH])
    assert rc == 2 and "another configuration" in err and "vanilla__seed0.npz" in err


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "garbage":
        path.write_bytes(b"\x00not a zip at all" * 10)
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "missing_array":
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files if k != "success"}
        np.savez(path.with_suffix(".tmp.npz"), **arrays)
        path.with_suffix(".tmp.npz").replace(path)
    elif how == "pickled":
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files}
        arrays["success"] = np.array([{"a": 1}], dtype=object)
        np.savez(path.with_suffix(".tmp.npz"), **arrays)
        path.with_suffix(".tmp.npz").replace(path)


@pytest.mark.parametrize("how", ["truncated", "garbage", "empty", "missing_array", "pickled"])
def test_damaged_result_is_named_and_recomputed(prior_stem, tmp_path, how):
    from gan_transfer.benchmark import PRESETS, run_benchmark
    from gan_transfer.benchmark.results import read_result

    kwargs = dict(prior=str(prior_stem), methods=("vanilla",), n_maps=2, seeds=2, timesteps=1000, progress=False,
                  report=False)
    first = run_benchmark(PRESETS["quick"], out=tmp_path, **kwargs)
    victim = tmp_path / "runs" / "vanilla__seed1.npz"
    before = read_result(victim)
    _damage(victim, how)
    with pytest.warns(RuntimeWarning, match=r"vanilla__seed1\.npz.*damaged.*recomputing"):
        again = run_benchmark(PRESETS["quick"], out=tmp_path, **kwargs)
    assert sorted(first.computed) == [("vanilla", 0), ("vanilla", 1)]
    assert again.computed == [("vanilla", 1)] and again.reused == [("vanilla", 0)]
    after = read_result(victim)
    np.testing.assert_array_equal(after["success"], before["success"])  # recomputed, the same numbers
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [  # no temporary file left; provenance beside
        "vanilla__seed0.npz", "vanilla__seed0.provenance.json", "vanilla__seed1.npz", "vanilla__seed1.provenance.json"]


def test_benchmark_out_that_is_a_file_in_a_subprocess(tmp_path):
    blocker = tmp_path / "results.txt"
    blocker.write_text("x")
    proc = run_subprocess("benchmark", "--out", blocker, "--quiet")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("usage: gan-transfer benchmark ") and all(line.startswith(" ") for line in lines[1:-1])
    assert lines[-1] == f"gan-transfer benchmark: error: benchmark results folder {str(blocker)!r} exists " \
                        "and is not a folder"


# ----------------------------------------------------------------------------- executors and Ray


def test_one_executor_vocabulary():
    from gan_transfer.benchmark import runner
    from gan_transfer.dataset import build

    assert EXECUTORS == build.EXECUTORS == runner.EXECUTORS == ("process", "ray")
    with pytest.warns(DeprecationWarning, match="'local' is deprecated"):
        assert resolve_executor("local", legacy_local=True) == "process"
    with pytest.raises(ValueError, match="unknown executor"):
        resolve_executor("local")
    with pytest.raises(ValueError, match="pass executor 'ray'"):
        resolve_executor("process", "127.0.0.1:6379")


def test_benchmark_api_accepts_local_as_deprecated_process(prior_stem, tmp_path):
    from gan_transfer.benchmark import PRESETS, run_benchmark

    with pytest.warns(DeprecationWarning, match="use 'process'"):
        res = run_benchmark(PRESETS["quick"], out=tmp_path, prior=str(prior_stem), executor="local",
                            methods=("vanilla",), n_maps=1, seeds=1, timesteps=1000, progress=False, report=False)
    assert res.computed == [("vanilla", 0)]
    assert json.loads((tmp_path / "config.json").read_text())["executor"] == "process"


@pytest.mark.parametrize("command", ["benchmark", "dataset"])
def test_both_commands_take_executor_and_address(command, tmp_path, capsys):
    base = [*WRITERS[command][:1], "--out", tmp_path / "o"]
    rc, _, err = run_main(capsys, *base, "--address", "127.0.0.1:6379")
    assert rc == 2 and "pass executor 'ray'" in err
    rc, _, err = run_main(capsys, *base, "--executor", "ray", "--address", "nohost")
    assert rc == 2 and "not HOST:PORT" in err
    assert main([*map(str, base), "--executor", "threads"]) == 2  # argparse's exit, returned
    assert "invalid choice: 'threads'" in capsys.readouterr().err


def test_cli_executor_local_is_a_deprecated_alias(tmp_path, capsys):
    rc, _, err = run_main(capsys, "benchmark", "--executor", "local", "--methods", "nope", "--out", tmp_path)
    assert rc == 2 and "--executor local is deprecated" in err and "unknown methods ['nope']" in err


@pytest.mark.slow
def test_dead_ray_address_fails_fast(tmp_path):
    port = free_port()
    t0 = time.perf_counter()
    proc = run_subprocess("benchmark", *TINY_BENCH, "--executor", "ray", "--address", f"127.0.0.1:{port}", "--out",
                          tmp_path / "o", timeout=60)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"no Ray cluster answers at '127.0.0.1:{port}'" in proc.stderr and "Connection refused" in proc.stderr
    assert elapsed < 30, elapsed  # the refusal is immediate; the budget is the interpreter's start


def test_dead_ray_address_fails_fast_for_the_dataset(tmp_path, capsys):
    port = free_port()
    t0 = time.perf_counter()
    rc, _, err = run_main(capsys, "dataset", "--size", "2", "--quiet", "--executor", "ray", "--address",
                          f"127.0.0.1:{port}", "--out", tmp_path / "o")
    assert rc == 2 and f"no Ray cluster answers at '127.0.0.1:{port}'" in err
    assert time.perf_counter() - t0 < 10


def test_ray_init_that_never_returns_is_cut_off(monkeypatch):
    """The port answers (a listening socket that says nothing) but ray.init hangs: the deadline ends it.
    A stand-in for ray records the call, so no Ray process is started and no other address is contacted."""
    release = threading.Event()
    calls = []

    def hanging_init(**kwargs) -> None:
        calls.append(kwargs)
        release.wait(30)

    fake_ray = types.SimpleNamespace(is_initialized=lambda: False, init=hanging_init)
    monkeypatch.setitem(sys.modules, "ray", fake_ray)
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        address = f"127.0.0.1:{server.getsockname()[1]}"
        t0 = time.perf_counter()
        try:
            with pytest.raises(ConnectionError, match=f"did not connect to '{address}' within 0.5 s"):
                init_ray(address, init_timeout=0.5)
        finally:
            release.set()
    assert time.perf_counter() - t0 < 5
    assert calls == [{"address": address, "include_dashboard": False}]


def test_ray_addresses_parse_and_dead_ones_are_refused():
    assert parse_address("127.0.0.1:6379") == ("127.0.0.1", 6379)
    assert parse_address("ray://head.example:10002") == ("head.example", 10002)
    assert parse_address("ray://head.example") == ("head.example", 10001)
    assert parse_address("[::1]:6379") == ("::1", 6379)
    assert parse_address("auto") is None and parse_address("local") is None
    for bad in ("nohost", "host:", "host:99999", ":6379", "a:b:c"):
        with pytest.raises(ValueError, match="not HOST:PORT"):
            parse_address(bad)
    port = free_port()
    with pytest.raises(ConnectionError, match="Connection refused"):
        probe_address(f"127.0.0.1:{port}", timeout=2)


def test_ray_address_from_the_environment_is_probed(monkeypatch, tmp_path):
    from gan_transfer.distributed import check_ray_address

    if "ray" in sys.modules and sys.modules["ray"].is_initialized():
        pytest.skip("Ray is initialised in this process: its cluster is used, no address is probed")
    port = free_port()
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}"):
        check_ray_address(None, timeout=2)


# ----------------------------------------------------------------------------- JSON inputs


@pytest.mark.parametrize("content, message", [("[" * 100_000 + "]" * 100_000, "nests JSON"),
                                              ('{"config": {"size": 4', "not valid JSON")])
def test_bad_dataset_description_is_refused(content, message, tmp_path, capsys):
    out = tmp_path / "ds"
    out.mkdir()
    (out / "dataset.json").write_text(content)
    (out / "dataset.npz").write_bytes(b"")
    rc, _, err = run_main(capsys, "dataset", "--size", "2", "--quiet", "--out", out)
    assert rc == 2 and message in err and str(out / "dataset.json") in err


def test_deeply_nested_prior_metadata_is_refused(prior_stem, tmp_path, capsys):
    for suffix in (".safetensors", ".json"):
        shutil.copy(prior_stem.with_suffix(suffix), tmp_path / f"nested{suffix}")
    (tmp_path / "nested.json").write_text('{"a": ' * 100_000 + "1" + "}" * 100_000)
    rc, _, err = run_main(capsys, "benchmark", "--prior", tmp_path / "nested", "--out", tmp_path / "o", *TINY_BENCH)
    assert rc == 2 and "nest" in err and err.startswith("usage: gan-transfer benchmark ")
    assert err.strip().splitlines()[-1].startswith("gan-transfer benchmark: error:")


# ----------------------------------------------------------------------------- every bad input: rc 2, one line


BAD_INPUTS = [
    ["info", "--size", "1"],
    ["info", "--map-seed", "-1"],
    ["dataset", "--size", "1"],
    ["dataset", "--episodes", "0"],
    ["dataset", "--workers", "0"],
    ["dataset", "--test-fraction", "1.5"],
    ["train-prior", "--dataset", "missing-dataset"],
    ["train-prior", "--dataset", "missing-dataset", "--threads", "0"],
    ["train-conditional-prior", "--dataset", "missing-dataset", "--name", "a/b"],
    ["train-mixture-prior", "--dataset", "missing-dataset", "--components", "0"],
    ["verify-prior", "--dataset", "missing-dataset"],
    ["benchmark", "--seeds", "0"],
    ["benchmark", "--n-maps", "0"],
    ["benchmark", "--timesteps", "999"],
    ["benchmark", "--prior", "missing-prior"],
    ["benchmark", "--torch-threads", "0"],
    ["benchmark", "--device", "no-such-device"],
    ["benchmark", "--mixture-prior", "missing-prior"],
    ["benchmark", "--cross-check", "-1"],
    ["benchmark", "--extra-prior", "no-equals-sign"],
    ["benchmark", "--extra-prior", "=path"],
    ["benchmark", "--methods", "nope"],
    ["benchmark", "--methods", "disc_pair"],
    ["benchmark", "--eval-every", "0"],
    ["benchmark", "--methods", "vanilla,cond_pull", "--conditional-prior", "missing-prior"],
    ["benchmark", "--methods", "vanilla,cond_pull", "--conditional-prior", "default"],
    ["benchmark", "--methods", "vanilla,mix_pair"],
    ["demo", "--tb-timesteps", "0"],
]


@pytest.mark.parametrize("argv", BAD_INPUTS, ids=[" ".join(a) for a in BAD_INPUTS])
def test_bad_input_is_one_error_line(argv, tmp_path, capsys):
    needs_out = argv[0] not in ("info", "verify-prior")
    rc, out, err = run_main(capsys, *argv, *(["--out", tmp_path / "o"] if needs_out else []))
    assert rc == 2
    lines = err.strip().splitlines()
    assert lines[-1].startswith(f"gan-transfer {argv[0]}: error: ") and len(lines[-1]) > 30, err


def test_user_errors_become_rc_2_and_interrupts_130(monkeypatch, capsys):
    def raises(error: BaseException):
        def command(args) -> int:
            raise error
        return command

    cases = [(RecursionError("maximum recursion depth exceeded"), 2, "nests too deeply"),
             (PermissionError(13, "Permission denied", "/some/file"), 2, "Permission denied: '/some/file'"),
             (NotADirectoryError(20, "Not a directory", "/x/y"), 2, "Not a directory: '/x/y'"),
             (ConnectionError("no Ray cluster answers"), 2, "no Ray cluster answers"),
             (KeyboardInterrupt(), 130, "interrupted; finished results are kept")]
    for error, code, message in cases:
        monkeypatch.setattr(cli, "_cmd_info", raises(error))
        rc, _, err = run_main(capsys, "info")
        assert rc == code and message in err, (error, err)


def test_warnings_are_one_line(monkeypatch, capsys):
    def warns(args) -> int:
        warnings.warn("something to know", RuntimeWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(cli, "_cmd_info", warns)
    rc, _, err = run_main(capsys, "info")
    assert rc == 0 and err == "gan-transfer info: warning: something to know\n"


# ----------------------------------------------------------------------------- colour


def test_info_piped_prints_no_ansi(capsys):
    rc, text, _ = run_main(capsys, "info")  # captured: stdout is not a terminal, as in a pipe
    assert rc == 0 and "\x1b" not in text and "\nSFFF\n" in text  # the 4x4 map of map_seed 0, start uncoloured


def test_colour_only_on_a_terminal(monkeypatch):
    class Terminal:
        def isatty(self) -> bool:
            return True

    red_s = "\x1b[41mS\x1b[0mFFF"
    monkeypatch.delenv("NO_COLOR", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    assert cli.plain(red_s, Terminal()) == red_s
    assert cli.plain(red_s, open(os.devnull, "w")) == "SFFF"
    monkeypatch.setenv("NO_COLOR", "1")
    assert cli.plain(red_s, Terminal()) == "SFFF"


# ----------------------------------------------------------------------------- good commands still work


def test_good_dataset_and_info_commands(tmp_path, capsys):
    rc, text, err = run_main(capsys, "dataset", "--size", "2", "--episodes", "20", "--restarts", "1", "--workers",
                             "1", "--quiet", "--out", tmp_path / "ds")
    assert rc == 0 and "3 maps" in text, err
    rc, text, _ = run_main(capsys, "info", "--size", "3", "--map-seed", "2")
    assert rc == 0 and "map_seed 2" in text and "\x1b" not in text
