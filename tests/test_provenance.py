"""What made a result: every run file gets a provenance record beside it, and --compare names both sides'."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from gan_transfer.benchmark.compare import _line
from gan_transfer.provenance import (
    KERNEL_VARIABLES,
    describe,
    folder_provenance,
    provenance,
    sidecar,
    write_provenance,
)
from gan_transfer.version import __version__


def test_the_record_names_versions_cpu_and_kernels(monkeypatch) -> None:
    provenance.cache_clear()
    for name in KERNEL_VARIABLES:  # the suite may itself run under some (make test-kernels)
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Sandybridge")
    try:
        record = provenance()
    finally:
        provenance.cache_clear()
    assert record["package"] == __version__
    assert record["versions"]["numpy"] == np.__version__ and "torch" in record["versions"]
    assert record["kernels"] == {"OPENBLAS_CORETYPE": "Sandybridge"} and record["cpu"]
    assert "numpy " + np.__version__ in describe(record) and "OPENBLAS_CORETYPE=Sandybridge" in describe(record)


def test_a_folder_without_records_is_unknown_and_one_with_them_is_named(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()
    assert folder_provenance(tmp_path) == ["unknown"]  # no run file at all
    np.savez(runs / "vanilla__seed0.npz", x=np.zeros(1))
    assert folder_provenance(tmp_path) == ["unknown"]  # a run file from before the records
    written = write_provenance(runs / "vanilla__seed0.npz")
    assert written == sidecar(runs / "vanilla__seed0.npz") == runs / "vanilla__seed0.provenance.json"
    assert json.loads(written.read_text())["package"] == __version__
    assert folder_provenance(tmp_path) == [describe(provenance())]
    written.write_text("{not json")
    assert folder_provenance(tmp_path) == ["unknown (an unreadable provenance record)"]


def test_compare_says_which_figures_agree_within_rounding() -> None:
    assert _line(["row", "auc"], (0.5,), (0.5 + 1e-7, 0.4, 0.6))[-1] == "yes"  # the tables' 6 digits
    assert _line(["row", "auc"], (0.5,), (0.501, 0.4, 0.6))[-2:] == ["yes", "no"]  # inside the interval, not same
    assert _line(["row", "auc"], (None,), (0.5, 0.4, 0.6))[-1] == "n/a"
