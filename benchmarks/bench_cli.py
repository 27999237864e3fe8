"""How long ``gan-transfer <command> --help`` takes, beside the bare interpreter (``python -c "import argparse"``).

Every measurement is a fresh process, in this run and on this machine; the figures are the medians of ``--repeats``
(default 5) runs of its wall-clock time (the target's measure) and of its CPU time (user + system, less sensitive to
other load on the machine), the runs of all commands interleaved so that a load change hits every command alike.
The target: every command's help within 1 s (wall-clock) more than the bare interpreter.

    python benchmarks/bench_cli.py [--repeats 5] [--commands info,benchmark]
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


def _seconds(argv: list[str]) -> tuple[float, float]:
    """``(wall-clock, CPU)`` seconds of one run of ``argv``."""
    c0, t0 = _cpu(), time.perf_counter()
    proc = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          env={**os.environ, "COLUMNS": "100"})
    elapsed, cpu = time.perf_counter() - t0, _cpu() - c0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed (rc {proc.returncode}): {proc.stderr.strip()[-500:]}")
    return elapsed, cpu


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="runs of each command; the median is reported")
    p.add_argument("--commands", default=None, help="comma-separated subcommands (default: every one)")
    args = p.parse_args(argv)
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
