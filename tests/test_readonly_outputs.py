"""An output folder this process cannot write is refused before any work, by every families command and the
FrozenLake benchmark.

Root writes into a read-only folder all the same, so the commands run as an unprivileged user (``setpriv`` to
uid 65534, the usual ``nobody``) when the tests run as root; as any other user they run as that user. Where
neither is possible the test is skipped, with the reason. :func:`gan_transfer.outputs.check_output_dir` proves
writability by creating and removing a probe file (also right for a read-only file system, where permission bits
say nothing), and a unit test below fails that probe by hand, so the check itself is tested everywhere.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from gan_transfer import outputs

REPO = Path(__file__).resolve().parents[1]

#: each command, its output flags pointing into the read-only folder ``{ro}``, and what its error must name
COMMANDS = {
    "train-family-prior": (["train-family-prior", "--family", "LavaGapS5", "--n-train", "3", "--n-validation", "1",
                            "--masks-per-layout", "2", "--widths", "4", "--depth", "1", "--epochs", "1", "--out",
                            "{ro}/prior"], "--out"),
    "dataset --family": (["dataset", "--family", "LavaGapS5", "--out", "{ro}/dataset"], "not writable"),
    "benchmark --preset families": (["benchmark", "--preset", "families", "--family", "LavaGapS5", "--methods",
                                     "vanilla", "--n-maps", "1", "--seeds", "1", "--timesteps", "100", "--out",
                                     "{ro}/bench"], "not writable"),
    "tune-baselines --family (record)": (["tune-baselines", "--family", "LavaGapS5", "--budget", "100", "--n-maps", "1",
                                          "--seeds", "1", "--record", "{ro}/tuned.json", "--work", "{rw}/work",
                                          "--quiet"], "not writable"),
    "tune-baselines --family (work)": (["tune-baselines", "--family", "LavaGapS5", "--budget", "100", "--n-maps", "1",
                                        "--seeds", "1", "--record", "{rw}/tuned.json", "--work", "{ro}/work",
                                        "--quiet"], "not writable"),
    "benchmark (FrozenLake)": (["benchmark", "--methods", "vanilla", "--n-maps", "1", "--seeds", "1", "--timesteps",
                                "1000", "--out", "{ro}/lake"], "not writable"),
}

#: run in the unprivileged process: each command through the CLI, its rc, stderr's last line and whether a
#: traceback was printed, as one JSON line
PROBE = r"""
import contextlib, io, json, sys, time
from gan_transfer.cli import main
for name, argv in json.loads(sys.argv[1]).items():
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as stop:
            rc = stop.code
    text = err.getvalue()
    print(json.dumps({"name": name, "rc": rc, "seconds": time.perf_counter() - t0, "traceback": "Traceback" in text,
                      "last": (text.strip().splitlines() or [""])[-1]}), flush=True)
"""


def _unprivileged() -> list[str]:
    """The command prefix that runs a process unable to write a read-only folder, or a skip saying why not."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: root writes into read-only folders, so the read-only case "
                    "cannot be made here (the probe is still tested by test_a_failing_probe_is_refused_naming_it)")
    return [setpriv, "--reuid=65534", "--regid=65534", "--clear-groups"]


@pytest.fixture
def folders() -> Iterator[tuple[Path, Path]]:
    """A read-only folder and a writable one, both reachable by the unprivileged user (not under pytest's 0700
    temporary root)."""
    base = Path(tempfile.mkdtemp(prefix="gan-transfer-ro-"))
    ro, rw = base / "ro", base / "rw"
    ro.mkdir()
    rw.mkdir()
    os.chmod(base, 0o755)
    os.chmod(rw, 0o777)
    os.chmod(ro, 0o555)
    try:
        yield ro, rw
    finally:
        os.chmod(ro, 0o755)
        shutil.rmtree(base, ignore_errors=True)


def test_every_command_refuses_a_read_only_output_before_any_work(folders: tuple[Path, Path]) -> None:
    prefix = _unprivileged()
    ro, rw = folders
    argvs = {name: [a.format(ro=ro, rw=rw) for a in argv] for name, (argv, _) in COMMANDS.items()}
    env = {**os.environ, "PYTHONPATH": str(REPO), "HOME": str(rw), "MPLCONFIGDIR": str(rw / "mpl"),
           "NUMBA_CACHE_DIR": str(rw / "numba")}
    done = subprocess.run([*prefix, sys.executable, "-c", PROBE, json.dumps(argvs)], capture_output=True, text=True,
                          env=env, cwd=rw, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    results = {r["name"]: r for r in map(json.loads, done.stdout.splitlines())}
    bad = {name: r for name, r in results.items()
           if r["rc"] != 2 or r["traceback"] or COMMANDS[name][1] not in r["last"] or str(ro) not in r["last"]}
    assert set(results) == set(COMMANDS) and not bad, bad
    assert list(ro.iterdir()) == []  # nothing written into it
    assert not (rw / "work").exists()  # the record's refusal came before the work folder was made


def test_a_failing_probe_is_refused_naming_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The probe file is how writability is proved; one that cannot be made is a clear error naming the path and
    the nearest existing folder (here: a folder that does not exist yet, under a read-only one)."""
    def refuse(*args: object, **kwargs: object) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(outputs.tempfile, "NamedTemporaryFile", refuse)
    with pytest.raises(ValueError, match=rf"--out '{tmp_path}/new/deeper' is not writable \(its nearest existing "
                                         rf"folder '{tmp_path}'\): Permission denied"):
        outputs.check_output_dir(tmp_path / "new" / "deeper", "--out")
    with pytest.raises(ValueError, match=rf"--json '{tmp_path}/r.json' is not writable"):
        outputs.check_output_file(tmp_path / "r.json", "--json")
    assert list(tmp_path.iterdir()) == []
