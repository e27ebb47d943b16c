"""Benchmark scripts (timings are printed, never asserted in tests)."""
