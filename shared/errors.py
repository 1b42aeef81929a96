"""The root of every error this project raises on purpose, and the errors of ``shared/``.

    HrcError
    ├── cloud.errors.CloudError    decision service (its tree is in ``cloud/errors.py``)
    ├── edge.errors.EdgeError      edge runtime, models, sources (its tree is in ``edge/errors.py``)
    ├── GuardError                 a payload is not a valid guard message (``shared.guard``)
    ├── KeyExprError               an id cannot be put in a key, or a key is not ours
    ├── RobotClientError           the cloud refused the robot client's token or request
    ├── MissingExtraError          an optional extra (train, twin, openvino, ...) is not
    │                              installed (``shared.extras.require_extra``)
    └── shared.wire.WireError      a frame, joints or calibration payload fails to decode
                                   (defined with its ``WireReason`` vocabulary in
                                   ``shared.wire``: this module stays standard-library
                                   only and Python 3.10, for ``shared.guard``'s robot
                                   programs)

The CLI turns an ``HrcError`` into one line and a non-zero exit; anything else is a bug.
"""

from __future__ import annotations

__all__ = ["GuardError", "HrcError", "KeyExprError", "MissingExtraError", "RobotClientError"]


class HrcError(Exception):
    """Base of every error the project raises deliberately."""


class GuardError(HrcError):
    """A payload is not a valid guard message; ``reason`` is ``undecodable`` or ``invalid``."""

    def __init__(self, message: str, reason: str = "invalid") -> None:
        super().__init__(message)
        self.reason = reason


class KeyExprError(HrcError):
    """An id cannot be put in a key, or a key is not one of this contract's."""


class RobotClientError(HrcError):
    """The cloud refused the client's token or request: a configuration problem."""


class MissingExtraError(HrcError):
    """What was asked needs an optional extra that is not installed; the message names the
    extra and its install command (the ``ImportError`` is the ``__cause__``)."""

    def __init__(self, message: str, extra: str) -> None:
        super().__init__(message)
        self.extra = extra
