"""The families commands' inputs: no file but one named on the command line runs, every size bounded by its memory,
every bad flag, value or family file an argparse-clear error (rc 2, one line, no traceback) before any work, fast.

Each case is an in-process ``main([...])`` (the commands' imports are warm after the first); a few cold
subprocesses check that the errors come before torch is imported.
"""

from __future__ import annotations

import hashlib
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_checks import unclear_error

from gan_transfer.cli import main

REPO = Path(__file__).resolve().parents[1]

#: bad family files: (file stem, source, the message the error must hold); ``MARK`` is the marker path
FAMILY_FILES = {
    "syntax": ("def (:\n", "running"),
    "raises": ("raise RuntimeError('boom')\n", "boom"),
    "exits": ("import sys\nsys.exit(3)\n", "SystemExit"),
    "missing": ("X = 1\n", "defines no 'Fam'"),
    "notfamily": ("Fam = 42\n", "not a TaskFamily"),
    "needsargs": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                  "class Fam(FrozenLakeFamily):\n    name = 'NeedsArgs'\n"
                  "    def __init__(self, x):\n        super().__init__()\n", "built with no arguments"),
    "initraises": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                   "class Fam(FrozenLakeFamily):\n    name = 'InitRaises'\n"
                   "    def __init__(self):\n        raise KeyError('no')\n", "KeyError"),
    "nameraises": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                   "class Fam(FrozenLakeFamily):\n    @property\n"
                   "    def name(self):\n        raise RuntimeError('n')\n",
                   "reading its name"),
    "escape": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
               "class Fam(FrozenLakeFamily):\n    name = '../../../x'\n", "not safe in a path"),
    "slash": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
              "class Fam(FrozenLakeFamily):\n    name = 'a/b'\n", "not safe in a path"),
    "dotname": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                "class Fam(FrozenLakeFamily):\n    name = '.hidden'\n", "not safe in a path"),
    "nosizes": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                "class Fam(FrozenLakeFamily):\n    name = 'NoSizes'\n    sizes = ()\n", "must set name"),
    "badsizes": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                 "class Fam(FrozenLakeFamily):\n    name = 'BadSizes'\n    sizes = (4, 'x')\n", "sizes is"),
    "noactions": ("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                  "class Fam(FrozenLakeFamily):\n    name = 'NoActions'\n    n_actions = 0\n", "n_actions"),
}
#: specs that are not family files at all
BAD_SPECS = [("nofile.py:Fam", "not a Python file"), ("x.txt:Fam", "not a Python file"), (":Fam", "FILE.py:NAME"),
             ("x.py:", "FILE.py:NAME"), ("x.py:1bad", "FILE.py:NAME"), ("NoSuchFamily", "unknown task family"),
             ("", "unknown task family")]
#: layouts a user's FrozenLake family of size 8 draws (its identity draws them too): (generate's body, message)
DRAWN = {
    "wrongsize": ("return ('SFFF', 'FHFH', 'FFFH', 'HFFG')", "expected 8 x 8"),
    "swapped": ("return ('GFFFFFFF',) + ('FFFFFFFF',) * 6 + ('FFFFFFFS',)", "start is at"),
    "none": ("return None", "expected a sequence of row strings"),
    "string": ("return 'SFFFFFFF'", "expected a sequence of row strings"),
    "ints": ("return (1, 2, 3, 4, 5, 6, 7, 8)", "expected a sequence of row strings"),
    "ragged": ("return ('SFFFFFFF',) * 7 + ('FFG',)", "expected 8 x 8"),
    "badtile": ("return ('SFFFFFFF',) + ('FFFFFFFX',) * 6 + ('FFFFFFFG',)", "unknown tile"),
}


