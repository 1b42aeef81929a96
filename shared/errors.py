"""The root of every error this project raises on purpose.

    HrcError
    ├── cloud.errors.CloudError    decision service
    └── edge.errors.EdgeError      edge runtime, models, sources
        (and shared.wire.WireError for frames that fail to decode)

The CLI turns an ``HrcError`` into one line and a non-zero exit; anything else is a bug.
"""

from __future__ import annotations

__all__ = ["HrcError"]


class HrcError(Exception):
    """Base of every error the project raises deliberately."""
