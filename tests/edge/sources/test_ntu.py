"""The NTU ``.skeleton`` reader on the real clip, its CRLF original form and broken copies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from edge.errors import EdgeError, SourceError
from edge.sources.ntu import read_ntu_skeleton
from edge.sources.recordings import recordings_dir

DATA = recordings_dir()
SKELETON = DATA / "ntu" / "S001C001P001R001A001.skeleton"


def _independent_joint_lines() -> list[list[float]]:
    """Every joint line of the one-body clip, found by position without the reader."""
    lines = SKELETON.read_text().split("\n")
    # 1 frame-count line; per frame: body count, info, joint count, 25 joint lines.
    rows = []
    for frame in range(103):
        start = 1 + frame * 28 + 3
        rows.extend([float(x) for x in line.split()] for line in lines[start : start + 25])
    return rows


def test_real_clip_has_103_frames_of_one_body_with_25_joints() -> None:
    frames = read_ntu_skeleton(SKELETON)
    assert len(frames) == 103
    assert all(len(bodies) == 1 for bodies in frames)
    body = frames[0][0]
    assert body.body_id == "72057594037931101"
    assert body.joints.shape == (25, 3) and body.joints.dtype == np.float32
    assert body.depth_px.shape == (25, 2) and body.color_px.shape == (25, 2)
    assert body.orientation.shape == (25, 4) and body.tracking.dtype == np.uint8
    assert body.body_tracking_state == 2
    assert body.lean == pytest.approx((0.02764709, 0.05745083))


def test_real_clip_values_match_the_file_text() -> None:
    frames = read_ntu_skeleton(SKELETON)
    expected = np.array(_independent_joint_lines(), dtype=np.float64).reshape(103, 25, 12)
    got_xyz = np.stack([f[0].joints for f in frames])
    got_depth = np.stack([f[0].depth_px for f in frames])
    got_color = np.stack([f[0].color_px for f in frames])
    got_quat = np.stack([f[0].orientation for f in frames])
    got_tracking = np.stack([f[0].tracking for f in frames])
    np.testing.assert_allclose(got_xyz, expected[..., 0:3], rtol=1e-6)
    np.testing.assert_allclose(got_depth, expected[..., 3:5], rtol=1e-6)
    np.testing.assert_allclose(got_color, expected[..., 5:7], rtol=1e-6)
    np.testing.assert_allclose(got_quat, expected[..., 7:11], rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(got_tracking, expected[..., 11].astype(np.uint8))
    # A spot check written out by hand from the file: frame 0, joint 0 (SpineBase).
    assert frames[0][0].color_px[0].tolist() == pytest.approx([1036.233, 519.1677])


def test_crlf_original_reads_the_same_as_lf(tmp_path: Path) -> None:
    crlf = tmp_path / "crlf.skeleton"
    crlf.write_bytes(SKELETON.read_bytes().replace(b"\n", b"\r\n"))
    lf_frames = read_ntu_skeleton(SKELETON)
    crlf_frames = read_ntu_skeleton(crlf)
    assert len(crlf_frames) == len(lf_frames)
    for a, b in zip(lf_frames, crlf_frames, strict=True):
        np.testing.assert_array_equal(a[0].joints, b[0].joints)
        np.testing.assert_array_equal(a[0].tracking, b[0].tracking)


def test_arrays_are_read_only() -> None:
    body = read_ntu_skeleton(SKELETON)[0][0]
    with pytest.raises(ValueError):
        body.joints[0, 0] = 1.0


def test_frames_without_bodies_are_empty_lists(tmp_path: Path) -> None:
    path = tmp_path / "empty.skeleton"
    path.write_text("2\r\n0\r\n0\r\n")
    assert read_ntu_skeleton(path) == [[], []]


def _broken(tmp_path: Path, edit) -> Path:
    lines = SKELETON.read_text().split("\n")
    path = tmp_path / "broken.skeleton"
    path.write_text("\n".join(edit(lines)))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        pytest.param(lambda ls: ls[:1000], "truncated", id="truncated-mid-file"),
        pytest.param(lambda ls: ["104", *ls[1:]], "truncated", id="frame-count-too-high"),
        pytest.param(lambda ls: ["ten", *ls[1:]], "line 1", id="frame-count-not-integer"),
        pytest.param(
            lambda ls: [*ls[:3], "24", *ls[4:]], "line 4: expected 25 joints", id="24-joints"
        ),
        pytest.param(lambda ls: [*ls[:4], "0.1 0.2", *ls[5:]], "line 5", id="short-joint-line"),
        pytest.param(
            lambda ls: [*ls[:4], ls[4].rsplit(" ", 1)[0] + " 3", *ls[5:]],
            "line 5: expected joint 0 tracking state 0, 1 or 2, got 3",
            id="tracking-state-3",
        ),
        pytest.param(
            lambda ls: [*ls[:4], "nan" + ls[4][ls[4].index(" ") :], *ls[5:]],
            "line 5: expected finite numbers",
            id="nan-joint",
        ),
        pytest.param(lambda ls: [*ls[:2], "1 2 3", *ls[3:]], "line 3", id="short-body-info"),
        pytest.param(
            lambda ls: ["1", "7", *ls[2:]], "line 2: expected the body count", id="7-bodies"
        ),
        pytest.param(lambda ls: [*ls, "extra"], "expected end of file", id="trailing-text"),
        pytest.param(lambda ls: [], "truncated", id="empty-file"),
    ],
)
def test_malformed_files_are_rejected_naming_the_line(tmp_path: Path, edit, message) -> None:
    with pytest.raises(SourceError, match=message):
        read_ntu_skeleton(_broken(tmp_path, edit))


def test_missing_file_is_a_source_error_and_an_edge_error(tmp_path: Path) -> None:
    with pytest.raises(EdgeError, match="cannot read"):
        read_ntu_skeleton(tmp_path / "nope.skeleton")


def test_binary_file_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "video.skeleton"
    path.write_bytes(b"\x00\xff\xfe binary")
    with pytest.raises(SourceError, match="non-ASCII"):
        read_ntu_skeleton(path)
