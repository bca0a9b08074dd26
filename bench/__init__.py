"""Benchmarks written to BENCHMARKS.md by `make bench` (never timed unit tests)."""
