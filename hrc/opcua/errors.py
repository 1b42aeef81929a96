"""The OPC UA server's errors (one line each at the CLI, as every ``HrcError``)."""

from __future__ import annotations

from shared.errors import HrcError

__all__ = ["OpcuaError", "UserFileError"]


class OpcuaError(HrcError):
    """The server cannot start as configured (missing certificates, a bad file, ...)."""


class UserFileError(OpcuaError):
    """The user file is missing, unreadable or malformed."""
