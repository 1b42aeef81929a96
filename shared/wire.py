"""The zenoh wire contract, schema version 1: camera frames, robot telemetry, calibration.

Every payload is one msgpack map (``docs/wire.md`` is the contract for node developers).
Encoders and decoders live here once; sources and the edge ingest both use them.

- Frame (``hrc/{cell}/camera/{camera}/frame``): ``v``, ``seq``, ``t``, ``rgb``, optional
  ``depth``, ``bodies``, optional ``calibration_id``. Images stay encoded bytes here (no cv2 in
  ``shared``); ``edge.images`` turns them into pixels.
- Joints (``hrc/{cell}/robot/{robot}/joints``): ``v``, ``seq``, ``n`` and five little-endian
  byte blobs: ``t`` float64 [n], ``tau_j`` ``tau_ext`` ``q`` ``dq`` float32 [n, 7].
- Calibration (``hrc/{cell}/camera/{camera}/calibration``): ``v`` and ``calibration``, the
  JSON-mode dump of a ``shared.calibration.Calibration`` (validated back into one).
- Robot calibration (``hrc/{cell}/robot/{robot}/calibration``): ``v``, ``robot_id``,
  ``model``, ``world_from_robot_base`` (4 rows of 4 floats, rigid), ``calibration_id``
  (a ``shared.calibration.RobotCalibration``).

Versioning: ``v`` names the exact field set. Unknown fields are refused (a typo is an error,
not a silent default); any change to the fields is a new ``v``, and a decoder refuses a
version it does not know, saying which ones it reads.

Decoders raise ``WireError`` saying what was wrong and what was expected, with a
``WireReason`` code (what the edge counts dropped payloads by); nothing else escapes them for
any input bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, cast

import msgpack
import numpy as np
from pydantic import ValidationError

from shared.calibration import Calibration, RobotCalibration
from shared.errors import HrcError
from shared.skeleton import NUM_JOINTS
from shared.vocab import StrEnum  # enum.StrEnum from 3.11; robot bridges may run 3.10

__all__ = [
    "DEPTH_ENCODINGS",
    "MAX_BODIES",
    "MAX_CALIBRATION_BYTES",
    "MAX_FRAME_BYTES",
    "MAX_IMAGE_SIDE",
    "MAX_JOINTS_BYTES",
    "MAX_JOINT_SAMPLES",
    "RGB_ENCODINGS",
    "ROBOT_DOF",
    "SCHEMA_VERSION",
    "Body",
    "Frame",
    "Image",
    "JointSamples",
    "WireError",
    "WireReason",
    "decode_calibration",
    "decode_frame",
    "decode_joints",
    "decode_robot_calibration",
    "encode_calibration",
    "encode_frame",
    "encode_joints",
    "encode_robot_calibration",
]

SCHEMA_VERSION = 1
#: Widest or tallest image accepted, pixels (an 8K sensor still fits).
MAX_IMAGE_SIDE = 8192
#: Largest frame payload; a raw 1920x1080 RGB frame is 6.2 MB, raw 4K 25 MB.
MAX_FRAME_BYTES = 64 * 1024 * 1024
#: Kinect v2 and Azure Kinect track at most six bodies.
MAX_BODIES = 6
#: Most telemetry samples in one batch: 10 s at 200 Hz.
MAX_JOINT_SAMPLES = 2000
MAX_JOINTS_BYTES = 1024 * 1024
MAX_CALIBRATION_BYTES = 256 * 1024
#: Joints of the robot arm (Franka Panda, UR5 + 1): every telemetry vector has seven entries.
ROBOT_DOF = 7
#: Ids of bodies and calibrations; longer strings are refused.
MAX_ID_LENGTH = 128

RGB_ENCODINGS = ("jpeg", "png", "raw")
DEPTH_ENCODINGS = ("png", "raw")
_MAGIC = {"jpeg": b"\xff\xd8\xff", "png": b"\x89PNG\r\n\x1a\n"}
_F32 = np.dtype("<f4")
_F64 = np.dtype("<f8")
_TELEMETRY = ("tau_j", "tau_ext", "q", "dq")


class WireReason(StrEnum):
    """Why a payload is not a valid message: the ``reason`` label of the edge's drop counters
    (``hrc_edge_frames_dropped_total{reason}``, docs/edge.md)."""

    TRUNCATED = "truncated"  # not a complete msgpack message
    BAD_VERSION = "bad_version"
    MISSING_FIELD = "missing_field"
    UNKNOWN_FIELD = "unknown_field"
    NON_FINITE = "non_finite"  # NaN or infinity in joints, pixels or times
    BAD_SHAPE = "bad_shape"  # byte counts, array shapes, sizes that disagree
    TOO_LARGE = "too_large"  # payload, image side, body or sample count above the bounds
    BAD_TYPE = "bad_type"  # a value of the wrong type
    BAD_IMAGE = "bad_image"  # image bytes that are not the declared encoding or do not decode
    INVALID = "invalid"  # anything else (out of range, not increasing, ...)


class WireError(HrcError):
    """A payload is not a valid message of this contract (the message says what and where;
    ``reason`` says which kind of problem, as a ``WireReason``)."""

    def __init__(self, message: str, reason: WireReason = WireReason.INVALID) -> None:
        super().__init__(message)
        self.reason = WireReason(reason)


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _finite_array(name: str, value: Any, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    try:
        array = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise WireError(
            f"{name}: expected numbers of shape {shape}, got {exc}", WireReason.BAD_TYPE
        ) from exc
    if array.shape != shape:
        raise WireError(f"{name}: expected shape {shape}, got {array.shape}", WireReason.BAD_SHAPE)
    if not np.isfinite(array).all():
        raise WireError(
            f"{name}: expected finite numbers, got NaN or infinity", WireReason.NON_FINITE
        )
    return _readonly(array.astype(dtype.newbyteorder("="), copy=False))


@dataclass(frozen=True)
class Image:
    """An encoded image: ``jpeg``/``png`` file bytes, or ``raw`` row-major pixels.

    Colour ``raw`` is 8-bit RGB (w*h*3 bytes); depth ``raw`` is uint16 little-endian
    millimetres (w*h*2 bytes). The declared size must match the pixels (checked on decode
    to pixels, in ``edge.images``).
    """

    encoding: Literal["jpeg", "png", "raw"]
    width: int
    height: int
    data: bytes

    def __post_init__(self) -> None:
        if self.encoding not in RGB_ENCODINGS:
            raise WireError(
                f"image encoding: expected one of {RGB_ENCODINGS}, got {self.encoding!r}",
                WireReason.BAD_IMAGE,
            )
        for side in ("width", "height"):
            value = _count(f"image {side}", getattr(self, side), 1, MAX_IMAGE_SIDE)
            object.__setattr__(self, side, value)
        if not isinstance(self.data, bytes):
            raise WireError(
                f"image data: expected bytes, got {type(self.data).__name__}", WireReason.BAD_TYPE
            )
        magic = _MAGIC.get(self.encoding)
        if magic is not None and not self.data.startswith(magic):
            raise WireError(
                f"image data: expected {self.encoding} file bytes, got another format",
                WireReason.BAD_IMAGE,
            )

    def _check_raw(self, name: str, channel_bytes: int) -> None:
        expected = self.width * self.height * channel_bytes
        if self.encoding == "raw" and len(self.data) != expected:
            raise WireError(
                f"{name}.data: expected {expected} bytes for raw {self.width}x{self.height}"
                f"x{channel_bytes}, got {len(self.data)}",
                WireReason.BAD_SHAPE,
            )


@dataclass(frozen=True, eq=False)
class Body:
    """One skeleton: 25 NTU-order joints in camera metres, optional colour pixels, states."""

    id: str
    joints: np.ndarray  # (25, 3) float32, camera-space metres
    tracked: np.ndarray  # (25,) uint8: 0 not tracked, 1 inferred, 2 tracked
    pixels: np.ndarray | None = None  # (25, 2) float32 colour-image pixels (x right, y down)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not 1 <= len(self.id) <= MAX_ID_LENGTH:
            raise WireError(
                f"body id: expected a string of 1..{MAX_ID_LENGTH}, got {self.id!r}",
                WireReason.BAD_TYPE if not isinstance(self.id, str) else WireReason.INVALID,
            )
        object.__setattr__(
            self, "joints", _finite_array("body joints", self.joints, (NUM_JOINTS, 3), _F32)
        )
        if self.pixels is not None:
            pixels = _finite_array("body pixels", self.pixels, (NUM_JOINTS, 2), _F32)
            object.__setattr__(self, "pixels", pixels)
        tracked = np.asarray(self.tracked)
        if tracked.shape != (NUM_JOINTS,):
            raise WireError(
                f"body tracked: expected shape ({NUM_JOINTS},), got {tracked.shape}",
                WireReason.BAD_SHAPE,
            )
        if not np.isin(tracked, (0, 1, 2)).all():
            bad = sorted({int(x) for x in np.ravel(tracked)} - {0, 1, 2})
            raise WireError(f"body tracked: expected states 0, 1 or 2, got {bad}")
        object.__setattr__(self, "tracked", _readonly(tracked.astype(np.uint8)))


@dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame: capture time ``t`` (Unix seconds), colour image, bodies."""

    seq: int
    t: float
    rgb: Image
    bodies: tuple[Body, ...] = ()
    depth: Image | None = None  # 16-bit millimetres, ``png`` or ``raw``
    calibration_id: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "seq", _count("frame seq", self.seq, 0, 2**64 - 1))
        object.__setattr__(self, "t", _time("frame t", self.t))
        if not isinstance(self.rgb, Image):
            raise WireError(
                f"frame rgb: expected an Image, got {type(self.rgb).__name__}", WireReason.BAD_TYPE
            )
        self.rgb._check_raw("rgb", 3)
        if self.depth is not None:
            if not isinstance(self.depth, Image) or self.depth.encoding not in DEPTH_ENCODINGS:
                raise WireError(
                    f"frame depth: expected a png or raw Image, got {self.depth!r:.60}",
                    WireReason.BAD_IMAGE,
                )
            self.depth._check_raw("depth", 2)
        bodies = tuple(self.bodies)
        if len(bodies) > MAX_BODIES:
            raise WireError(
                f"frame bodies: expected at most {MAX_BODIES}, got {len(bodies)}",
                WireReason.TOO_LARGE,
            )
        if not all(isinstance(b, Body) for b in bodies):
            raise WireError("frame bodies: expected Body items", WireReason.BAD_TYPE)
        object.__setattr__(self, "bodies", bodies)
        cid = self.calibration_id
        if cid is not None and (not isinstance(cid, str) or not 1 <= len(cid) <= MAX_ID_LENGTH):
            raise WireError(
                f"frame calibration_id: expected a string of 1..{MAX_ID_LENGTH}, got {cid!r}"
            )


