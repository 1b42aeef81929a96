"""``hrc sim replay FILE``: a twin recording (``edge.twin.recording``) as a ``Source``.

It yields the recording's wire messages in log order, decoded with ``shared.wire`` (so a
corrupt message is refused here, not at the edge) with times relative to the recording's
first message; ``publish`` then shifts them to the replay clock and numbers them from 0 per
key, as they were recorded. The labels channel and other JSON records (an edge incident's
predictions, guard messages and instructions, ``edge.incidents``) are never published: a
replayed guard or instruction could be taken for a current one. Calibrations (the
cameras' and the robot's) are in the recording every second already, so the replay
re-latches nothing (``calibration_every_s`` infinite). Needs ``mcap`` (the ``twin``
extra), not mujoco.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from edge.errors import RecordingError, SourceError
from edge.sources.publish import Scheduled
from shared.extras import needs_extra
from shared.keys import Stream, parse_key
from shared.wire import (
    WireError,
    decode_calibration,
    decode_frame,
    decode_joints,
    decode_robot_calibration,
)

__all__ = ["RecordingReplay"]

_DECODERS = {
    (Stream.FRAME, "camera"): decode_frame,
    (Stream.JOINTS, "robot"): decode_joints,
    (Stream.CALIBRATION, "camera"): decode_calibration,
    (Stream.CALIBRATION, "robot"): decode_robot_calibration,
}


class RecordingReplay:
    """A ``Source`` over one MCAP recording; ``SourceError`` if it cannot be read."""

    def __init__(self, path: str | Path) -> None:
        with needs_extra("twin", "replaying a recording (mcap)"):
            from edge.twin.recording import RecordingReader
        self._error = RecordingError
        self.path = Path(path)
        try:
            self._reader = RecordingReader(self.path)
        except RecordingError as exc:
            raise SourceError(str(exc)) from exc
        self._keys = list(self._reader.wire_topics)
        #: JSON channels the file also has (labels, incident records): read, not published
        self.records = [k for k in self._reader.topics if k not in self._keys]
        self._start = self._reader.start_ns / 1e9
        # One pass lasts the recording plus a frame, so a loop does not overlap itself.
        self.period = (self._reader.end_ns - self._reader.start_ns) / 1e9 + 1 / 30

    def keys(self) -> list[str]:
        return list(self._keys)

    def schedule(self) -> Iterator[Scheduled]:
        start = self._start
        try:
            for m in self._reader.messages():
                key = parse_key(m.key)
                stream = key.stream
                try:
                    message = _DECODERS[(stream, key.kind)](m.data)
                except WireError as exc:
                    raise SourceError(f"{self.path}: {m.key} at {m.t:.3f} s: {exc}") from exc
                if stream == Stream.FRAME:
                    message = dataclasses.replace(message, t=message.t - start)
                elif stream == Stream.JOINTS:
                    message = dataclasses.replace(message, t=np.asarray(message.t) - start)
                yield Scheduled(m.t - start, m.key, message)
        except self._error as exc:
            raise SourceError(str(exc)) from exc

    def close(self) -> None:
        self._reader.close()
