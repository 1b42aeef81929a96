"""Training-side tools (the ``train`` extra: torch): ONNX export with manifests, int8
quantisation, and the model benchmark (``hrc export``, ``hrc bench models``)."""