@dataclass(frozen=True, eq=False)
class JointSamples:
    """A batch of robot telemetry samples, oldest first, times strictly increasing.

    ``t`` float64 [n] Unix seconds; ``tau_j`` measured joint torques and ``tau_ext`` estimated
    external torques (N m), ``q`` positions (rad), ``dq`` velocities (rad/s): float32 [n, 7].
    """

    seq: int
    t: np.ndarray
    tau_j: np.ndarray
    tau_ext: np.ndarray
    q: np.ndarray
    dq: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "seq", _count("joints seq", self.seq, 0, 2**64 - 1))
        t = np.asarray(self.t)
        n = t.shape[0] if t.ndim == 1 else -1
        if not 1 <= n <= MAX_JOINT_SAMPLES:
            raise WireError(
                f"joints t: expected shape (n,) with n in 1..{MAX_JOINT_SAMPLES}, got {t.shape}",
                WireReason.BAD_SHAPE,
            )
        t = _finite_array("joints t", t, (n,), _F64)
        if n > 1 and not (np.diff(t) > 0).all():
            i = int(np.argmin(np.diff(t) > 0))
            raise WireError(
                f"joints t: expected strictly increasing times, got t[{i + 1}]={t[i + 1]!r} "
                f"after t[{i}]={t[i]!r}"
            )
        if t[0] < 0:
            raise WireError(f"joints t: expected Unix seconds >= 0, got {t[0]!r}")
        object.__setattr__(self, "t", t)
        for name in _TELEMETRY:
            value = _finite_array(f"joints {name}", getattr(self, name), (n, ROBOT_DOF), _F32)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _is_int(value: Any) -> bool:
    # bool is an int in Python, never a number on this wire.
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _count(name: str, value: Any, low: int, high: int) -> int:
    if not _is_int(value) or not low <= value <= high:
        reason = (
            WireReason.BAD_TYPE
            if not _is_int(value)
            else WireReason.TOO_LARGE
            if value > high
            else WireReason.INVALID
        )
        raise WireError(f"{name}: expected an integer {low}..{high}, got {value!r}", reason)
    return int(value)


