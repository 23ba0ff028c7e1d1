"""Benchmark scripts: run with ``python -m benchmarks.perf.NAME``; each prints its figures and
writes them as JSON. Quote their output, not timed tests."""
