"""Tests of ``edge.service``."""
