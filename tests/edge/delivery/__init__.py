"""Tests of ``edge.delivery``."""
