"""How long ``gan-transfer <command> --help`` takes, beside the bare interpreter (``python -c "import argparse"``).

Every measurement is a fresh process, in this run and on this machine; the figures are the medians of ``--repeats``
(default 5) runs of its wall-clock time (the target's measure) and of its CPU time (user + system, less sensitive to
other load on the machine), the runs of all commands interleaved so that a load change hits every command alike.
The target: every command's help within 1 s (wall-clock) more than the bare interpreter. ``--errors`` times bad
arguments instead (each must end with exit status 2; the target: within 3 s, before any work): one that argparse
refuses per command, and the checks a command makes itself before its work (these import torch).

    python benchmarks/bench_cli.py [--repeats 5] [--commands info,benchmark] [--errors]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: the most a command's --help may take beyond the bare interpreter
TARGET_S = 1.0
#: the most a bad argument may take to be refused
ERROR_TARGET_S = 3.0
#: bad arguments (``{out}`` is a path under a fresh temporary folder): argparse's, then the commands' own checks
ERRORS = {
    "info --size 3000": ["info", "--size", "3000"],
    "dataset --split-seed -1": ["dataset", "--split-seed", "-1", "--out", "{out}"],
    "train-prior --generator-hidden 1e9": ["train-prior", "--dataset", "x", "--generator-hidden", "1e9", "--out",
                                           "{out}"],
    "verify-prior --samples 1e9": ["verify-prior", "--dataset", "x", "--samples", "1e9"],
    "benchmark --methods ''": ["benchmark", "--methods", "", "--out", "{out}"],
    "demo --tb-timesteps 0": ["demo", "--tb-timesteps", "0", "--out", "{out}"],
    "train-conditional-prior --learning-rate 0": ["train-conditional-prior", "--dataset", "x", "--learning-rate",
                                                  "0", "--out", "{out}"],
    "train-any-size-prior --steps 0": ["train-any-size-prior", "--steps", "0", "--out", "{out}"],
    "train-mixture-prior --components 1e6": ["train-mixture-prior", "--dataset", "x", "--components", "1e6",
                                             "--out", "{out}"],
    "tune --seeds 0": ["tune", "--dataset", "x", "--seeds", "0"],
    "tune-baselines --sizes 1": ["tune-baselines", "--sizes", "1"],
    "train-any-size-prior --n-maps 100000 (command check)": ["train-any-size-prior", "--n-maps", "100000", "--out",
                                                             "{out}"],
    "train-any-size-prior, --out exists (command check)": ["train-any-size-prior", "--out", "{existing}"],
    "benchmark --device cuda:99 (command check)": ["benchmark", "--device", "cuda:99", "--out", "{out}"],
    "tune-baselines --prior-4x4 missing (command check)": ["tune-baselines", "--prior-4x4", "missing", "--work",
                                                          "{out}"],
}


def _script() -> list[str]:
    """The installed console script beside this interpreter, or ``python -m gan_transfer.cli`` without one."""
    beside = Path(sys.executable).with_name("gan-transfer")
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("gan-transfer")
    return [found] if found else [sys.executable, "-m", "gan_transfer.cli"]


def _cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _seconds(argv: list[str], rc: int = 0) -> tuple[float, float]:
    """``(wall-clock, CPU)`` seconds of one run of ``argv``, which must exit with ``rc``."""
    c0, t0 = _cpu(), time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          env={**os.environ, "COLUMNS": "100"})
    elapsed, cpu = time.perf_counter() - t0, _cpu() - c0
    if proc.returncode != rc or (rc == 2 and "Traceback" in proc.stderr):
        raise SystemExit(f"{' '.join(argv)}: rc {proc.returncode}, expected {rc}: {proc.stderr.strip()[-500:]}")
    return elapsed, cpu


def _errors(script: list[str], repeats: int) -> int:
    """Time every bad argument of :data:`ERRORS`; 0 when each is refused within :data:`ERROR_TARGET_S`."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        existing = Path(tmp) / "any"
        for suffix in (".safetensors", ".json"):
            existing.with_name(existing.name + suffix).write_text("")
        runs: dict[str, list[tuple[float, float]]] = {name: [] for name in ERRORS}
        for _ in range(repeats):
            for name, argv in ERRORS.items():
                args = [a.format(out=Path(tmp) / "out", existing=existing) for a in argv]
                runs[name].append(_seconds([*script, *args], rc=2))
        if (Path(tmp) / "out").exists():
            raise SystemExit(f"a refused command wrote {Path(tmp) / 'out'}")
    print(f"{' '.join(script)}: bad arguments, exit status 2; medians of {repeats} runs, seconds; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'bad argument':<56} {'wall':>7} {'CPU':>7}")
    worst = 0.0
    for name, times in runs.items():
        med, cpu = statistics.median(t for t, _ in times), statistics.median(c for _, c in times)
        worst = max(worst, med)
        print(f"{name:<56} {med:7.3f} {cpu:7.3f}")
    verdict = "met" if worst <= ERROR_TARGET_S else "MISSED"
    print(f"slowest refusal: {worst:.3f} s (target <= {ERROR_TARGET_S:.1f} s: {verdict})")
    return 0 if worst <= ERROR_TARGET_S else 1


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="runs of each command; the median is reported")
    p.add_argument("--commands", default=None, help="comma-separated subcommands (default: every one)")
    p.add_argument("--errors", action="store_true", help="time bad arguments instead of --help")
    args = p.parse_args(argv)
    if args.errors:
        return _errors(_script(), args.repeats)
    from gan_transfer.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    commands = args.commands.split(",") if args.commands else list(action.choices)
    script = _script()
    runs: dict[str, list[tuple[float, float]]] = {"python -c 'import argparse'": [], "gan-transfer --help": []}
    runs.update({f"gan-transfer {c} --help": [] for c in commands})
    argvs = {"python -c 'import argparse'": [sys.executable, "-c", "import argparse"],
             "gan-transfer --help": [*script, "--help"],
             **{f"gan-transfer {c} --help": [*script, c, "--help"] for c in commands}}
    for _ in range(args.repeats):
        for name, command in argvs.items():
            runs[name].append(_seconds(command))
    base = statistics.median(t for t, _ in runs["python -c 'import argparse'"])
    base_cpu = statistics.median(c for _, c in runs["python -c 'import argparse'"])
    print(f"{' '.join(script)}; medians of {args.repeats} fresh processes each, seconds; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'command':<44} {'wall':>7} {'- python':>9} {'/ python':>9} {'CPU':>7} {'- python':>9}")
    worst = 0.0
    for name, times in runs.items():
        med, cpu = statistics.median(t for t, _ in times), statistics.median(c for _, c in times)
        worst = max(worst, med - base)
        print(f"{name:<44} {med:7.3f} {med - base:+9.3f} {med / base:8.1f}x {cpu:7.3f} {cpu - base_cpu:+9.3f}")
    verdict = "met" if worst <= TARGET_S else "MISSED"
    print(f"slowest help: {worst:+.3f} s beyond the bare interpreter (target <= {TARGET_S:.1f} s: {verdict})")
    return 0 if worst <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
