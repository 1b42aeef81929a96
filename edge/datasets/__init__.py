"""Datasets: twin recordings (MCAP) turned into model samples through the edge's own input path.

- ``recording``: the recording format (the one module that knows it: a re-export of
  ``edge.twin.recording``, the twin's own reader and writer);
- ``index``: a dataset's ``index.json``, its splits, the held-out seed rule;
- ``extract``: one pass over a recording through ``Ingest`` + ``InputBuilder`` +
  ``RobotBuffer``: every tick's inputs with its ground truth;
- ``cache``: those samples written once as ``.npy`` shards under the dataset directory;
- ``synthetic``: recordings of the synthetic cell in the same format (tests, smoke runs).

Torch-free: training (``edge.train``) and evaluation (``edge.evaluation``) both read it.
docs/datasets.md is the reference.
"""
