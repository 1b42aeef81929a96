"""Errors of the cloud package (every one subclasses ``shared.errors.HrcError``).

CloudError
├── ConfigError      settings, the tokens file or the cells file cannot be used
├── StoreError       the database failed (the driver's exception is the ``__cause__``)
├── OverloadedError  the decision engine's bounded queue is full (HTTP 503, retry later)
└── TrainingError    the planner's examples cannot be trained into a tree
"""

from __future__ import annotations

from shared.errors import HrcError

__all__ = ["CloudError", "ConfigError", "OverloadedError", "StoreError", "TrainingError"]


class CloudError(HrcError):
    """Base of every deliberate cloud error."""


class ConfigError(CloudError):
    """A setting, the tokens file or the cells file is missing or invalid."""


class StoreError(CloudError):
    """A database operation failed; the SQLAlchemy/driver exception is the cause."""


class OverloadedError(CloudError):
    """The decision engine's queue is full; the request was refused, not queued."""


class TrainingError(CloudError):
    """Examples given to ID3 are unusable (e.g. none, or a feature missing)."""
