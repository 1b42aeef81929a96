"""The twin's recording format: one MCAP file of wire messages plus a labels channel.

This module needs only ``mcap`` and ``shared`` (never mujoco), so training, evaluation and
``hrc sim replay`` read recordings where no simulator is installed. ``docs/twin.md`` is the
format's reference; in short:

- profile ``hrc``; one channel per wire key (``shared.keys``: ``hrc/{cell}/camera/{cam}/frame``,
  ``.../calibration``, ``hrc/{cell}/robot/{robot}/joints``), message encoding ``msgpack``,
  no schema: each message is exactly the payload ``shared.wire`` encodes and the edge
  receives. ``log_time`` = ``publish_time`` = the message's capture time in nanoseconds (a
  telemetry batch: its last sample's time).
- one channel ``hrc/{cell}/labels`` (message encoding ``json``, a JSON Schema), never a zenoh
  key and never replayed: one ``Label`` per camera frame and per telemetry batch, written
  right after the message it labels.
- further JSON channels (``write_record``: message encoding ``json``, a JSON Schema each),
  never replayed: the edge's incident files (``edge.incidents``) keep its predictions, guard
  messages and the cloud's instructions this way.
- metadata records: ``hrc.twin`` (how the file was made: seed, subject, scenario, cameras...,
  strings as MCAP requires) and optional others (``hrc.twin.contacts``: the contact events).

Messages are written in non-decreasing log time, and ``RecordingReader`` yields them in file
order, which is therefore log order (equal times keep the order they were written in).
Errors are ``RecordingError`` naming the file.
"""

from __future__ import annotations

import json
import math
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from pydantic import TypeAdapter, ValidationError

from edge.errors import RecordingError
from shared.errors import KeyExprError
from shared.keys import parse_key
from shared.messages import Id
from shared.vocab import Action, ContactType, DailyAction, SafetyState

__all__ = [
    "LABELS_SCHEMA",
    "METADATA_NAME",
    "PROFILE",
    "Label",
    "Record",
    "RecordingReader",
    "RecordingWriter",
    "WireMessage",
    "labels_topic",
]

PROFILE = "hrc"
#: The metadata record that says how a recording was made (``hrc twin record`` arguments).
METADATA_NAME = "hrc.twin"
_LABELS_CHUNK = "labels"
_ACTIONS = {a.value for a in Action} | {a.value for a in DailyAction}
_NS = 1_000_000_000
_ID = TypeAdapter(Id)

#: JSON Schema of one labels message (what Foxglove shows; ``Label.from_json`` enforces it).
LABELS_SCHEMA: dict[str, Any] = {
    "title": "hrc.twin.Label",
    "type": "object",
    "additionalProperties": False,
    "required": [
        "key",
        "seq",
        "t",
        "subject",
        "action",
        "action_id",
        "safety",
        "contact",
        "contact_onset",
    ],
    "properties": {
        "key": {"type": "string", "description": "the wire key of the labelled message"},
        "seq": {"type": "integer", "minimum": 0},
        "t": {"type": "number", "description": "its capture time, seconds"},
        "subject": {"type": ["string", "null"]},
        "action": {"enum": [*sorted(_ACTIONS), None]},
        "action_id": {"type": ["integer", "null"], "minimum": 0},
        "safety": {"enum": [*[s.value for s in SafetyState], None]},
        "contact": {"enum": [*[c.value for c in ContactType], None]},
        "contact_onset": {"type": ["number", "null"]},
        "separation_m": {
            "type": ["number", "null"],
            "minimum": 0,
            "description": "a frame's true minimum distance between the person's and the "
            "robot's bodies (m, 0 when touching); null without a person in the cell",
        },
        "closest": {
            "type": ["array", "null"],
            "items": {"type": "string"},
            "minItems": 2,
            "maxItems": 2,
            "description": "the pair at that distance: [human body part, robot part]",
        },
    },
}
#: Fields added after the first recordings: optional on reading (absent = not recorded).
_LATER_FIELDS = ("separation_m", "closest")


