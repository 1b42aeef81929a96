"""Key expressions: built from ids, parsed back, wildcards that zenoh matches as intended."""

from __future__ import annotations

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from shared.errors import HrcError, KeyExprError
from shared.keys import (
    Stream,
    StreamKey,
    camera_calibration_key,
    camera_frame_key,
    edge_prediction_key,
    guard_key,
    key,
    parse_guard_key,
    parse_key,
    robot_calibration_key,
    robot_joints_key,
    wildcard,
)

ids = st.text(alphabet="abcXYZ019_.-", min_size=1, max_size=64)


def test_builders_spell_the_documented_keys() -> None:
    assert camera_frame_key("cell-1", "kinect.0") == "hrc/cell-1/camera/kinect.0/frame"
    assert camera_calibration_key("c", "k") == "hrc/c/camera/k/calibration"
    assert robot_joints_key("c", "panda_1") == "hrc/c/robot/panda_1/joints"
    assert edge_prediction_key("c", "edge0") == "hrc/c/edge/edge0/prediction"


@given(stream=st.sampled_from(Stream), cell=ids, node=ids)
def test_parse_inverts_build(stream: Stream, cell: str, node: str) -> None:
    built = key(stream, cell, node)
    assert parse_key(built) == StreamKey(stream, cell, node)
    assert str(parse_key(built)) == built


@given(stream=st.sampled_from(Stream), cell=ids, node=ids)
def test_wildcards_match_their_keys_and_no_other_stream(
    stream: Stream, cell: str, node: str
) -> None:
    concrete = zenoh.KeyExpr(key(stream, cell, node))
    assert concrete.intersects(wildcard(stream))
    assert concrete.intersects(wildcard(stream, cell))
    assert concrete.intersects(wildcard(stream, cell, node))
    for other in Stream:
        if other is not stream:
            assert not concrete.intersects(wildcard(other))


def test_wildcard_spelling() -> None:
    assert wildcard(Stream.FRAME) == "hrc/*/camera/*/frame"
    assert wildcard("joints", "c1") == "hrc/c1/robot/*/joints"


@pytest.mark.parametrize("bad_id", ["", "a/b", "a*", "$x", "a b", "x" * 65, "é", "a#", "a?"])
def test_ids_that_cannot_be_key_chunks_are_refused(bad_id: str) -> None:
    with pytest.raises(KeyExprError, match="expected 1-64 characters"):
        camera_frame_key("cell", bad_id)
    with pytest.raises(KeyExprError, match="cell id"):
        wildcard(Stream.JOINTS, bad_id)


@pytest.mark.parametrize(
    "bad_key",
    [
        "hrc/c/camera/k",
        "hrc/c/camera/k/frame/extra",
        "other/c/camera/k/frame",
        "hrc/c/robot/k/frame",
        "hrc/c/camera/k/depth",
        "hrc/*/camera/k/frame",
        "hrc/c/edge/e/joints",
        "",
    ],
)
def test_parse_refuses_keys_outside_the_contract(bad_key: str) -> None:
    with pytest.raises(KeyExprError, match=r"key|id"):
        parse_key(bad_key)


def test_unknown_stream_is_refused_and_errors_are_hrc_errors() -> None:
    with pytest.raises(HrcError, match="expected one of"):
        key("depth", "c", "k")


def test_parse_accepts_a_zenoh_key_expr_object() -> None:
    assert parse_key(zenoh.KeyExpr("hrc/c/robot/r/joints")) == StreamKey(Stream.JOINTS, "c", "r")


def test_robot_calibration_shares_the_calibration_stream_with_cameras() -> None:
    built = robot_calibration_key("c", "panda_1")
    assert built == "hrc/c/robot/panda_1/calibration"
    assert key(Stream.CALIBRATION, "c", "panda_1", kind="robot") == built
    parsed = parse_key(built)
    assert parsed == StreamKey(Stream.CALIBRATION, "c", "panda_1", "robot")
    assert parsed.kind == "robot" and str(parsed) == built
    # a camera's calibration parses as before: the kind defaults to the camera
    assert parse_key("hrc/c/camera/k/calibration") == StreamKey(Stream.CALIBRATION, "c", "k")
    assert parse_key("hrc/c/camera/k/calibration").kind == "camera"
    assert wildcard(Stream.CALIBRATION) == "hrc/*/camera/*/calibration"
    assert wildcard(Stream.CALIBRATION, "c", kind="robot") == "hrc/c/robot/*/calibration"
    robot = zenoh.KeyExpr(built)
    assert robot.intersects(wildcard(Stream.CALIBRATION, kind="robot"))
    assert not robot.intersects(wildcard(Stream.CALIBRATION))
    assert not robot.intersects(wildcard(Stream.JOINTS))


@pytest.mark.parametrize("stream", [Stream.FRAME, Stream.JOINTS, Stream.PREDICTION])
def test_a_kind_that_does_not_publish_a_stream_is_refused(stream: Stream) -> None:
    other = "edge" if stream is not Stream.PREDICTION else "robot"
    with pytest.raises(KeyExprError, match="published by"):
        key(stream, "c", "n", kind=other)
    with pytest.raises(KeyExprError, match="published by"):
        wildcard(stream, kind=other)
    with pytest.raises(KeyExprError, match="published by"):
        parse_key(f"hrc/c/{other}/n/{stream.value}")
    with pytest.raises(KeyExprError, match="published by"):
        parse_key("hrc/c/edge/n/calibration")


def test_the_guard_key_is_built_and_parsed() -> None:
    assert guard_key("cell-1") == "hrc/cell-1/guard"
    assert parse_guard_key("hrc/cell-1/guard") == "cell-1"
    assert parse_guard_key(zenoh.KeyExpr("hrc/x.y/guard")) == "x.y"
    for bad in ("hrc/c/guard/x", "hrc/*/guard", "hrc/c/labels", "other/c/guard", "hrc/guard"):
        with pytest.raises(KeyExprError):
            parse_guard_key(bad)
    with pytest.raises(KeyExprError, match="cell id"):
        guard_key("a/b")
    with pytest.raises(KeyExprError):
        parse_key("hrc/c/guard")
