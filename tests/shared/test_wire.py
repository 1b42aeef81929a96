"""The wire codec: round trips, and every malformed payload refused with a clear WireError.

Rejection cases are built as raw msgpack maps here (not with the encoder under test), so a
decoder that stopped checking something would fail them.
"""

from __future__ import annotations

import contextlib
import copy
import struct
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from shared.calibration import Calibration, RobotCalibration
from shared.errors import HrcError
from shared.wire import (
    MAX_BODIES,
    MAX_FRAME_BYTES,
    MAX_IMAGE_SIDE,
    MAX_JOINT_SAMPLES,
    Body,
    Frame,
    Image,
    JointSamples,
    WireError,
    WireReason,
    decode_calibration,
    decode_frame,
    decode_joints,
    decode_robot_calibration,
    encode_calibration,
    encode_frame,
    encode_joints,
    encode_robot_calibration,
)

JPEG = b"\xff\xd8\xff\xe0" + bytes(20)
PNG = b"\x89PNG\r\n\x1a\n" + bytes(20)


def _f32(*shape: int, fill: float = 0.5) -> bytes:
    return struct.pack(f"<{int(np.prod(shape))}f", *([fill] * int(np.prod(shape))))


def good_frame_map() -> dict[str, Any]:
    """A valid v1 frame written field by field from docs/wire.md."""
    return {
        "v": 1,
        "seq": 7,
        "t": 1_700_000_000.25,
        "rgb": {"encoding": "raw", "width": 4, "height": 2, "data": bytes(4 * 2 * 3)},
        "depth": {"encoding": "raw", "width": 4, "height": 2, "data": bytes(4 * 2 * 2)},
        "bodies": [
            {
                "id": "72057594037931101",
                "joints": _f32(25, 3),
                "pixels": _f32(25, 2, fill=10.0),
                "tracked": bytes([2] * 25),
            }
        ],
        "calibration_id": "cal-1",
    }


def good_joints_map(n: int = 3) -> dict[str, Any]:
    t = [1_700_000_000.0 + 0.005 * i for i in range(n)]
    blob = _f32(n, 7, fill=0.25)
    return {
        "v": 1,
        "seq": 0,
        "n": n,
        "t": struct.pack(f"<{n}d", *t),
        "tau_j": blob,
        "tau_ext": blob,
        "q": blob,
        "dq": blob,
    }