def _family_files(folder: Path) -> dict[str, str]:
    folder.mkdir(parents=True, exist_ok=True)
    specs = {}
    for stem, (source, _) in FAMILY_FILES.items():
        (folder / f"{stem}.py").write_text(source)
        specs[stem] = f"{folder / stem}.py:Fam"
    for stem, (body, _) in DRAWN.items():
        (folder / f"drawn_{stem}.py").write_text(
            "from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
            f"class Fam(FrozenLakeFamily):\n    name = 'Drawn{stem}'\n    sizes = (8,)\n"
            f"    def generate(self, size, seed):\n        {body}\n")
        specs[f"drawn_{stem}"] = f"{folder / f'drawn_{stem}'}.py:Fam"
    return specs


def _cases(folder: Path, out: Path) -> list[tuple[list[str], str]]:
    specs = _family_files(folder)
    bad_family = [(spec, FAMILY_FILES[stem][1]) for stem, spec in specs.items() if stem in FAMILY_FILES] + BAD_SPECS
    ds = ["dataset", "--out", str(out / "ds")]
    tfp = ["train-family-prior", "--out", str(out / "tfp")]
    bench = ["benchmark", "--preset", "families", "--out", str(out / "bench")]
    cases: list[tuple[list[str], str]] = []
    for spec, pattern in bad_family:
        cases += [([*ds, "--family", spec, "--n-layouts", "3"], pattern), ([*tfp, "--family", spec], pattern),
                  ([*bench, "--family", spec], pattern)]
    for stem, (_, pattern) in DRAWN.items():
        cases.append(([*ds, "--family", specs[f"drawn_{stem}"], "--size", "8", "--n-layouts", "3"], pattern))
    s9n2, s9n3 = ["--family", "LavaCrossingS9N2"], ["--family", "SimpleCrossingS9N3"]
    cases += [
        ([*ds, *s9n2, "--n-layouts", "457"], "holds at most 456 distinct layouts"),
        ([*ds, *s9n2, "--n-layouts", "400", "--masks-per-layout", "1001"], "--masks-per-layout"),
        ([*ds, *s9n3, "--n-layouts", "1000", "--masks-per-layout", "1000"], "(memory)"),
        ([*ds, *s9n3, "--n-layouts", "0"], "--n-layouts"), ([*ds, *s9n3, "--n-layouts", "x"], "--n-layouts"),
        ([*ds, *s9n3, "--n-layouts", "1e9"], "--n-layouts"), ([*ds, *s9n3, "--masks-per-layout", "-1"], "--masks"),
        ([*ds, *s9n3, "--size", "8", "--n-layouts", "3"], "supports sizes"),
        ([*ds, *s9n3, "--n-layouts", "3", "--n-maps", "3"], "--n-layouts"),
        ([*ds, *s9n3], "pass n_layouts"), ([*ds, *s9n3, "--n-layouts", "3", "--gamma", "0"], "--gamma"),
        ([*ds, *s9n3, "--n-layouts", "3", "--test-fraction", "1"], "--test-fraction"),
        ([*ds, *s9n3, "--n-layouts", "3", "--mask-max-timesteps", "0"], "--mask-max-timesteps"),
        ([*tfp, *s9n3, "--n-train", "10", "--n-validation", "400", "--masks-per-layout", "1000"], "(memory"),
        ([*tfp, *s9n3, "--n-train", "3000", "--masks-per-layout", "1000"], "(memory"),
        ([*tfp, *s9n3, "--n-validation", "1000", "--masks-per-layout", "1000", "--widths", "512"], "(memory"),
        ([*tfp, *s9n3, "--n-train", "0"], "--n-train"), ([*tfp, *s9n3, "--n-validation", "0"], "--n-validation"),
        ([*tfp, *s9n3, "--n-validation", "1e9"], "--n-validation"), ([*tfp, *s9n3, "--widths", "0"], "--widths"),
        ([*tfp, *s9n3, "--widths", "100000"], "--widths"), ([*tfp, *s9n3, "--depth", "-1"], "--depth"),
        ([*tfp, *s9n3, "--sizes", "11"], "supports sizes"), ([*tfp, *s9n3, "--epochs", "x"], "--epochs"),
        ([*tfp, *s9n3, "--refine-runs", "1"], "--refine-epochs"), ([*tfp, *s9n3, "--select-by", "x"], "--select-by"),
        ([*tfp, *s9n3, "--planner-runs", "101"], "--planner-runs"), ([*tfp], "--family"),
        ([*tfp, *s9n3, "--refine-epochs", "2"], "--refine-runs"), ([*tfp, *s9n3, "--seed", "-1"], "--seed"),
        ([*tfp, *s9n3, "--validation-runs", "0"], "--validation-runs"),
        ([*tfp, "--family", "NoSuchFamily", "--n-train", "5"], "unknown task family"),
        ([*tfp, "--family", "FrozenLake", "--sizes", "1"], "--sizes"),
        ([*bench, "--family", "FrozenLake", "--sizes", "32", "--n-maps", "1000", "--methods", "vanilla"],
         "runs fit"),
        ([*bench, *s9n3, "--n-maps", "1576", "--seeds", "1000", "--workers", "1024", "--methods", "vanilla"],
         "workers fit"),
        ([*bench, *s9n3, "--workers", "0"], "--workers"),
        ([*bench, *s9n3, "--n-maps", "1577"], "holds at most 1,576"),
        ([*bench, *s9n3, "--prior-4x4", "x"], "--prior-4x4"), ([*bench, *s9n3, "--device", "cuda:999"], "--device"),
        ([*bench, *s9n3, "--device", "cpu"], "--device"),
        ([*bench, *s9n3, "--executor", "ray", "--address", "127.0.0.1:1"], "no Ray cluster answers"),
        ([*bench, "--address", "1.2.3.4:1"], "pass executor 'ray'"),
        ([*bench, "--torch-threads", "2"], "--torch-threads"),
        ([*bench, "--prior", "x"], "--prior"), ([*bench, "--conditional-prior", "x"], "--conditional-prior"),
        ([*bench, "--any-size-prior", "x"], "--any-size-prior"), ([*bench, "--mixture-prior", "x"], "--mixture"),
        ([*bench, "--extra-prior", "a=b"], "--extra-prior"), ([*bench, "--eval-every", "10"], "--eval-every"),
        ([*bench, "--compare", "x"], "--compare"), ([*bench, *s9n3, "--methods", "nope"], "unknown families rows"),
        ([*bench, *s9n3, "--seeds", "0"], "--seeds"), ([*bench, *s9n3, "--n-maps", "-3"], "--n-maps"),
        ([*bench, *s9n3, "--sizes", "11"], "no family of the preset"),
    ]
    return cases


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[tuple[list[str], str]], Path]:
    root = tmp_path_factory.mktemp("families_inputs")
    return _cases(root / "files", root / "out"), root / "out"


