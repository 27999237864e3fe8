"""The transfer benchmark: every method a row of one spec type, run by one runner, reported by one report.

The presets of ``gan-transfer benchmark --preset``:

- ``quick``, ``standard``, ``thesis``, ``8x8`` and ``conditional`` (FrozenLake):
  ``run_benchmark(preset=..., out=..., prior="default", methods=[...])``. The rows
  (:mod:`gan_transfer.benchmark.specs`) run on the lockstep engine (:mod:`gan_transfer.benchmark.runner`), one
  raw file per row and seed (:mod:`gan_transfer.benchmark.results`), then the report
  (:mod:`gan_transfer.benchmark.report`). :func:`~gan_transfer.benchmark.crosscheck.cross_check` ties the engine
  to the SB3 agents row by row.
- ``scale`` (FrozenLake at 4x4 to 12x12, :mod:`gan_transfer.benchmark.scale`).
- ``families`` (the task families: MiniGrid's crossing grids and the example family,
  :mod:`gan_transfer.benchmark.families`, reported by :mod:`gan_transfer.benchmark.families_report`).

The names below are exported lazily (module ``__getattr__``), so reading the rows' specs (as the command
line's parser does) does not import torch.
"""

from __future__ import annotations

from gan_transfer.lazy import lazy_exports

#: exported name -> the module that defines it
_EXPORTS = {
    "cross_check": "gan_transfer.benchmark.crosscheck",
    "BenchmarkResult": "gan_transfer.benchmark.runner",
    "run_benchmark": "gan_transfer.benchmark.runner",
    "METHOD_SPECS": "gan_transfer.benchmark.specs",
    "PRESETS": "gan_transfer.benchmark.specs",
    "MethodSpec": "gan_transfer.benchmark.specs",
    "Preset": "gan_transfer.benchmark.specs",
}


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())


__all__ = ["METHOD_SPECS", "PRESETS", "BenchmarkResult", "MethodSpec", "Preset", "cross_check", "run_benchmark"]
