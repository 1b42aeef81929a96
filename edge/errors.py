"""Errors of the edge package: every deliberate edge error is defined here.

EdgeError(HrcError)
├── ManifestError      a model manifest is invalid or does not match what the edge feeds
├── ModelError         onnxruntime failed to load or run a model (cause kept)
├── ConfigError        edge settings or a model directory are unusable
├── SourceError        a recording, a device or an image to encode cannot be used
├── ZenohError         a zenoh session cannot be opened or used (zenoh's ``ZError`` the cause)
├── SamplingError (also a ValueError)    Algorithm 1 asked for something impossible
├── PreprocessError (also a ValueError)  an input to a pre-processing step has the wrong
│                                        shape, dtype or values, or a fit cannot be made
├── NetError           a network cannot be built, fed or loaded (bad config, shapes, weights)
├── LiveBusy           the live view makes too many pictures at once (HTTP 503, ask again)
└── TwinError          a twin argument or scene cannot be used (what and why named)
    └── RecordingError an MCAP recording cannot be written or read (file and reason named)
"""

from __future__ import annotations

from shared.errors import HrcError

__all__ = [
    "ConfigError",
    "EdgeError",
    "LiveBusy",
    "ManifestError",
    "ModelError",
    "NetError",
    "PreprocessError",
    "RecordingError",
    "SamplingError",
    "SourceError",
    "TwinError",
    "ZenohError",
]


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


class ZenohError(EdgeError):
    """A zenoh session could not be opened or used (zenoh's ``ZError`` is the cause).

    Only the zenoh adapter (``edge.zenoh_config``) raises it: callers catch this, never
    zenoh's own exceptions."""


class SamplingError(EdgeError, ValueError):
    """The sampler was asked for something impossible (no frames, ``n < 1``, ...)."""


class PreprocessError(EdgeError, ValueError):
    """Bad input to a pre-processing function; the message says what was got and expected."""


class NetError(EdgeError):
    """A network cannot be built, fed or loaded as asked (bad config, shapes or weights)."""


class LiveBusy(EdgeError):
    """Too many pictures are being made; the viewer asks again at its next refresh."""


class TwinError(EdgeError):
    """A twin request is invalid (unknown scenario, bad camera count, seed out of range...)."""


class RecordingError(TwinError):
    """A recording is unwritable, truncated, not MCAP, or breaks the recording format."""
