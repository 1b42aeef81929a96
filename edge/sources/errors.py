"""The sensor sources' error, ``SourceError`` (defined on the ground floor, ``edge.errors``,
because the image codec ``edge.images`` below the sources raises it too).

EdgeError(HrcError)
└── SourceError        a recording or device cannot be read (file, line and reason named)
"""

from __future__ import annotations

from edge.errors import SourceError

__all__ = ["SourceError"]