def _time(name: str, value: Any) -> float:
    is_number = _is_int(value) or isinstance(value, float | np.floating)
    if not is_number or not math.isfinite(value) or value < 0:
        reason = (
            WireReason.BAD_TYPE
            if not is_number
            else WireReason.NON_FINITE
            if not math.isfinite(value)
            else WireReason.INVALID
        )
        raise WireError(f"{name}: expected finite Unix seconds >= 0, got {value!r}", reason)
    return float(value)


# --- encoding -----------------------------------------------------------------------------


def _image_map(image: Image) -> dict[str, Any]:
    return {
        "encoding": image.encoding,
        "width": image.width,
        "height": image.height,
        "data": image.data,
    }


def _body_map(body: Body) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": body.id,
        "joints": body.joints.astype(_F32).tobytes(),
        "tracked": body.tracked.tobytes(),
    }
    if body.pixels is not None:
        out["pixels"] = body.pixels.astype(_F32).tobytes()
    return out


def encode_frame(frame: Frame) -> bytes:
    """The msgpack bytes of ``frame`` (schema ``v`` 1); optional fields left out when None."""
    out: dict[str, Any] = {
        "v": SCHEMA_VERSION,
        "seq": frame.seq,
        "t": frame.t,
        "rgb": _image_map(frame.rgb),
        "bodies": [_body_map(b) for b in frame.bodies],
    }
    if frame.depth is not None:
        out["depth"] = _image_map(frame.depth)
    if frame.calibration_id is not None:
        out["calibration_id"] = frame.calibration_id
    data: bytes = msgpack.packb(out, use_bin_type=True)
    if len(data) > MAX_FRAME_BYTES:
        raise WireError(
            f"frame: encoded size {len(data)} exceeds {MAX_FRAME_BYTES} bytes",
            WireReason.TOO_LARGE,
        )
    return data


