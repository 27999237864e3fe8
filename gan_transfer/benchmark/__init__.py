"""The transfer benchmark: every method a row of one spec type, run by one runner, reported by one report.

``run_benchmark(preset="quick" | "standard" | "thesis" | "8x8" | "conditional", out=..., prior="default",
methods=[...])`` does what ``gan-transfer benchmark`` does: the rows (:mod:`gan_transfer.benchmark.specs`)
run on the lockstep engine (:mod:`gan_transfer.benchmark.runner`), one raw file per row and seed
(:mod:`gan_transfer.benchmark.results`), then the report (:mod:`gan_transfer.benchmark.report`).
:func:`~gan_transfer.benchmark.crosscheck.cross_check` ties the engine to the SB3 agents row by row.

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
