"""Tests of ``hrc`` (the composition layer: the demo)."""
