"""The networks of the edge (DESIGN.md section 7), defined in PyTorch and exported to ONNX.

Only this package and ``edge.train`` may import torch (the ``train`` extra). This module
itself stays torch-free so that ``edge.nets.graph`` (numpy only) can be imported without it;
import the submodules (``edge.nets.fusion``, ...) for the networks.
"""

from __future__ import annotations

from edge.errors import EdgeError

__all__ = ["NetError"]


class NetError(EdgeError):
    """A network cannot be built, fed or loaded as asked (bad config, shapes or weights)."""
