"""The transfer benchmark: every method a row of one spec type, run by one runner, reported by one report.

``run_benchmark(preset="quick" | "standard" | "thesis" | "8x8" | "conditional", out=..., prior="default",
methods=[...])`` does what ``gan-transfer benchmark`` does: the rows (:mod:`gan_transfer.benchmark.specs`)
run on the lockstep engine (:mod:`gan_transfer.benchmark.runner`), one raw file per row and seed
(:mod:`gan_transfer.benchmark.results`), then the report (:mod:`gan_transfer.benchmark.report`).
:func:`~gan_transfer.benchmark.crosscheck.cross_check` ties the engine to the SB3 agents row by row.
"""

from gan_transfer.benchmark.crosscheck import cross_check
from gan_transfer.benchmark.runner import BenchmarkResult, run_benchmark
from gan_transfer.benchmark.specs import METHOD_SPECS, PRESETS, MethodSpec, Preset

__all__ = ["METHOD_SPECS", "PRESETS", "BenchmarkResult", "MethodSpec", "Preset", "cross_check", "run_benchmark"]