def _pack(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def test_good_frame_map_decodes_to_the_values_written() -> None:
    frame = decode_frame(_pack(good_frame_map()))
    assert frame.seq == 7 and frame.t == 1_700_000_000.25
    assert frame.rgb == Image("raw", 4, 2, bytes(24))
    assert frame.depth is not None and frame.depth.width == 4
    assert frame.calibration_id == "cal-1"
    (body,) = frame.bodies
    assert body.id == "72057594037931101"
    assert body.joints.shape == (25, 3) and body.joints.dtype == np.float32
    assert (body.joints == 0.5).all()
    assert body.pixels is not None and (body.pixels == 10.0).all()
    assert body.tracked.dtype == np.uint8 and (body.tracked == 2).all()


def test_optional_fields_may_be_absent() -> None:
    obj = good_frame_map()
    del obj["depth"], obj["calibration_id"], obj["bodies"][0]["pixels"]
    frame = decode_frame(_pack(obj))
    assert frame.depth is None and frame.calibration_id is None
    assert frame.bodies[0].pixels is None


def test_encoder_writes_little_endian_float32_joint_bytes() -> None:
    joints = np.arange(75, dtype=np.float64).reshape(25, 3) / 10
    frame = Frame(
        seq=1, t=2.0, rgb=Image("jpeg", 8, 8, JPEG), bodies=(Body("b", joints, [1] * 25),)
    )
    raw = msgpack.unpackb(encode_frame(frame))
    assert raw["v"] == 1
    assert raw["bodies"][0]["joints"] == struct.pack("<75f", *joints.ravel())
    assert raw["bodies"][0]["tracked"] == bytes([1] * 25)
    assert "depth" not in raw and "calibration_id" not in raw


finite32 = st.floats(-1e6, 1e6, allow_nan=False, width=32)
joint_arrays = hnp.arrays(np.float32, (25, 3), elements=finite32)
pixel_arrays = hnp.arrays(np.float32, (25, 2), elements=finite32)
states = hnp.arrays(np.uint8, (25,), elements=st.integers(0, 2))
bodies = st.builds(
    Body,
    id=st.text(min_size=1, max_size=20),
    joints=joint_arrays,
    tracked=states,
    pixels=st.none() | pixel_arrays,
)
images = st.builds(
    lambda w, h, enc: Image(enc, w, h, bytes(w * h * 3) if enc == "raw" else JPEG),
    st.integers(1, 16),
    st.integers(1, 16),
    st.sampled_from(["raw", "jpeg"]),
)


@settings(max_examples=60, deadline=None)
@given(
    seq=st.integers(0, 2**64 - 1),
    t=st.floats(0, 4e9, allow_nan=False),
    rgb=images,
    body_list=st.lists(bodies, max_size=MAX_BODIES),
    calibration_id=st.none() | st.text(min_size=1, max_size=30),
    with_depth=st.booleans(),
)
def test_frames_round_trip(seq, t, rgb, body_list, calibration_id, with_depth) -> None:
    depth = Image("png", 3, 3, PNG) if with_depth else None
    frame = Frame(seq, t, rgb, tuple(body_list), depth, calibration_id)
    back = decode_frame(encode_frame(frame))
    assert (back.seq, back.t, back.rgb, back.depth) == (seq, t, rgb, depth)
    assert back.calibration_id == calibration_id
    assert len(back.bodies) == len(body_list)
    for a, b in zip(body_list, back.bodies, strict=True):
        assert a.id == b.id
        np.testing.assert_array_equal(a.joints, b.joints)
        np.testing.assert_array_equal(a.tracked, b.tracked)
        if a.pixels is None:
            assert b.pixels is None
        else:
            np.testing.assert_array_equal(a.pixels, b.pixels)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 50),
    start=st.floats(0, 4e9, allow_nan=False),
    seq=st.integers(0, 2**32),
    data=st.data(),
)
def test_joint_batches_round_trip(n, start, seq, data) -> None:
    t = start + np.arange(n) * 0.005
    arrays = {
        k: data.draw(hnp.arrays(np.float32, (n, 7), elements=finite32))
        for k in ("tau_j", "tau_ext", "q", "dq")
    }
    samples = JointSamples(seq=seq, t=t, **arrays)
    back = decode_joints(encode_joints(samples))
    assert back.seq == seq and len(back) == n
    np.testing.assert_array_equal(back.t, t)
    for k, v in arrays.items():
        np.testing.assert_array_equal(getattr(back, k), v)
        assert getattr(back, k).dtype == np.float32


def _pinhole() -> Calibration:
    return Calibration(
        id="cam0:2024-05",
        model="pinhole",
        color_size={"width": 1920, "height": 1080},
        color={
            "fx": 1050.5,
            "fy": 1049.0,
            "cx": 960.0,
            "cy": 540.0,
            "distortion": [0.1, -0.2, 0, 0, 0],
        },
        world_from_camera=((1, 0, 0, 0.5), (0, 1, 0, 0), (0, 0, 1, 2.0), (0, 0, 0, 1)),
    )


def test_calibration_round_trips() -> None:
    calibration = _pinhole()
    assert decode_calibration(encode_calibration(calibration)) == calibration


def test_calibration_dump_is_carried_as_a_plain_msgpack_map() -> None:
    raw = msgpack.unpackb(encode_calibration(_pinhole()))
    assert raw["v"] == 1
    assert raw["calibration"]["color"]["fx"] == 1050.5
    assert raw["calibration"]["world_from_camera"][0] == [1.0, 0.0, 0.0, 0.5]