def encode_joints(samples: JointSamples) -> bytes:
    """The msgpack bytes of a telemetry batch (schema ``v`` 1)."""
    out: dict[str, Any] = {
        "v": SCHEMA_VERSION,
        "seq": samples.seq,
        "n": len(samples),
        "t": samples.t.astype(_F64).tobytes(),
    }
    for name in _TELEMETRY:
        out[name] = getattr(samples, name).astype(_F32).tobytes()
    return cast(bytes, msgpack.packb(out, use_bin_type=True))


def encode_calibration(calibration: Calibration) -> bytes:
    """The msgpack of a ``shared.calibration.Calibration`` (its JSON-mode dump)."""
    if not isinstance(calibration, Calibration):
        raise WireError(
            f"calibration: expected a Calibration, got {type(calibration).__name__}",
            WireReason.BAD_TYPE,
        )
    payload = {"v": SCHEMA_VERSION, "calibration": calibration.model_dump(mode="json")}
    data: bytes = msgpack.packb(payload, use_bin_type=True)
    if len(data) > MAX_CALIBRATION_BYTES:
        raise WireError(
            f"calibration: {len(data)} bytes exceeds {MAX_CALIBRATION_BYTES}", WireReason.TOO_LARGE
        )
    return data


def encode_robot_calibration(calibration: RobotCalibration) -> bytes:
    """The msgpack of a ``shared.calibration.RobotCalibration`` (its fields beside ``v``)."""
    if not isinstance(calibration, RobotCalibration):
        raise WireError(
            f"robot calibration: expected a RobotCalibration, got {type(calibration).__name__}",
            WireReason.BAD_TYPE,
        )
    payload = {"v": SCHEMA_VERSION, **calibration.model_dump(mode="json")}
    return cast(bytes, msgpack.packb(payload, use_bin_type=True))


