"""Errors of the sensor sources (replays, adapters, the synthetic cell).

EdgeError(HrcError)
└── SourceError        a recording or device cannot be read (file, line and reason named)
"""

from __future__ import annotations

from edge.errors import EdgeError

__all__ = ["SourceError"]


class SourceError(EdgeError):
    """A source's input (a recording file, a video, a device) is missing, malformed or gone."""
