"""The transfer benchmark: every method of thesis chapter 6 on held-out maps, exact metrics, report.

``run_benchmark(preset="quick" | "standard" | "thesis", out=..., prior="default")`` does what
``gan-transfer benchmark`` does; see :mod:`gan_transfer.benchmark.run`.
"""

from gan_transfer.benchmark.run import METHOD_SPECS, PRESETS, BenchmarkResult, Preset, cross_check, run_benchmark

__all__ = ["METHOD_SPECS", "PRESETS", "BenchmarkResult", "Preset", "cross_check", "run_benchmark"]
