"""The networks of the edge (DESIGN.md section 7), defined in PyTorch and exported to ONNX.

Only this package and ``edge.train`` may import torch (the ``train`` extra). This module
itself stays torch-free so that ``edge.nets.graph`` (numpy only) can be imported without it;
import the submodules (``edge.nets.fusion``, ...) for the networks. Their error,
``NetError``, is in ``edge.errors`` with every other edge error.
"""
