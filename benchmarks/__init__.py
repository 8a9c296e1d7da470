"""Benchmark scripts: each prints figures and ratios and writes JSON to benchmarks/results/ (docs/benchmarks.md)."""
