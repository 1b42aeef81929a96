"""Reader of the NTU RGB+D ``.skeleton`` text format (DESIGN.md section 4).

Layout, one record per line, whitespace-separated::

    <frame count>
    per frame:  <body count>
      per body: bodyID clippedEdges handLeftConfidence handLeftState handRightConfidence
                handRightState isRestricted leanX leanY trackingState
                <joint count>                                   (always 25)
                per joint: x y z depthX depthY colorX colorY
                           orientationW orientationX orientationY orientationZ trackingState

``x y z`` are Kinect v2 camera-space metres, ``depthX depthY`` pixels of the 512x424 depth
image, ``colorX colorY`` pixels of the 1920x1080 colour image, the orientation a unit
quaternion (w, x, y, z; all zeros for joints Kinect gives no orientation), the tracking state
0 not tracked, 1 inferred, 2 tracked.

The original files use CRLF line endings, copies often LF: both are read. Anything else
(a truncated file, a wrong count, a non-number, a non-finite value, a tracking state outside
0..2, text after the last frame) is a ``SourceError`` naming the file and the 1-based line.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edge.errors import SourceError
from shared.skeleton import NUM_JOINTS

__all__ = ["NtuBody", "read_ntu_skeleton"]

_BODY_INFO_FIELDS = 10
_JOINT_FIELDS = 12
#: Kinect v2 tracks at most six bodies; a larger count means a corrupt file.
_MAX_BODIES = 6
#: The longest NTU RGB+D clip is about 300 frames; this only guards against garbage counts.
_MAX_FRAMES = 100_000


@dataclass(frozen=True)
class NtuBody:
    """One tracked body in one frame, as the Kinect v2 SDK reported it."""

    body_id: str
    joints: np.ndarray  # (25, 3) float32, camera-space metres
    depth_px: np.ndarray  # (25, 2) float32, depth-image pixels (512x424)
    color_px: np.ndarray  # (25, 2) float32, colour-image pixels (1920x1080)
    orientation: np.ndarray  # (25, 4) float32, quaternion (w, x, y, z)
    tracking: np.ndarray  # (25,) uint8, 0 not tracked / 1 inferred / 2 tracked
    clipped_edges: int
    hand_left_confidence: int
    hand_left_state: int
    hand_right_confidence: int
    hand_right_state: int
    is_restricted: bool
    lean: tuple[float, float]  # (leanX, leanY), in [-1, 1] per the SDK
    body_tracking_state: int


class _Lines:
    """The file's lines with their 1-based numbers, for errors that say where."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        # splitlines() ends lines at \n, \r\n and \r alike, so CRLF and LF read the same.
        self._lines = text.splitlines()
        # Trailing blank lines (a final CRLF, an editor's newline) are not content.
        while self._lines and not self._lines[-1].strip():
            self._lines.pop()
        self._next = 0

    @property
    def line_no(self) -> int:
        """1-based number of the line last taken."""
        return self._next

    def take(self, what: str) -> list[str]:
        if self._next >= len(self._lines):
            raise SourceError(
                f"{self.path}: truncated: expected {what} at line {self._next + 1}, got end of file"
            )
        fields = self._lines[self._next].split()
        self._next += 1
        return fields

    def remaining(self) -> Iterator[tuple[int, str]]:
        for i in range(self._next, len(self._lines)):
            yield i + 1, self._lines[i]

    def error(self, message: str) -> SourceError:
        return SourceError(f"{self.path}: line {self.line_no}: {message}")


def _count(lines: _Lines, what: str, maximum: int) -> int:
    fields = lines.take(what)
    if len(fields) != 1:
        raise lines.error(f"expected {what} (one integer), got {len(fields)} fields")
    try:
        value = int(fields[0])
    except ValueError:
        raise lines.error(f"expected {what} (an integer), got {fields[0]!r}") from None
    if not 0 <= value <= maximum:
        raise lines.error(f"expected {what} in 0..{maximum}, got {value}")
    return value


def _ints(lines: _Lines, fields: list[str], what: str) -> list[int]:
    try:
        return [int(f) for f in fields]
    except ValueError:
        raise lines.error(f"expected integers for {what}, got {fields}") from None


