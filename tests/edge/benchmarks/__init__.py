"""Tests of ``edge.benchmarks``."""
