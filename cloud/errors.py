"""Errors of the cloud package (every one subclasses ``shared.errors.HrcError``).

CloudError
├── ConfigError      settings, the tokens file or the cells file cannot be used
├── StoreError       the database failed (the driver's exception is the ``__cause__``)
├── OverloadedError  the engine's queue is full or did not answer in time (503, retry)
├── NotOwnerError    another engine owns the cell (its lease): 503, retry (maybe elsewhere)
│   └── FencedError  a write found its cells taken by another engine since it claimed them
├── ForwardRefused   the owner replica refused a forwarded batch (4xx): its answer passed on
├── ClientStalledError  a response write missed its deadline (the client stopped reading)
├── ConflictError    the request contradicts the cell's state (409), e.g. nothing to acknowledge
└── TrainingError    the planner's examples cannot be trained into a tree
"""

from __future__ import annotations

from shared.errors import HrcError

__all__ = [
    "ClientStalledError",
    "CloudError",
    "ConfigError",
    "ConflictError",
    "FencedError",
    "ForwardRefused",
    "NotOwnerError",
    "OverloadedError",
    "StoreError",
    "TrainingError",
]


class CloudError(HrcError):
    """Base of every deliberate cloud error."""


class ConfigError(CloudError):
    """A setting, the tokens file or the cells file is missing or invalid."""


class StoreError(CloudError):
    """A database operation failed; the SQLAlchemy/driver exception is the cause."""


class OverloadedError(CloudError):
    """The decision engine's queue is full; the request was refused, not queued."""


class NotOwnerError(CloudError):
    """Another engine holds the lease of these cells: this one may not decide them."""

    def __init__(self, cells: list[str]) -> None:
        super().__init__(
            f"cells {cells} are decided by another engine (their lease is held elsewhere); "
            "retry later"
        )
        self.cells = cells


class FencedError(NotOwnerError):
    """A write found that another engine has taken its cells since we claimed them."""


class ForwardRefused(CloudError):
    """The owner refused its part (4xx): the caller gets that answer as it is."""

    def __init__(self, status: int, body: bytes, content_type: str | None) -> None:
        super().__init__(f"owner answered {status}")
        self.status, self.body, self.content_type = status, body, content_type


class ClientStalledError(CloudError):
    """A response write did not finish within the write deadline."""


class ConflictError(CloudError):
    """The request contradicts the cell's current state (HTTP 409)."""


class TrainingError(CloudError):
    """Examples given to ID3 are unusable (e.g. none, or a feature missing)."""