def test_the_suite_holds_at_least_40_cases_per_command(cases: tuple[list, Path]) -> None:
    counts = {c: sum(argv[0] == c for argv, _ in cases[0]) for c in ("dataset", "train-family-prior", "benchmark")}
    assert min(counts.values()) >= 40, counts


def test_every_bad_input_is_a_clear_error_before_any_work(cases: tuple[list, Path],
                                                          capsys: pytest.CaptureFixture) -> None:
    failures = []
    for argv, pattern in cases[0]:
        bad = unclear_error(main, argv, pattern, capsys)
        if bad is not None:
            failures.append((argv[1:], *bad))
    assert not failures, failures
    assert not (cases[1] / "tfp").exists() and not (cases[1] / "bench").exists()


def test_a_family_name_that_leaves_the_folder_is_refused_by_the_api(tmp_path: Path) -> None:
    from gan_transfer.benchmark.families import family_folder, run_family
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    class Escape(FrozenLakeFamily):
        name = "../../../x"

    with pytest.raises(ValueError, match="not safe in a path"):
        family_folder(tmp_path, Escape(), 4)
    with pytest.raises(ValueError, match="not safe in a path"):
        run_family(Escape(), 4, 20, tmp_path / "out", rows=["vanilla"])
    assert not (tmp_path / "out").exists()


# --- no file but one named on the command line or in the API runs -------------------------------------------------
def _marker_file(folder: Path, marker: Path, name: str = "Planted") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "clustered_lake.py"
    path.write_text(f"open({str(marker)!r}, 'w').write('ran')\n"
                    "from gan_transfer.families.frozen_lake import FrozenLakeFamily\n"
                    f"class ClusteredLake(FrozenLakeFamily):\n    name = {name!r}\n")
    return path


