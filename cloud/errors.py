"""Errors of the cloud package (every one subclasses ``shared.errors.HrcError``)."""

from __future__ import annotations

from shared.errors import HrcError

__all__ = ["CloudError"]


class CloudError(HrcError):
    """Base of every deliberate cloud error."""
