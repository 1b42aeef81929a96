"""Benchmarks that print their numbers (``hrc bench edge``, ``hrc bench preprocess``). They
read recordings (``../shared/data``) and compose the runtime's parts, so nothing below them
imports them. The model benchmark, which needs torch, is ``edge.train.bench``."""
