"""Errors of the digital twin (``edge.twin``).

EdgeError(HrcError)
└── TwinError          a twin argument or scene cannot be used (what and why named)
    └── RecordingError an MCAP recording cannot be written or read (file and reason named)
"""

from __future__ import annotations

from edge.errors import EdgeError

__all__ = ["RecordingError", "TwinError"]


class TwinError(EdgeError):
    """A twin request is invalid (unknown scenario, bad camera count, seed out of range...)."""


class RecordingError(TwinError):
    """A recording is unwritable, truncated, not MCAP, or breaks the recording format."""
