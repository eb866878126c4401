"""Benchmarks reproducing the paper's timing protocol."""
