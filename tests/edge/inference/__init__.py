"""Tests of ``edge.inference``."""