def test_the_example_family_is_the_repositorys_whatever_the_current_directory(tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    from gan_transfer.benchmark.families import EXAMPLE_FAMILY, resolve_family
    from gan_transfer.families.identity import legacy_identity

    marker = tmp_path / "marker"
    _marker_file(tmp_path / "examples", marker, "ClusteredLake")
    monkeypatch.chdir(tmp_path)
    family = resolve_family(EXAMPLE_FAMILY)
    assert not marker.exists()
    repo_file = REPO / "examples" / "clustered_lake.py"
    assert legacy_identity(family)["source_sha256"] == hashlib.sha256(repo_file.read_bytes()).hexdigest()
    assert main(["benchmark", "--preset", "families", "--family", "ClusteredLake", "--n-maps", "100000",
                 "--seeds", "1000", "--out", str(tmp_path / "out")]) == 2  # resolved, then refused by its size
    assert not marker.exists()


def _families_report_script() -> object:
    spec = importlib.util.spec_from_file_location("families_report_script", REPO / "benchmarks" / "families_report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["{file}:ClusteredLake", "{file}", "examples/clustered_lake.py:ClusteredLake"])
def test_a_results_folder_cannot_name_code_to_run(name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    marker = tmp_path / "marker"
    planted = _marker_file(tmp_path / "examples", marker)
    folder = tmp_path / "results" / "Planted_4"
    (folder / "runs").mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"family": {"family": name.format(file=planted)}}))
    monkeypatch.chdir(tmp_path)
    script = _families_report_script()
    with pytest.raises(ValueError, match="names a file|unknown task family"):
        script.family_run(folder, {})
    with pytest.raises(SystemExit):
        script.main([str(tmp_path / "results"), "--out", str(tmp_path / "report")])
    assert not marker.exists() and not (tmp_path / "report").exists()


def test_a_name_read_from_a_file_is_registered_only(tmp_path: Path) -> None:
    from gan_transfer.benchmark.tune_family import holds_search
    from gan_transfer.families.loader import resolve_registered

    marker = tmp_path / "marker"
    planted = _marker_file(tmp_path, marker)
    with pytest.raises(ValueError, match="names a file"):
        resolve_registered(f"{planted}:ClusteredLake")
    assert resolve_registered("FrozenLake").name == "FrozenLake"
    record = tmp_path / "record.json"  # a tuned record naming the file: matched by describe(), never loaded
    record.write_text('{"format": "gan_transfer.tuned_family_baselines", "format_version": 1, "searches": '
                      f'[{{"family_name": "{planted}:ClusteredLake", "family": "{planted}:ClusteredLake", '
                      '"size": 4, "budget": 100}]}')
    from gan_transfer.families.registry import get_family

    try:
        holds_search(record, get_family("FrozenLake"), 4, 100)
    except ValueError:
        pass
    assert not marker.exists()


# --- cold: the errors come before torch is imported -----------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["train-family-prior", "--family", "SimpleCrossingS9N3", "--n-train", "10", "--n-validation", "400",
     "--masks-per-layout", "1000", "--out", "{out}"],
    ["benchmark", "--preset", "families", "--family", "SimpleCrossingS9N3", "--device", "cuda:999", "--out", "{out}"],
    ["dataset", "--family", "LavaCrossingS9N2", "--n-layouts", "457", "--out", "{out}"],
])
def test_a_cold_error_comes_before_torch(argv: list[str], tmp_path: Path) -> None:
    code = ("import sys; from gan_transfer.cli import main; rc = main(sys.argv[1:]); "
            "print('torch' in sys.modules); sys.exit(rc)")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code, *[a.format(out=tmp_path / "out") for a in argv]],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert done.returncode == 2 and "error:" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert done.stdout.strip() == "False"
    assert time.perf_counter() - t0 < 10  # 3 s on an idle machine; this one is shared
