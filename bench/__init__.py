"""Benchmarks and their baselines (scripts/bench.py drives them)."""
