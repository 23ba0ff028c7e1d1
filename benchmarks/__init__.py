"""benchmarks: the command line (``uavbench``) and the harness over the pipeline stages.

Benchmark scripts that measure speed and memory live in ``benchmarks/perf/``.
"""