def _edit(path: tuple, value: Any = None, delete: bool = False):
    def apply(obj: dict[str, Any]) -> dict[str, Any]:
        obj = copy.deepcopy(obj)
        target = obj
        for step in path[:-1]:
            target = target[step]
        if delete:
            del target[path[-1]]
        else:
            target[path[-1]] = value
        return obj

    return apply


B0 = ("bodies", 0)
FRAME_REJECTIONS = [
    ("wrong-version", _edit(("v",), 2), "schema version 1", WireReason.BAD_VERSION),
    ("version-missing", _edit(("v",), delete=True), "schema version 1", WireReason.BAD_VERSION),
    ("version-as-bool", _edit(("v",), True), "schema version 1", WireReason.BAD_VERSION),
    (
        "seq-missing",
        _edit(("seq",), delete=True),
        r"missing field\(s\) \['seq'\]",
        WireReason.MISSING_FIELD,
    ),
    ("rgb-missing", _edit(("rgb",), delete=True), "missing field", WireReason.MISSING_FIELD),
    ("bodies-missing", _edit(("bodies",), delete=True), "missing field", WireReason.MISSING_FIELD),
    ("unknown-field", _edit(("colour",), 1), "unknown field", WireReason.UNKNOWN_FIELD),
    ("seq-negative", _edit(("seq",), -1), "seq: expected an integer", WireReason.INVALID),
    ("seq-a-string", _edit(("seq",), "7"), "seq: expected int", WireReason.BAD_TYPE),
    ("t-a-string", _edit(("t",), "now"), "t: expected int or float", WireReason.BAD_TYPE),
    ("t-nan", _edit(("t",), float("nan")), "finite Unix seconds", WireReason.NON_FINITE),
    ("t-inf", _edit(("t",), float("inf")), "finite Unix seconds", WireReason.NON_FINITE),
    ("rgb-not-a-map", _edit(("rgb",), b"jpeg"), "rgb: expected a map", WireReason.BAD_TYPE),
    (
        "rgb-encoding-unknown",
        _edit(("rgb", "encoding"), "webp"),
        "encoding: expected one of",
        WireReason.BAD_IMAGE,
    ),
    (
        "rgb-encoding-depth-only",
        _edit(("depth",), {"encoding": "jpeg", "width": 4, "height": 2, "data": JPEG}),
        "depth: expected a png or raw",
        WireReason.BAD_IMAGE,
    ),
    (
        "rgb-width-zero",
        _edit(("rgb", "width"), 0),
        "width: expected an integer 1..8192",
        WireReason.INVALID,
    ),
    (
        "rgb-width-huge",
        _edit(("rgb", "width"), MAX_IMAGE_SIDE + 1),
        "width: expected an integer",
        WireReason.TOO_LARGE,
    ),
    (
        "rgb-height-huge",
        _edit(("rgb", "height"), 10**9),
        "height: expected an integer",
        WireReason.TOO_LARGE,
    ),
    ("rgb-width-float", _edit(("rgb", "width"), 4.0), "width: expected int", WireReason.BAD_TYPE),
    (
        "rgb-data-a-string",
        _edit(("rgb", "data"), "abc"),
        "data: expected bytes",
        WireReason.BAD_TYPE,
    ),
    (
        "rgb-raw-short",
        _edit(("rgb", "data"), bytes(23)),
        "expected 24 bytes for raw 4x2x3, got 23",
        WireReason.BAD_SHAPE,
    ),
    (
        "depth-raw-long",
        _edit(("depth", "data"), bytes(17)),
        "expected 16 bytes for raw 4x2x2",
        WireReason.BAD_SHAPE,
    ),
    (
        "jpeg-not-jpeg",
        _edit(("rgb",), {"encoding": "jpeg", "width": 4, "height": 2, "data": PNG}),
        "expected jpeg file bytes",
        WireReason.BAD_IMAGE,
    ),
    (
        "rgb-field-missing",
        _edit(("rgb", "height"), delete=True),
        "missing field",
        WireReason.MISSING_FIELD,
    ),
    ("bodies-not-a-list", _edit(("bodies",), {}), "bodies: expected list", WireReason.BAD_TYPE),
    (
        "too-many-bodies",
        lambda o: {**o, "bodies": o["bodies"] * (MAX_BODIES + 1)},
        "at most 6",
        WireReason.TOO_LARGE,
    ),
    (
        "body-not-a-map",
        _edit(("bodies",), [1]),
        r"bodies\[0\]: expected a map",
        WireReason.BAD_TYPE,
    ),
    ("body-id-missing", _edit((*B0, "id"), delete=True), "missing field", WireReason.MISSING_FIELD),
    ("body-id-an-int", _edit((*B0, "id"), 5), "id: expected str", WireReason.BAD_TYPE),
    ("body-id-empty", _edit((*B0, "id"), ""), "body id: expected a string", WireReason.INVALID),
    (
        "joints-short",
        _edit((*B0, "joints"), _f32(24, 3)),
        "expected 300 bytes .25 x 3 float32",
        WireReason.BAD_SHAPE,
    ),
    (
        "joints-as-list",
        _edit((*B0, "joints"), [0.0] * 75),
        "joints: expected bytes",
        WireReason.BAD_TYPE,
    ),
    (
        "joints-nan",
        _edit((*B0, "joints"), _f32(25, 3, fill=float("nan"))),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "joints-inf",
        _edit((*B0, "joints"), _f32(25, 3, fill=float("inf"))),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "pixels-long",
        _edit((*B0, "pixels"), _f32(25, 3)),
        "expected 200 bytes",
        WireReason.BAD_SHAPE,
    ),
    (
        "pixels-nan",
        _edit((*B0, "pixels"), _f32(25, 2, fill=float("nan"))),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "tracked-short",
        _edit((*B0, "tracked"), bytes(24)),
        "expected 25 bytes",
        WireReason.BAD_SHAPE,
    ),
    (
        "tracked-state-3",
        _edit((*B0, "tracked"), bytes([3] * 25)),
        r"states 0, 1 or 2, got \[3\]",
        WireReason.INVALID,
    ),
    (
        "body-unknown-field",
        _edit((*B0, "confidence"), 1.0),
        "unknown field",
        WireReason.UNKNOWN_FIELD,
    ),
    (
        "calibration-id-int",
        _edit(("calibration_id",), 3),
        "calibration_id: expected str",
        WireReason.BAD_TYPE,
    ),
]


