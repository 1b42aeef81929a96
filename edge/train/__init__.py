"""Training-side tools (the ``train`` extra: torch): ONNX export with manifests, int8
quantisation, and the torch side of the model benchmarks (``timing.py``: ``hrc bench models``
and ``hrc bench profile`` live in ``hrc/benchmarks/``)."""
