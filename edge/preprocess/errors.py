"""Errors of the edge pre-processing.

EdgeError(HrcError)
└── PreprocessError (also a ValueError)   an input to a pre-processing step has the wrong
                                          shape, dtype or values, or a fit cannot be made
"""

from __future__ import annotations

from edge.errors import EdgeError

__all__ = ["PreprocessError"]


class PreprocessError(EdgeError, ValueError):
    """Bad input to a pre-processing function; the message says what was got and expected."""