# --- decoding -----------------------------------------------------------------------------


def _unpack(data: Any, what: str, max_bytes: int) -> dict[str, Any]:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise WireError(f"{what}: expected bytes, got {type(data).__name__}", WireReason.BAD_TYPE)
    if len(data) > max_bytes:
        raise WireError(
            f"{what}: payload of {len(data)} bytes exceeds {max_bytes}", WireReason.TOO_LARGE
        )
    try:
        obj = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=True,
            max_str_len=4096,
            max_array_len=1024,
            max_map_len=256,
            max_ext_len=0,
            max_bin_len=max_bytes,
        )
    except (
        ValueError,
        TypeError,
        msgpack.ExtraData,
        msgpack.FormatError,
        msgpack.StackError,
    ) as exc:
        raise WireError(
            f"{what}: not a complete msgpack message ({type(exc).__name__}: {exc})",
            WireReason.TRUNCATED,
        ) from exc
    if not isinstance(obj, dict):
        raise WireError(
            f"{what}: expected a msgpack map, got {type(obj).__name__}", WireReason.BAD_TYPE
        )
    version = obj.get("v")
    if version != SCHEMA_VERSION or type(version) is not int:
        raise WireError(
            f"{what} v: expected schema version {SCHEMA_VERSION} (this decoder reads only that), "
            f"got {version!r}",
            WireReason.BAD_VERSION,
        )
    return obj


def _fields(obj: dict[str, Any], name: str, required: set[str], optional: set[str]) -> None:
    missing = required - obj.keys()
    if missing:
        raise WireError(f"{name}: missing field(s) {sorted(missing)}", WireReason.MISSING_FIELD)
    unknown = obj.keys() - required - optional
    if unknown:
        raise WireError(
            f"{name}: unknown field(s) {sorted(map(str, unknown))} (schema v1 has "
            f"{sorted(required | optional)})",
            WireReason.UNKNOWN_FIELD,
        )


def _typed(obj: dict[str, Any], key: str, name: str, kinds: type | tuple[type, ...]) -> Any:
    value = obj[key]
    if not isinstance(value, kinds) or isinstance(value, bool):
        expected = (
            kinds.__name__ if isinstance(kinds, type) else " or ".join(k.__name__ for k in kinds)
        )
        raise WireError(
            f"{name}.{key}: expected {expected}, got {type(value).__name__}", WireReason.BAD_TYPE
        )
    return value


def _blob(
    obj: dict[str, Any], key: str, name: str, shape: tuple[int, ...], dtype: np.dtype
) -> np.ndarray:
    value = _typed(obj, key, name, bytes)
    expected = int(np.prod(shape)) * dtype.itemsize
    if len(value) != expected:
        dims = " x ".join(map(str, shape))
        raise WireError(
            f"{name}.{key}: expected {expected} bytes ({dims} {dtype.name} little-endian), "
            f"got {len(value)}",
            WireReason.BAD_SHAPE,
        )
    return np.frombuffer(value, dtype=dtype).reshape(shape)


def _image(obj: Any, name: str) -> Image:
    if not isinstance(obj, dict):
        raise WireError(f"{name}: expected a map, got {type(obj).__name__}", WireReason.BAD_TYPE)
    _fields(obj, name, {"encoding", "width", "height", "data"}, set())
    try:
        return Image(
            encoding=_typed(obj, "encoding", name, str),
            width=_typed(obj, "width", name, int),
            height=_typed(obj, "height", name, int),
            data=_typed(obj, "data", name, bytes),
        )
    except WireError as exc:
        raise WireError(f"{name}: {exc}", exc.reason) from None