@pytest.mark.parametrize(
    ("mutate", "message", "reason"),
    [pytest.param(m, msg, r, id=name) for name, m, msg, r in FRAME_REJECTIONS],
)
def test_malformed_frames_are_refused_with_a_clear_message_and_reason(
    mutate, message, reason
) -> None:
    with pytest.raises(WireError, match=message) as info:
        decode_frame(_pack(mutate(good_frame_map())))
    assert info.value.reason is reason


GOOD_FRAME = _pack(good_frame_map())


T, BT = WireReason.TRUNCATED, WireReason.BAD_TYPE


@pytest.mark.parametrize(
    ("payload", "message", "reason"),
    [
        pytest.param(GOOD_FRAME[:-10], "not a complete msgpack", T, id="truncated"),
        pytest.param(GOOD_FRAME + b"\x00", "not a complete msgpack", T, id="trailing-bytes"),
        pytest.param(b"", "not a complete msgpack", T, id="empty"),
        pytest.param(b"\xc1", "not a complete msgpack", T, id="reserved-byte"),
        pytest.param(b'{"v": 1}', "msgpack", None, id="json-text"),
        pytest.param(_pack([1, 2]), "expected a msgpack map, got list", BT, id="array"),
        pytest.param(bytes(MAX_FRAME_BYTES + 1), "exceeds", WireReason.TOO_LARGE, id="over-size"),
        pytest.param("text", "expected bytes, got str", BT, id="str-not-bytes"),
    ],
)
def test_payloads_that_are_not_v1_messages_are_refused(payload, message, reason) -> None:
    with pytest.raises(WireError, match=message) as info:
        decode_frame(payload)
    assert reason is None or info.value.reason is reason


