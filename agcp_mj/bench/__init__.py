"""Benchmarks behind ``agcp bench``: each prints a table and writes JSON."""
