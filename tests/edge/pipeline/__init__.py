"""Tests of ``edge.pipeline``."""
