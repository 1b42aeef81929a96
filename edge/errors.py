"""Errors of the edge package.

EdgeError(HrcError)
├── ManifestError      a model manifest is invalid or does not match what the edge feeds
├── ModelError         onnxruntime failed to load or run a model (cause kept)
├── ConfigError        edge settings or a model directory are unusable
└── SourceError        a recording, a device or an image to encode cannot be used
"""

from __future__ import annotations

from shared.errors import HrcError

__all__ = ["ConfigError", "EdgeError", "ManifestError", "ModelError", "SourceError"]


class EdgeError(HrcError):
    """Base of every deliberate edge error."""


class ManifestError(EdgeError):
    """A manifest is malformed, or it disagrees with what the edge will feed the model."""


class ModelError(EdgeError):
    """An inference backend failed (the backend's exception is the ``__cause__``)."""


class ConfigError(EdgeError):
    """Settings, a model directory or another configuration input cannot be used."""


class SourceError(EdgeError):
    """A source's input (a recording file, a video, a device) is missing, malformed or gone,
    or an image cannot be encoded (``edge.images``, which sources and the runtime share)."""
