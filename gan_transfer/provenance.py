"""Where and with what a result was computed: the package and dependency versions, the CPU, the kernel settings.

A benchmark row's figures are the same on every CPU up to float rounding (:mod:`gan_transfer.ties`), but a
reader comparing two runs needs to know what made each. Every run file the benchmark writes gets a sidecar
``<run>.provenance.json`` (:func:`write_provenance`); folders from before it have none and read as
``"unknown"`` (:func:`folder_provenance`).
"""

from __future__ import annotations

import functools
import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

#: the distributions whose versions can change a result
DEPENDENCIES = ("numpy", "scipy", "numba", "torch", "gymnasium", "stable-baselines3", "minigrid", "safetensors")
#: environment variables that choose the BLAS and torch kernels
KERNEL_VARIABLES = ("OPENBLAS_CORETYPE", "ATEN_CPU_CAPABILITY", "MKL_CBWR", "OMP_NUM_THREADS")
SUFFIX = ".provenance.json"


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


@functools.lru_cache(maxsize=1)
def provenance() -> dict[str, Any]:
    """This process's provenance: package version, Python, platform, CPU, dependency versions, kernel settings."""
    from gan_transfer.version import __version__

    return {"package": __version__, "python": sys.version.split()[0], "platform": platform.platform(),
            "cpu": _cpu(), "versions": {name: _version(name) for name in DEPENDENCIES},
            "kernels": {k: os.environ[k] for k in KERNEL_VARIABLES if k in os.environ}}


def sidecar(run_file: str | os.PathLike) -> Path:
    """The provenance file beside a run file (``x.npz`` -> ``x.provenance.json``)."""
    path = Path(run_file)
    return path.with_name(path.stem + SUFFIX)


def write_provenance(run_file: str | os.PathLike) -> Path:
    """Record this process's provenance beside a run file just written (atomically)."""
    import json

    from gan_transfer.outputs import write_text_atomic

    return write_text_atomic(sidecar(run_file), json.dumps(provenance(), indent=1, sort_keys=True) + "\n")


def describe(record: dict[str, Any] | None) -> str:
    """One line: package, CPU, numpy/torch versions and kernel settings of a record (``"unknown"`` for none)."""
    if not record:
        return "unknown"
    versions = record.get("versions") or {}
    kernels = ", ".join(f"{k}={v}" for k, v in sorted((record.get("kernels") or {}).items()))
    return (f"gan-transfer {record.get('package')}, {record.get('cpu')}, numpy {versions.get('numpy')}, torch "
            f"{versions.get('torch')}" + (f", {kernels}" if kernels else ""))


def folder_provenance(folder: str | os.PathLike) -> list[str]:
    """The distinct provenance lines of a results folder's run files (``["unknown"]`` where some have none)."""
    from gan_transfer.jsonio import read_json

    runs = sorted((Path(folder) / "runs").glob("*.npz")) if (Path(folder) / "runs").is_dir() else []
    lines: list[str] = []
    for run in runs:
        side = sidecar(run)
        try:
            line = describe(read_json(side, "provenance record", max_bytes=1 << 16)) if side.is_file() else "unknown"
        except ValueError:
            line = "unknown (an unreadable provenance record)"
        if line not in lines:
            lines.append(line)
    return lines or ["unknown"]
