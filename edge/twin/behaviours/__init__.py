"""Scripted behaviours of the twin's operator, one module per family (docs/twin.md):
``assembly`` (P1's actions), ``daily`` (NTU-like), ``safety`` (P2's states), ``contact``."""