def _floats(lines: _Lines, fields: list[str], what: str) -> list[float]:
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise lines.error(f"expected numbers for {what}, got {fields}") from None
    if not all(math.isfinite(v) for v in values):
        raise lines.error(f"expected finite numbers for {what}, got {fields}")
    return values


def _tracking_state(lines: _Lines, field: str, what: str) -> int:
    (state,) = _ints(lines, [field], what)
    if state not in (0, 1, 2):
        raise lines.error(f"expected {what} 0, 1 or 2, got {state}")
    return state


def _frozen(columns: np.ndarray) -> np.ndarray:
    out = np.ascontiguousarray(columns, dtype=np.float32)
    out.setflags(write=False)
    return out


def _body(lines: _Lines) -> NtuBody:
    info = lines.take("a body info line")
    if len(info) != _BODY_INFO_FIELDS:
        raise lines.error(
            f"expected a body info line of {_BODY_INFO_FIELDS} fields (bodyID clippedEdges "
            "handLeftConfidence handLeftState handRightConfidence handRightState isRestricted "
            f"leanX leanY trackingState), got {len(info)}"
        )
    body_id = info[0]
    clipped, hl_conf, hl_state, hr_conf, hr_state, restricted = _ints(
        lines, info[1:7], "the body info flags"
    )
    lean_x, lean_y = _floats(lines, info[7:9], "leanX leanY")
    body_state = _tracking_state(lines, info[9], "the body tracking state")

    n_joints = _count(lines, "a joint count", NUM_JOINTS)
    if n_joints != NUM_JOINTS:
        raise lines.error(f"expected {NUM_JOINTS} joints, got {n_joints}")
    values = np.empty((NUM_JOINTS, _JOINT_FIELDS - 1), dtype=np.float64)
    tracking = np.empty(NUM_JOINTS, dtype=np.uint8)
    for j in range(NUM_JOINTS):
        fields = lines.take(f"joint {j} of body {body_id}")
        if len(fields) != _JOINT_FIELDS:
            raise lines.error(
                f"expected a joint line of {_JOINT_FIELDS} fields (x y z depthX depthY colorX "
                "colorY orientationW orientationX orientationY orientationZ trackingState), "
                f"got {len(fields)}"
            )
        values[j] = _floats(lines, fields[:11], f"joint {j}")
        tracking[j] = _tracking_state(lines, fields[11], f"joint {j} tracking state")
    tracking.setflags(write=False)
    return NtuBody(
        body_id=body_id,
        joints=_frozen(values[:, 0:3]),
        depth_px=_frozen(values[:, 3:5]),
        color_px=_frozen(values[:, 5:7]),
        orientation=_frozen(values[:, 7:11]),
        tracking=tracking,
        clipped_edges=clipped,
        hand_left_confidence=hl_conf,
        hand_left_state=hl_state,
        hand_right_confidence=hr_conf,
        hand_right_state=hr_state,
        is_restricted=bool(restricted),
        lean=(lean_x, lean_y),
        body_tracking_state=body_state,
    )


def read_ntu_skeleton(path: str | Path) -> list[list[NtuBody]]:
    """Read a ``.skeleton`` file into frames, each a list of bodies (possibly empty).

    The arrays are read-only float32 (uint8 for tracking). Raises ``SourceError`` when the
    file cannot be read or does not follow the format, naming the line.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"{path}: cannot read the skeleton file: {exc}") from exc
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise SourceError(
            f"{path}: not an NTU .skeleton text file (non-ASCII byte at offset {exc.start})"
        ) from exc
    lines = _Lines(path, text)
    n_frames = _count(lines, "the frame count", _MAX_FRAMES)
    frames: list[list[NtuBody]] = []
    for _ in range(n_frames):
        n_bodies = _count(lines, f"the body count of frame {len(frames)}", _MAX_BODIES)
        frames.append([_body(lines) for _ in range(n_bodies)])
    for line_no, line in lines.remaining():
        if line.strip():
            raise SourceError(
                f"{path}: line {line_no}: expected end of file after {n_frames} frames, "
                f"got {line.strip()[:40]!r}"
            )
    return frames