def labels_topic(cell: str) -> str:
    """``hrc/{cell}/labels``: the labels channel (an MCAP topic only, not a zenoh key)."""
    try:
        _ID.validate_python(cell, strict=True)
    except ValidationError:
        raise RecordingError(
            f"cell id: expected 1-64 characters of A-Za-z0-9_.-, got {cell!r}"
        ) from None
    return f"hrc/{cell}/{_LABELS_CHUNK}"


def _is_labels_topic(topic: str) -> bool:
    parts = topic.split("/")
    return len(parts) == 3 and parts[0] == "hrc" and parts[2] == _LABELS_CHUNK


@dataclass(frozen=True)
class Label:
    """Ground truth of one camera frame or telemetry batch (``key``, ``seq``, ``t`` name it).

    ``action`` is a ``shared.vocab.Action`` or ``DailyAction`` value, ``action_id`` the same
    for every message of one action instance; ``safety`` the frame camera's safety state;
    ``contact`` the contact type of a batch's last sample and ``contact_onset`` when that
    contact began (seconds); ``separation_m`` and ``closest`` a frame's true minimum
    distance between the person's and the robot's bodies and the pair of parts at it (the
    separation monitor's ground truth). Any of them is None where it does not apply (a frame
    has no contact, a batch no safety state, a transition no action, an empty cell no
    separation).
    """

    key: str
    seq: int
    t: float
    subject: str | None = None
    action: str | None = None
    action_id: int | None = None
    safety: SafetyState | None = None
    contact: ContactType | None = None
    contact_onset: float | None = None
    separation_m: float | None = None
    closest: tuple[str, str] | None = None

    def to_json(self) -> bytes:
        """The labels message: compact JSON, keys in the schema's order."""
        return json.dumps(
            {f.name: getattr(self, f.name) for f in fields(self)},
            separators=(",", ":"),
            allow_nan=False,
        ).encode()

    @classmethod
    def from_json(cls, data: bytes) -> Label:
        """Parse and validate one labels message; ``ValueError`` saying what is wrong."""
        obj = json.loads(data)
        names = [f.name for f in fields(cls)]
        required = set(names) - set(_LATER_FIELDS)
        if not isinstance(obj, dict) or not required <= set(obj) or not set(obj) <= set(names):
            got = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
            raise ValueError(f"label: expected the fields {names}, got {got}")
        obj = {name: obj.get(name) for name in names}
        _check(obj, "key", str, optional=False)
        _check(obj, "seq", int, optional=False)
        _check(obj, "t", float, optional=False)
        _check(obj, "subject", str)
        _check(obj, "action_id", int)
        _check(obj, "contact_onset", float)
        _check(obj, "separation_m", float)
        closest = obj["closest"]
        if closest is not None:
            if not (
                isinstance(closest, list)
                and len(closest) == 2
                and all(isinstance(c, str) for c in closest)
            ):
                raise ValueError(
                    f"label closest: expected [human part, robot part], got {closest!r}"
                )
            closest = (closest[0], closest[1])
        separation = None if obj["separation_m"] is None else float(obj["separation_m"])
        if separation is not None and not (math.isfinite(separation) and separation >= 0):
            raise ValueError(f"label separation_m: expected a distance >= 0, got {separation!r}")
        if obj["action"] is not None and obj["action"] not in _ACTIONS:
            raise ValueError(
                f"label action: expected one of {sorted(_ACTIONS)}, got {obj['action']!r}"
            )
        safety = None if obj["safety"] is None else SafetyState(obj["safety"])
        contact = None if obj["contact"] is None else ContactType(obj["contact"])
        return cls(
            **{
                **obj,
                "t": float(obj["t"]),
                "safety": safety,
                "contact": contact,
                "separation_m": separation,
                "closest": closest,
            }
        )


def _check(obj: dict[str, Any], name: str, kind: type, optional: bool = True) -> None:
    value = obj[name]
    if value is None and optional:
        return
    ok = (
        isinstance(value, int | float) and math.isfinite(value)
        if kind is float
        else isinstance(value, kind)
    )
    if isinstance(value, bool) or not ok:
        raise ValueError(f"label {name}: expected {kind.__name__}, got {value!r}")


