"""Evaluation of exported models on twin datasets (``hrc eval``), torch-free.

- ``metrics``: accuracy, macro-F1, per-class precision/recall, confusion, Wilson intervals;
- ``run``: the models of a directory on a dataset's held-out split(s), the safety
  engineer's numbers, the early-prediction curve, int8 agreement;
- ``plots``: confusion matrices and curves as PNG (matplotlib, Agg);
- ``report``: JSON and markdown under an output directory.

docs/evaluation.md is the reference.
"""
