"""Zenoh key expressions of the cell: one table, builders, parsers and subscription wildcards.

    hrc/{cell}/camera/{camera}/frame          shared.wire Frame
    hrc/{cell}/camera/{camera}/calibration    shared.wire calibration
    hrc/{cell}/robot/{robot}/joints           shared.wire JointSamples
    hrc/{cell}/robot/{robot}/calibration      shared.wire RobotCalibration
    hrc/{cell}/edge/{edge}/prediction         shared.messages Prediction (JSON)
    hrc/{cell}/guard                          shared.guard GuardMessage (JSON)

The calibration stream is published by cameras and by robots; ``key``, ``wildcard`` and
``StreamKey`` take the node kind (``kind``), which defaults to the stream's first publisher
(``camera`` for calibration), so camera code reads as before. The guard key has no node
chunk (every edge of a cell publishes on it; the message names its edge): ``guard_key`` and
``parse_guard_key``.

Ids follow ``shared.messages.Id`` (1-64 characters of ``A-Za-z0-9_.-``), so a key never
holds zenoh's special characters (``* $ ? # /``). Builders and parsers raise ``KeyExprError``.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import TypeAdapter, ValidationError

from shared.errors import KeyExprError
from shared.messages import Id
from shared.vocab import StrEnum

__all__ = [
    "ROOT",
    "Stream",
    "StreamKey",
    "camera_calibration_key",
    "camera_frame_key",
    "edge_prediction_key",
    "guard_key",
    "key",
    "parse_guard_key",
    "parse_key",
    "robot_calibration_key",
    "robot_joints_key",
    "wildcard",
]

ROOT = "hrc"

_ID = TypeAdapter(Id)


class Stream(StrEnum):
    """The streams of a cell; the value is the key's last chunk."""

    FRAME = "frame"
    CALIBRATION = "calibration"
    JOINTS = "joints"
    PREDICTION = "prediction"


#: For each stream, the kinds of node that publish it (the key's third chunk); the first is
#: the default where a kind is not given.
_NODES: dict[Stream, tuple[str, ...]] = {
    Stream.FRAME: ("camera",),
    Stream.CALIBRATION: ("camera", "robot"),
    Stream.JOINTS: ("robot",),
    Stream.PREDICTION: ("edge",),
}
#: The last chunk of the cell's guard key (``hrc/{cell}/guard``).
GUARD = "guard"


@dataclass(frozen=True)
class StreamKey:
    """A parsed key: which stream, which cell, which node (camera, robot or edge id), and the
    node's kind (``camera``, ``robot`` or ``edge``; empty: the stream's default)."""

    stream: Stream
    cell: str
    node: str
    kind: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", _kind(Stream(self.stream), self.kind or None))

    def __str__(self) -> str:
        return key(self.stream, self.cell, self.node, kind=self.kind)


def _check_id(what: str, value: str) -> str:
    try:
        return _ID.validate_python(value, strict=True)
    except ValidationError:
        raise KeyExprError(
            f"{what} id: expected 1-64 characters of A-Za-z0-9_.-, got {value!r}"
        ) from None


def _kind(stream: Stream, kind: str | None) -> str:
    kinds = _NODES[stream]
    if kind is None:
        return kinds[0]
    if kind not in kinds:
        raise KeyExprError(f"{stream.value!r} is published by {list(kinds)}, not {kind!r}")
    return kind


def key(stream: Stream | str, cell: str, node: str, *, kind: str | None = None) -> str:
    """The key of ``stream`` published by ``node`` (a ``kind`` node; default: the stream's
    first publisher) in ``cell``."""
    stream = _stream(stream)
    kind = _kind(stream, kind)
    return f"{ROOT}/{_check_id('cell', cell)}/{kind}/{_check_id(kind, node)}/{stream}"


def camera_frame_key(cell: str, camera: str) -> str:
    return key(Stream.FRAME, cell, camera)


def camera_calibration_key(cell: str, camera: str) -> str:
    return key(Stream.CALIBRATION, cell, camera)


def robot_joints_key(cell: str, robot: str) -> str:
    return key(Stream.JOINTS, cell, robot)


def robot_calibration_key(cell: str, robot: str) -> str:
    return key(Stream.CALIBRATION, cell, robot, kind="robot")


def guard_key(cell: str) -> str:
    """``hrc/{cell}/guard``: the separation guard every edge of the cell publishes."""
    return f"{ROOT}/{_check_id('cell', cell)}/{GUARD}"


def parse_guard_key(key_expr: str) -> str:
    """The cell of a concrete guard key; ``KeyExprError`` for any other key."""
    text = str(key_expr)
    chunks = text.split("/")
    if len(chunks) != 3 or chunks[0] != ROOT or chunks[2] != GUARD:
        raise KeyExprError(f"key: expected hrc/{{cell}}/{GUARD}, got {text!r}")
    return _check_id("cell", chunks[1])


def edge_prediction_key(cell: str, edge: str) -> str:
    return key(Stream.PREDICTION, cell, edge)


def wildcard(
    stream: Stream | str,
    cell: str | None = None,
    node: str | None = None,
    *,
    kind: str | None = None,
) -> str:
    """A subscription key: ``None`` for a chunk means every id (``*``).

    ``wildcard(Stream.FRAME)`` is ``hrc/*/camera/*/frame``; ``wildcard(Stream.JOINTS, "c1")``
    is ``hrc/c1/robot/*/joints``; ``wildcard(Stream.CALIBRATION, kind="robot")`` is
    ``hrc/*/robot/*/calibration`` (without ``kind``: the cameras').
    """
    stream = _stream(stream)
    kind = _kind(stream, kind)
    cell_chunk = "*" if cell is None else _check_id("cell", cell)
    node_chunk = "*" if node is None else _check_id(kind, node)
    return f"{ROOT}/{cell_chunk}/{kind}/{node_chunk}/{stream}"


def parse_key(key_expr: str) -> StreamKey:
    """The stream, cell and node of a concrete key (e.g. a received sample's ``key_expr``)."""
    text = str(key_expr)
    chunks = text.split("/")
    expected = "hrc/{cell}/{camera|robot|edge}/{id}/{frame|calibration|joints|prediction}"
    if len(chunks) != 5 or chunks[0] != ROOT:
        raise KeyExprError(f"key: expected {expected}, got {text!r}")
    _, cell, kind, node, last = chunks
    try:
        stream = Stream(last)
    except ValueError:
        raise KeyExprError(f"key: expected {expected}, got {text!r}") from None
    if kind not in _NODES[stream]:
        by = " or ".join(_NODES[stream])
        raise KeyExprError(
            f"key: {stream.value!r} is published by a {by}, got {kind!r} in {text!r}"
        )
    return StreamKey(stream, _check_id("cell", cell), _check_id(kind, node), kind)


def _stream(stream: Stream | str) -> Stream:
    try:
        return Stream(stream)
    except ValueError:
        raise KeyExprError(
            f"stream: expected one of {[s.value for s in Stream]}, got {stream!r}"
        ) from None