JOINT_REJECTIONS = [
    ("wrong-version", _edit(("v",), 0), "schema version 1", WireReason.BAD_VERSION),
    ("n-missing", _edit(("n",), delete=True), "missing field", WireReason.MISSING_FIELD),
    (
        "tau-ext-missing",
        _edit(("tau_ext",), delete=True),
        "missing field",
        WireReason.MISSING_FIELD,
    ),
    ("unknown-field", _edit(("tau",), b""), "unknown field", WireReason.UNKNOWN_FIELD),
    ("n-zero", _edit(("n",), 0), "1..2000 samples", WireReason.INVALID),
    ("n-huge", _edit(("n",), MAX_JOINT_SAMPLES + 1), "1..2000 samples", WireReason.TOO_LARGE),
    (
        "n-disagrees-with-t",
        _edit(("n",), 4),
        r"t: expected 32 bytes .4 float64",
        WireReason.BAD_SHAPE,
    ),
    (
        "q-6-dof",
        _edit(("q",), _f32(3, 6)),
        r"q: expected 84 bytes .3 x 7 float32",
        WireReason.BAD_SHAPE,
    ),
    ("dq-as-list", _edit(("dq",), [0.0] * 21), "dq: expected bytes", WireReason.BAD_TYPE),
    (
        "tau-j-nan",
        _edit(("tau_j",), _f32(3, 7, fill=float("nan"))),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "tau-ext-inf",
        _edit(("tau_ext",), _f32(3, 7, fill=float("-inf"))),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "t-nan",
        _edit(("t",), struct.pack("<3d", 1.0, float("nan"), 3.0)),
        "finite numbers",
        WireReason.NON_FINITE,
    ),
    (
        "t-backwards",
        _edit(("t",), struct.pack("<3d", 1.0, 3.0, 2.0)),
        "strictly increasing",
        WireReason.INVALID,
    ),
    (
        "t-repeated",
        _edit(("t",), struct.pack("<3d", 1.0, 1.0, 2.0)),
        "strictly increasing",
        WireReason.INVALID,
    ),
    ("t-negative", _edit(("t",), struct.pack("<3d", -3.0, -2.0, -1.0)), ">= 0", WireReason.INVALID),
    ("seq-float", _edit(("seq",), 1.0), "seq: expected int", WireReason.BAD_TYPE),
]


@pytest.mark.parametrize(
    ("mutate", "message", "reason"),
    [pytest.param(m, msg, r, id=name) for name, m, msg, r in JOINT_REJECTIONS],
)
def test_malformed_joint_batches_are_refused_with_a_clear_message_and_reason(
    mutate, message, reason
) -> None:
    with pytest.raises(WireError, match=message) as info:
        decode_joints(_pack(mutate(good_joints_map())))
    assert info.value.reason is reason


def test_good_joint_map_decodes_to_the_values_written() -> None:
    samples = decode_joints(_pack(good_joints_map(3)))
    assert len(samples) == 3
    np.testing.assert_allclose(samples.t, [1.7e9, 1.7e9 + 0.005, 1.7e9 + 0.01])
    assert samples.tau_ext.shape == (3, 7) and (samples.tau_ext == 0.25).all()


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        pytest.param(_pack({"v": 1}), "missing field", id="no-calibration"),
        pytest.param(_pack({"v": 1, "calibration": [1]}), "expected dict", id="not-a-map"),
        pytest.param(_pack({"v": 9, "calibration": {}}), "schema version 1", id="wrong-version"),
        pytest.param(b"\x93\x01", "not a complete msgpack", id="truncated"),
        pytest.param(
            _pack(
                {
                    "v": 1,
                    "calibration": {
                        "id": "c",
                        "model": "pinhole",
                        "color_size": {"width": 4, "height": 4},
                    },
                }
            ),
            "needs the colour intrinsics",
            id="pinhole-without-intrinsics",
        ),
        pytest.param(
            _pack(
                {
                    "v": 1,
                    "calibration": {
                        **_pinhole().model_dump(mode="json"),
                        "world_from_camera": [
                            [2, 0, 0, 0],
                            [0, 1, 0, 0],
                            [0, 0, 1, 0],
                            [0, 0, 0, 1],
                        ],
                    },
                }
            ),
            "world_from_camera",
            id="scaled-rotation",
        ),
        pytest.param(
            _pack({"v": 1, "calibration": {**_pinhole().model_dump(mode="json"), "lens": "wide"}}),
            "lens: Extra inputs are not permitted",
            id="unknown-calibration-field",
        ),
    ],
)
def test_malformed_calibrations_are_refused(payload, message) -> None:
    with pytest.raises(WireError, match=message):
        decode_calibration(payload)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400))
