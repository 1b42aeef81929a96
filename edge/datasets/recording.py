"""The recording format the datasets read: the twin's MCAP files (docs/twin.md).

**The one module of ``edge.datasets`` that knows how recordings are stored**: a re-export of
the twin's own reader and writer (``edge.twin.recording``, which needs only ``mcap`` and
``shared``, never mujoco), so the datasets, ``hrc eval`` and the synthetic test recordings
read and write exactly what ``hrc twin record`` / ``hrc twin dataset`` make.

The format in short: MCAP profile ``hrc``; one channel per wire key (``shared.keys``) with
message encoding ``msgpack`` carrying exactly the payloads of ``shared.wire``, ``log_time`` =
the capture time in ns; one JSON channel ``hrc/{cell}/labels`` with one ``Label`` right after
each frame and telemetry batch; a metadata record ``hrc.twin`` (str -> str, with ``cell``).
"""

from __future__ import annotations

from edge.errors import RecordingError
from edge.twin.recording import (
    METADATA_NAME,
    PROFILE,
    Label,
    RecordingReader,
    RecordingWriter,
    WireMessage,
    labels_topic,
)

__all__ = [
    "METADATA_NAME",
    "PROFILE",
    "Label",
    "RecordingError",
    "RecordingReader",
    "RecordingWriter",
    "WireMessage",
    "labels_topic",
]
