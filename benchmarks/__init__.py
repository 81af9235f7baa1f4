"""Benchmark scripts, runnable as ``python -m benchmarks.<name>``."""