@dataclass(frozen=True)
class WireMessage:
    """One recorded wire message: its key, log time (ns) and the exact msgpack payload."""

    key: str
    log_time_ns: int
    data: bytes

    @property
    def t(self) -> float:
        return self.log_time_ns / _NS


@dataclass(frozen=True)
class Record:
    """One message of a JSON channel other than the labels (``write_record``): its topic,
    log time (ns) and the JSON bytes."""

    topic: str
    log_time_ns: int
    data: bytes

    @property
    def t(self) -> float:
        return self.log_time_ns / _NS


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise RecordingError(f"log time: expected finite seconds >= 0, got {t!r}")
    return round(t * _NS)


class RecordingWriter:
    """Writes one recording; use as a context manager (``close`` finishes the MCAP summary).

    ``write_wire`` takes encoded payloads (``shared.wire.encode_*``) on their wire keys and
    ``write_label`` the labels, ``write_record`` JSON messages on a channel of their own with
    a JSON Schema; times must not go backwards. ``metadata`` becomes the ``hrc.twin`` record
    (str -> str); ``labels=False`` leaves out the labels channel (a file without ground
    truth). The file is zstd-compressed in 4 MiB chunks; a writer that is not closed leaves
    a file without a summary (readers refuse it as truncated).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        cell: str,
        metadata: dict[str, str],
        labels: bool = True,
        library: str = "hrc-twin",
    ) -> None:
        self.path = Path(path)
        try:
            self._stream: BinaryIO = self.path.open("wb")
        except OSError as exc:
            raise RecordingError(f"{self.path}: cannot write the recording: {exc}") from exc
        self._writer = Writer(
            self._stream, chunk_size=4 * 1024 * 1024, compression=CompressionType.ZSTD
        )
        self._writer.start(profile=PROFILE, library=library)
        self._channels: dict[str, int] = {}
        self._records: dict[str, int] = {}
        self._labels_topic = labels_topic(cell)
        self._labels_channel: int | None = None
        if labels:
            schema = self._writer.register_schema(
                name="hrc.twin.Label",
                encoding="jsonschema",
                data=json.dumps(LABELS_SCHEMA, sort_keys=True).encode(),
            )
            self._labels_channel = self._writer.register_channel(
                topic=self._labels_topic, message_encoding="json", schema_id=schema
            )
        self._last_ns = 0
        self.counts: Counter[str] = Counter()
        self.bytes = 0
        self.add_metadata(METADATA_NAME, metadata)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (MCAP allows string values only)."""
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise RecordingError(f"metadata {name}: expected str -> str, got {data!r:.200}")
        self._writer.add_metadata(name, data)

    def _add(self, channel: int, topic: str, log_time_ns: int, data: bytes) -> None:
        if log_time_ns < self._last_ns:
            raise RecordingError(
                f"{self.path}: {topic} at {log_time_ns} ns is before the previous message "
                f"({self._last_ns} ns): write in time order"
            )
        self._last_ns = log_time_ns
        self._writer.add_message(
            channel_id=channel,
            log_time=log_time_ns,
            publish_time=log_time_ns,
            data=data,
            sequence=self.counts[topic],
        )
        self.counts[topic] += 1
        self.bytes += len(data)

    def write_wire(self, key: str, t: float, data: bytes) -> None:
        """One wire payload on its key at capture time ``t`` (seconds)."""
        channel = self._channels.get(key)
        if channel is None:
            try:
                parse_key(key)
            except KeyExprError as exc:
                raise RecordingError(f"{self.path}: {exc}") from exc
            channel = self._writer.register_channel(
                topic=key, message_encoding="msgpack", schema_id=0
            )
            self._channels[key] = channel
        self._add(channel, key, _ns(t), data)

    def write_label(self, label: Label) -> None:
        if self._labels_channel is None:
            raise RecordingError(f"{self.path}: written without a labels channel")
        self._add(self._labels_channel, self._labels_topic, _ns(label.t), label.to_json())

    def write_record(
        self, topic: str, t: float, data: bytes, *, schema_name: str, schema: dict[str, Any]
    ) -> None:
        """One JSON message on ``topic`` at ``t`` (seconds); the channel is registered with
        ``schema`` (JSON Schema, what Foxglove reads) on its first message."""
        channel = self._records.get(topic)
        if channel is None:
            if topic in self._channels or topic == self._labels_topic:
                raise RecordingError(f"{self.path}: {topic} is not a record channel")
            schema_id = self._writer.register_schema(
                name=schema_name,
                encoding="jsonschema",
                data=json.dumps(schema, sort_keys=True).encode(),
            )
            channel = self._records[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        self._add(channel, topic, _ns(t), data)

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
    """Reads a recording: ``metadata``, ``counts`` per topic, ``messages()``, ``labels()``.

    Opening reads the summary (a truncated file or one that is not MCAP is refused);
    iteration streams from disk. ``items()`` yields ``WireMessage``, ``Label`` and ``Record``
    in log order; ``wire_topics`` are the channels a replay publishes (msgpack wire keys).
    """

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
            raise RecordingError(
                f"{self.path}: not a complete hrc recording (profile {header.profile!r}, "
                f"summary {'present' if summary else 'missing: truncated?'}, metadata "
                f"{sorted(metadata)})"
            )
        self.metadata: dict[str, dict[str, str]] = metadata
        stats = summary.statistics
        channels = summary.channels
        self.counts: dict[str, int] = {
            channels[cid].topic: n
            for cid, n in (stats.channel_message_counts if stats else {}).items()
        }
        self.topics: list[str] = sorted(c.topic for c in channels.values())
        self._record_topics = {
            c.topic
            for c in channels.values()
            if c.message_encoding == "json" and not _is_labels_topic(c.topic)
        }
        self.wire_topics: list[str] = sorted(
            c.topic for c in channels.values() if c.message_encoding == "msgpack"
        )
        #: topic -> (schema name, encoding) of every channel with a schema
        self.schemas: dict[str, tuple[str, str]] = {
            c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding)
            for c in channels.values()
            if c.schema_id in summary.schemas
        }
        self.start_ns = stats.message_start_time if stats else 0
        self.end_ns = stats.message_end_time if stats else 0

    @property
    def info(self) -> dict[str, str]:
        """The ``hrc.twin`` metadata record."""
        return self.metadata[METADATA_NAME]

    @property
    def cell(self) -> str:
        return self.info["cell"]

    def items(self) -> Iterator[WireMessage | Label | Record]:
        """Every message in log order: wire messages, labels and records as written."""
        last = -1
        try:
            for _, channel, message in self._reader.iter_messages(log_time_order=False):
                if message.log_time < last:
                    raise RecordingError(
                        f"{self.path}: {channel.topic} goes back in time at {message.log_time} ns"
                    )
                last = message.log_time
                if _is_labels_topic(channel.topic):
                    try:
                        yield Label.from_json(message.data)
                    except ValueError as exc:
                        raise RecordingError(f"{self.path}: {channel.topic}: {exc}") from exc
                elif channel.topic in self._record_topics:
                    yield Record(channel.topic, message.log_time, bytes(message.data))
                else:
                    yield WireMessage(channel.topic, message.log_time, bytes(message.data))
        except (McapError, EOFError, OSError, struct.error) as exc:
            raise RecordingError(f"{self.path}: cannot read the messages: {exc}") from exc

    def messages(self) -> Iterator[WireMessage]:
        """The wire messages in log order (what ``hrc sim replay`` publishes)."""
        return (m for m in self.items() if isinstance(m, WireMessage))

    def labels(self) -> Iterator[Label]:
        return (m for m in self.items() if isinstance(m, Label))

    def records(self) -> Iterator[Record]:
        """The JSON records (``write_record``) in log order; never replayed."""
        return (m for m in self.items() if isinstance(m, Record))

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> RecordingReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