def _body(obj: Any, name: str) -> Body:
    if not isinstance(obj, dict):
        raise WireError(f"{name}: expected a map, got {type(obj).__name__}", WireReason.BAD_TYPE)
    _fields(obj, name, {"id", "joints", "tracked"}, {"pixels"})
    pixels = _blob(obj, "pixels", name, (NUM_JOINTS, 2), _F32) if "pixels" in obj else None
    try:
        return Body(
            id=_typed(obj, "id", name, str),
            joints=_blob(obj, "joints", name, (NUM_JOINTS, 3), _F32),
            tracked=_blob(obj, "tracked", name, (NUM_JOINTS,), np.dtype(np.uint8)),
            pixels=pixels,
        )
    except WireError as exc:
        raise WireError(f"{name}: {exc}", exc.reason) from None


def decode_frame(data: bytes) -> Frame:
    """Decode and validate a frame payload; ``WireError`` for anything not schema v1."""
    obj = _unpack(data, "frame", MAX_FRAME_BYTES)
    _fields(obj, "frame", {"v", "seq", "t", "rgb", "bodies"}, {"depth", "calibration_id"})
    bodies = _typed(obj, "bodies", "frame", list)
    if len(bodies) > MAX_BODIES:
        raise WireError(
            f"frame.bodies: expected at most {MAX_BODIES} bodies, got {len(bodies)}",
            WireReason.TOO_LARGE,
        )
    if "calibration_id" in obj:
        _typed(obj, "calibration_id", "frame", str)
    return Frame(
        seq=_typed(obj, "seq", "frame", int),
        t=_typed(obj, "t", "frame", (int, float)),
        rgb=_image(obj["rgb"], "frame.rgb"),
        bodies=tuple(_body(b, f"frame.bodies[{i}]") for i, b in enumerate(bodies)),
        depth=_image(obj["depth"], "frame.depth") if "depth" in obj else None,
        calibration_id=obj.get("calibration_id"),
    )


def decode_joints(data: bytes) -> JointSamples:
    """Decode and validate a telemetry batch; ``WireError`` for anything not schema v1."""
    obj = _unpack(data, "joints", MAX_JOINTS_BYTES)
    _fields(obj, "joints", {"v", "seq", "n", "t", *_TELEMETRY}, set())
    n = _typed(obj, "n", "joints", int)
    if not 1 <= n <= MAX_JOINT_SAMPLES:
        raise WireError(
            f"joints.n: expected 1..{MAX_JOINT_SAMPLES} samples, got {n}",
            WireReason.TOO_LARGE if n > MAX_JOINT_SAMPLES else WireReason.INVALID,
        )
    return JointSamples(
        seq=_typed(obj, "seq", "joints", int),
        t=_blob(obj, "t", "joints", (n,), _F64),
        **{k: _blob(obj, k, "joints", (n, ROBOT_DOF), _F32) for k in _TELEMETRY},
    )


def decode_calibration(data: bytes) -> Calibration:
    """Decode and validate a calibration payload; ``WireError`` for anything not schema v1."""
    obj = _unpack(data, "calibration", MAX_CALIBRATION_BYTES)
    _fields(obj, "calibration", {"v", "calibration"}, set())
    dump = _typed(obj, "calibration", "calibration", dict)
    try:
        return Calibration.model_validate(dump)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise WireError(f"calibration.calibration: {problems}") from None


_ROBOT_CALIBRATION_FIELDS = {"robot_id", "model", "world_from_robot_base", "calibration_id"}


def decode_robot_calibration(data: bytes) -> RobotCalibration:
    """Decode and validate a robot calibration payload; ``WireError`` for anything not
    schema v1 (a matrix that is not rigid is ``invalid``, NaN ``non_finite``)."""
    obj = _unpack(data, "robot calibration", MAX_CALIBRATION_BYTES)
    _fields(obj, "robot calibration", {"v", *_ROBOT_CALIBRATION_FIELDS}, set())
    for name in ("robot_id", "model", "calibration_id"):
        _typed(obj, name, "robot calibration", str)
    matrix = _typed(obj, "world_from_robot_base", "robot calibration", list)
    _finite_array("robot calibration.world_from_robot_base", matrix, (4, 4), _F64)
    try:
        return RobotCalibration.model_validate({k: obj[k] for k in _ROBOT_CALIBRATION_FIELDS})
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise WireError(f"robot calibration: {problems}") from None
