"""The recording format the datasets read: the twin's MCAP files (issue 9, docs/datasets.md).

**This is the one module that knows how recordings are stored.** The twin (branch ``twin``)
ships its own reader, ``edge.twin.recording``; until it is merged this module reads and
writes the same format so that the dataset layer is built and tested against it, and
afterwards it becomes a re-export of the twin's ``RecordingReader``, ``RecordingWriter``,
``Label`` and ``WireMessage`` (nothing else in ``edge.datasets`` changes).

The format, as issue 9 specifies it: MCAP profile ``hrc``; one channel per wire key
(``shared.keys``) with message encoding ``msgpack`` carrying exactly the payloads of
``shared.wire`` (frames, calibrations, telemetry), ``log_time`` = the capture time in ns;
one JSON channel ``hrc/{cell}/labels`` with one message right after each frame and
telemetry batch: ``{"key", "seq", "t", "subject", "action", "action_id", "safety",
"contact", "contact_onset"}``; a metadata record ``hrc.twin`` (str -> str, with ``cell``).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import BinaryIO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from edge.errors import EdgeError
from shared.keys import KeyExprError, parse_key
from shared.vocab import Action, ContactType, DailyAction, SafetyState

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

PROFILE = "hrc"
METADATA_NAME = "hrc.twin"
_ACTIONS = {a.value for a in Action} | {a.value for a in DailyAction}
_NS = 1_000_000_000


class RecordingError(EdgeError):
    """A recording cannot be read or written (names the file)."""


def labels_topic(cell: str) -> str:
    """``hrc/{cell}/labels``: the labels channel (an MCAP topic, never a zenoh key)."""
    return f"hrc/{cell}/labels"


@dataclass(frozen=True)
class Label:
    """Ground truth of one frame or telemetry batch (``key`` and ``seq`` name the message)."""

    key: str
    seq: int
    t: float
    subject: str | None = None
    action: str | None = None
    action_id: int | None = None
    safety: SafetyState | None = None
    contact: ContactType | None = None
    contact_onset: float | None = None

    def to_json(self) -> bytes:
        return json.dumps(
            {f.name: getattr(self, f.name) for f in fields(self)},
            separators=(",", ":"),
            allow_nan=False,
        ).encode()

    @classmethod
    def from_json(cls, data: bytes) -> Label:
        """Parse one labels message; ``ValueError`` saying what is wrong."""
        obj = json.loads(data)
        names = [f.name for f in fields(cls)]
        if not isinstance(obj, dict) or set(obj) != set(names):
            got = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
            raise ValueError(f"label: expected the fields {names}, got {got}")
        if not isinstance(obj["key"], str) or isinstance(obj["seq"], bool):
            raise ValueError(f"label key/seq: expected str/int, got {obj['key']!r}/{obj['seq']!r}")
        if not isinstance(obj["seq"], int) or not isinstance(obj["t"], int | float):
            raise ValueError(f"label seq/t: expected int/number, got {obj['seq']!r}/{obj['t']!r}")
        if not math.isfinite(obj["t"]):
            raise ValueError(f"label t: expected a finite number, got {obj['t']!r}")
        if obj["action"] is not None and obj["action"] not in _ACTIONS:
            raise ValueError(f"label action: unknown {obj['action']!r}")
        safety = None if obj["safety"] is None else SafetyState(obj["safety"])
        contact = None if obj["contact"] is None else ContactType(obj["contact"])
        return cls(**{**obj, "t": float(obj["t"]), "safety": safety, "contact": contact})


@dataclass(frozen=True)
class WireMessage:
    """One recorded wire message: key, log time (ns), the exact msgpack payload."""

    key: str
    log_time_ns: int
    data: bytes

    @property
    def t(self) -> float:
        return self.log_time_ns / _NS


class RecordingWriter:
    """Writes one recording (context manager); times must not go backwards."""

    def __init__(self, path: str | Path, *, cell: str, metadata: dict[str, str]) -> None:
        self.path = Path(path)
        try:
            self._stream: BinaryIO = self.path.open("wb")
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot write the recording: {exc}") from exc
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="hrc")
        self._channels: dict[str, int] = {}
        self._labels = self._writer.register_channel(
            topic=labels_topic(cell), message_encoding="json", schema_id=0
        )
        self._last = 0
        self._writer.add_metadata(METADATA_NAME, {"cell": cell, **metadata})

    def _add(self, channel: int, t: float, data: bytes) -> None:
        ns = round(t * _NS)
        if ns < self._last:
            raise RecordingError(f"{self.path}: message at {t} s is before the previous one")
        self._last = ns
        self._writer.add_message(channel_id=channel, log_time=ns, publish_time=ns, data=data)

    def write_wire(self, key: str, t: float, data: bytes) -> None:
        if key not in self._channels:
            try:
                parse_key(key)
            except KeyExprError as exc:
                raise RecordingError(f"{self.path}: {exc}") from exc
            self._channels[key] = self._writer.register_channel(
                topic=key, message_encoding="msgpack", schema_id=0
            )
        self._add(self._channels[key], t, data)

    def write_label(self, label: Label) -> None:
        self._add(self._labels, label.t, label.to_json())

    def close(self) -> None:
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RecordingReader:
    """Reads a recording: ``info`` (the ``hrc.twin`` record), ``cell``, ``items()`` in file
    (= log) order. A file that is not a complete hrc recording is a ``RecordingError``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._stream: BinaryIO = self.path.open("rb")
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot open the recording: {exc}") from exc
        try:
            self._reader = make_reader(self._stream)
            header = self._reader.get_header()
            summary = self._reader.get_summary()
            metadata = {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
        except (McapError, ValueError, EOFError, OSError, KeyError, struct.error) as exc:
            self._stream.close()
            raise RecordingError(f"{self.path}: not a readable MCAP recording: {exc}") from exc
        if header.profile != PROFILE or summary is None or METADATA_NAME not in metadata:
            self._stream.close()
            raise RecordingError(f"{self.path}: not a complete hrc recording")
        self.metadata: dict[str, dict[str, str]] = metadata

    @property
    def info(self) -> dict[str, str]:
        return self.metadata[METADATA_NAME]

    @property
    def cell(self) -> str:
        return self.info["cell"]

    def items(self) -> Iterator[WireMessage | Label]:
        """Every message in file order: wire messages and labels as they were written."""
        try:
            for _, channel, message in self._reader.iter_messages(log_time_order=False):
                if channel.topic.endswith("/labels") and channel.message_encoding == "json":
                    try:
                        yield Label.from_json(message.data)
                    except ValueError as exc:
                        raise RecordingError(f"{self.path}: {channel.topic}: {exc}") from exc
                else:
                    yield WireMessage(channel.topic, message.log_time, bytes(message.data))
        except (McapError, EOFError, OSError, struct.error) as exc:
            raise RecordingError(f"{self.path}: cannot read the messages: {exc}") from exc

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> RecordingReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