def test_arbitrary_bytes_raise_only_wire_errors(payload: bytes) -> None:
    for decode in (decode_frame, decode_joints, decode_calibration, decode_robot_calibration):
        with contextlib.suppress(WireError):
            decode(payload)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_single_byte_corruptions_of_a_good_frame_raise_only_wire_errors(data) -> None:
    i = data.draw(st.integers(0, len(GOOD_FRAME) - 1))
    byte = data.draw(st.integers(0, 255))
    corrupted = GOOD_FRAME[:i] + bytes([byte]) + GOOD_FRAME[i + 1 :]
    with contextlib.suppress(WireError):
        decode_frame(corrupted)


def test_building_an_invalid_message_is_refused_before_it_reaches_the_wire() -> None:
    with pytest.raises(WireError, match="finite"):
        Body("b", np.full((25, 3), np.nan), np.zeros(25))
    with pytest.raises(WireError, match=r"shape \(25, 3\)"):
        Body("b", np.zeros((32, 3)), np.zeros(25))
    with pytest.raises(WireError, match="expected 12 bytes"):
        Frame(0, 0.0, Image("raw", 2, 2, bytes(11)))
    with pytest.raises(WireError, match="strictly increasing"):
        z = np.zeros((2, 7))
        JointSamples(0, np.array([2.0, 1.0]), z, z, z, z)
    with pytest.raises(WireError, match="expected a Calibration"):
        encode_calibration({"id": "c"})


def test_wire_error_is_an_hrc_error() -> None:
    assert issubclass(WireError, HrcError)


def test_public_surface_is_pinned() -> None:
    import shared.errors
    import shared.keys
    import shared.wire

    assert set(shared.wire.__all__) == {
        "DEPTH_ENCODINGS", "MAX_BODIES", "MAX_CALIBRATION_BYTES", "MAX_FRAME_BYTES",
        "MAX_IMAGE_SIDE", "MAX_JOINTS_BYTES", "MAX_JOINT_SAMPLES", "RGB_ENCODINGS", "ROBOT_DOF",
        "SCHEMA_VERSION", "Body", "Frame", "Image", "JointSamples", "WireError", "WireReason",
        "decode_calibration", "decode_frame", "decode_joints", "encode_calibration",
        "encode_frame", "encode_joints", "decode_robot_calibration", "encode_robot_calibration",
    }  # fmt: skip
    assert set(shared.keys.__all__) == {
        "ROOT", "Stream", "StreamKey", "camera_calibration_key",
        "camera_frame_key", "edge_prediction_key", "key", "parse_key", "robot_joints_key",
        "wildcard", "guard_key", "parse_guard_key", "robot_calibration_key",
    }  # fmt: skip
    # Every error of shared/ but the wire's (kept with its WireReason) is in shared.errors.
    assert set(shared.errors.__all__) == {
        "GuardError",
        "HrcError",
        "KeyExprError",
        "MissingExtraError",
        "RobotClientError",
    }


