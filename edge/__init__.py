"""The edge process: sensor streams in, predictions out. Torch-free at run time: torch lives
only in ``edge.nets`` and ``edge.train`` (the ``train`` extra)."""
