"""Benchmarks behind ``agcp bench`` and ``tools/bench_*.py``: each prints a table and writes JSON."""