def test_the_codec_imports_no_cv2_zenoh_or_edge() -> None:
    import subprocess
    import sys

    code = (
        "import sys, shared.wire, shared.keys; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('cv2', 'zenoh', 'edge')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# --- robot calibration ----------------------------------------------------------------------

_YAW = (
    (0.0, 1.0, 0.0, 0.0),
    (-1.0, 0.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.8),
    (0.0, 0.0, 0.0, 1.0),
)


def _robot_map(**changes: Any) -> dict[str, Any]:
    out = {
        "v": 1,
        "robot_id": "panda",
        "model": "panda",
        "world_from_robot_base": [list(row) for row in _YAW],
        "calibration_id": "twin-base",
    }
    out.update(changes)
    return out


def test_robot_calibration_round_trips_as_a_flat_map() -> None:
    calibration = RobotCalibration(
        robot_id="panda", model="panda", world_from_robot_base=_YAW, calibration_id="twin-base"
    )
    payload = encode_robot_calibration(calibration)
    assert msgpack.unpackb(payload) == _robot_map()
    back = decode_robot_calibration(payload)
    assert back == calibration
    np.testing.assert_array_equal(back.world_from_robot_base_array(), np.array(_YAW))
    assert decode_robot_calibration(_pack(_robot_map(model="ur5e_urdf"))).model == "ur5e_urdf"


_SCALED = [[2.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1]]
_REFLECTED = [[-1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1]]
_BAD_ROW = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 1, 1]]
_NAN = [[float("nan"), 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1]]


@pytest.mark.parametrize(
    ("payload", "message", "reason"),
    [
        pytest.param(_pack(_robot_map(v=2)), "schema version", WireReason.BAD_VERSION, id="v2"),
        pytest.param(
            _pack({k: v for k, v in _robot_map().items() if k != "model"}),
            "missing field",
            WireReason.MISSING_FIELD,
            id="no-model",
        ),
        pytest.param(
            _pack(_robot_map(stopping_time=0.3)),
            "unknown field",
            WireReason.UNKNOWN_FIELD,
            id="stopping-data-is-not-wire",
        ),
        pytest.param(
            _pack(_robot_map(world_from_robot_base=_SCALED)),
            "orthonormal",
            WireReason.INVALID,
            id="scaled",
        ),
        pytest.param(
            _pack(_robot_map(world_from_robot_base=_REFLECTED)),
            "determinant",
            WireReason.INVALID,
            id="reflection",
        ),
        pytest.param(
            _pack(_robot_map(world_from_robot_base=_BAD_ROW)),
            "last row",
            WireReason.INVALID,
            id="last-row",
        ),
        pytest.param(
            _pack(_robot_map(world_from_robot_base=_NAN)), "finite", WireReason.NON_FINITE, id="nan"
        ),
        pytest.param(
            _pack(_robot_map(world_from_robot_base=[[1, 0, 0], [0, 1, 0]])),
            "shape",
            WireReason.BAD_SHAPE,
            id="3x2",
        ),
        pytest.param(
            _pack(_robot_map(robot_id="a/b")), "robot_id", WireReason.INVALID, id="bad-id"
        ),
        pytest.param(
            _pack(_robot_map(model=7)), "expected str", WireReason.BAD_TYPE, id="model-type"
        ),
        pytest.param(b"\x93\x01", "msgpack", WireReason.TRUNCATED, id="truncated"),
    ],
)
def test_malformed_robot_calibrations_are_refused(payload, message, reason) -> None:
    with pytest.raises(WireError, match=message) as caught:
        decode_robot_calibration(payload)
    assert caught.value.reason is reason


def test_a_camera_and_a_robot_calibration_are_not_mistaken_for_each_other() -> None:
    robot = _pack(_robot_map())
    with pytest.raises(WireError, match="missing field"):
        decode_calibration(robot)
    with pytest.raises(WireError, match="missing field"):
        decode_robot_calibration(encode_calibration(_pinhole()))
    with pytest.raises(WireError, match="expected a RobotCalibration"):
        encode_robot_calibration(_pinhole())
