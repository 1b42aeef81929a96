"""NTU and Kinect CSV replays published through real zenoh sessions, decoded by the receiver."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest

from edge.errors import SourceError
from edge.images import decode_rgb
from edge.preprocess.projection import project_to_color
from edge.sources.kinect_csv import KinectCsvReplay, nominal_kinect_v2_calibration, read_kinect_csv
from edge.sources.ntu import read_ntu_skeleton
from edge.sources.ntu_replay import NtuReplay, video_for
from edge.sources.publish import publish
from shared.wire import decode_calibration, decode_frame

from .conftest import DATA

SKELETON = DATA / "ntu" / "S001C001P001R001A001.skeleton"
VIDEO = DATA / "ntu" / "S001C001P001R001A001_rgb.avi"
KINECT_CSV = DATA / "kinect" / "Ges01_wavehand.csv"
T0 = 1_700_000_000.0


def _frames(collector, suffix="/frame"):
    return [decode_frame(p) for _, p in collector.samples(suffix)]


def test_ntu_replay_publishes_every_frame_with_the_files_joints_and_video(source_session, collect):
    collector = collect("hrc/cell-1/camera/ntu/frame")
    replay = NtuReplay(SKELETON, cell="cell-1", camera="ntu", video=video_for(SKELETON))
    stats = publish(
        source_session, replay, realtime=False, wait_subscribers_s=20, t0=T0, block_frames=True
    )
    assert stats.subscribers_matched and stats.frames == 103
    collector.wait_for_count(103)
    frames = _frames(collector)
    skeleton = read_ntu_skeleton(SKELETON)
    assert [f.seq for f in frames] == list(range(103))
    np.testing.assert_allclose([f.t - T0 for f in frames], np.arange(103) / 30.0, atol=1e-6)
    for frame, bodies in zip(frames, skeleton, strict=True):
        (body,) = frame.bodies
        np.testing.assert_array_equal(body.joints, bodies[0].joints)
        np.testing.assert_array_equal(body.tracked, bodies[0].tracking)
        # 1920x1080 colour pixels scaled to the 960x540 image that is sent.
        np.testing.assert_allclose(body.pixels, bodies[0].color_px * 0.5, rtol=1e-6)
        assert (frame.rgb.encoding, frame.rgb.width, frame.rgb.height) == ("jpeg", 960, 540)
    # The image is the video's frame: compare frame 50 with the video read independently.
    capture = cv2.VideoCapture(str(VIDEO))
    capture.set(cv2.CAP_PROP_POS_FRAMES, 50)
    ok, bgr = capture.read()
    capture.release()
    assert ok
    expected = cv2.cvtColor(
        cv2.resize(bgr, (960, 540), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB
    )
    got = decode_rgb(frames[50].rgb)
    assert got.shape == (540, 960, 3)
    assert np.abs(got.astype(int) - expected.astype(int)).mean() < 4.0


def test_ntu_pixels_land_on_the_person_in_the_video():
    # Every tracked joint's scaled pixel lies inside the image the replay sends.
    replay = NtuReplay(SKELETON, cell="c", camera="k", video=VIDEO, size=(480, 270))
    for item in replay.schedule():
        (body,) = item.message.bodies
        tracked = body.tracked == 2
        assert (body.pixels[tracked] >= 0).all()
        assert (body.pixels[tracked, 0] < 480).all() and (body.pixels[tracked, 1] < 270).all()


def test_ntu_replay_loops_with_continuing_seq_and_time(source_session, collect):
    collector = collect("hrc/c/camera/k/frame")
    replay = NtuReplay(SKELETON, cell="c", camera="k", size=(64, 36))  # no video: black image
    stats = publish(
        source_session, replay, realtime=False, loop=True, count=150, wait_subscribers_s=20,
        t0=T0, block_frames=True,
    )  # fmt: skip
    assert stats.subscribers_matched and stats.frames == 150 and stats.passes == 2
    collector.wait_for_count(150)
    frames = _frames(collector)
    assert [f.seq for f in frames] == list(range(150))
    np.testing.assert_allclose([f.t - T0 for f in frames], np.arange(150) / 30.0, atol=1e-6)
    assert (decode_rgb(frames[120].rgb) == 0).all()
    first = read_ntu_skeleton(SKELETON)[0]  # pass 2 starts again at the first frame
    np.testing.assert_array_equal(frames[103].bodies[0].joints, first[0].joints)


def test_ntu_replay_refuses_a_missing_video(tmp_path):
    with pytest.raises(SourceError, match="video not found"):
        NtuReplay(SKELETON, cell="c", camera="k", video=tmp_path / "none.avi")


def _csv_rows():
    with KINECT_CSV.open(newline="") as handle:
        return [row for row in csv.reader(handle) if row]


def test_kinect_csv_reader_matches_the_file_text():
    t, joints, tracked = read_kinect_csv(KINECT_CSV)
    rows = _csv_rows()
    assert joints.shape == (154, 25, 3) and tracked.shape == (154, 25)
    ticks = np.array([int(r[0]) for r in rows])
    np.testing.assert_allclose(t, (ticks - ticks[0]) / 1e7)
    values = np.array([[float(v) for v in r[1:101]] for r in rows]).reshape(154, 25, 4)
    np.testing.assert_allclose(joints, values[..., :3], rtol=1e-6)
    np.testing.assert_array_equal(tracked, values[..., 3])
    assert 28 < 1 / np.median(np.diff(t)) < 32  # about 30 Hz


def test_kinect_csv_replay_publishes_skeleton_frames_and_its_calibration(source_session, collect):
    frames_in = collect("hrc/lab/camera/kv2/frame")
    calibrations_in = collect("hrc/lab/camera/kv2/calibration")
    replay = KinectCsvReplay(KINECT_CSV, cell="lab", camera="kv2")
    stats = publish(
        source_session, replay, realtime=False, wait_subscribers_s=20, t0=T0, block_frames=True
    )
    assert stats.subscribers_matched and stats.frames == 154
    frames_in.wait_for_count(154)
    calibrations_in.wait_for_count(1)
    calibration = decode_calibration(calibrations_in.samples()[0][1])
    assert calibration.model == "kinect_v2_ppd" and calibration.camera_axes == "kinect_v2"
    assert (calibration.color_size.width, calibration.color_size.height) == (960, 540)
    t, joints, tracked = read_kinect_csv(KINECT_CSV)
    frames = _frames(frames_in)
    assert [f.seq for f in frames] == list(range(154))
    for i, frame in enumerate(frames):
        assert frame.calibration_id == calibration.id
        assert frame.t == pytest.approx(T0 + t[i], abs=1e-6)
        (body,) = frame.bodies
        np.testing.assert_array_equal(body.joints, joints[i])
        np.testing.assert_array_equal(body.tracked, tracked[i])
        assert body.pixels is None
    image = decode_rgb(frames[0].rgb)
    assert image.shape == (540, 960, 3) and (image == 0).all()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: [rows[0][:50]], "expected 101 fields"),
        (lambda rows: [[rows[0][0], "x", *rows[0][2:]]], "expected numbers"),
        (lambda rows: [[*rows[0][:4], "5", *rows[0][5:]]], "tracking states"),
        (lambda rows: [rows[1], rows[0]], "does not increase"),
        (lambda rows: [[*rows[0][:1], "nan", *rows[0][2:]]], "finite"),
    ],
)
def test_kinect_csv_reader_rejects_malformed_rows(tmp_path, edit, message):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(",".join(r) for r in edit(_csv_rows())) + "\n")
    with pytest.raises(SourceError, match=message):
        read_kinect_csv(path)


def test_nominal_kinect_v2_calibration_follows_p2():
    calibration = nominal_kinect_v2_calibration("n", (960, 540))
    # fx = 256 / tan(70.6 / 2 deg), fy = 212 / tan(60 / 2 deg): P2 2.2's depth field of view.
    assert calibration.depth.fx == pytest.approx(361.56, abs=0.01)
    assert calibration.depth.fy == pytest.approx(367.19, abs=0.01)
    assert calibration.ppd.depth == (7.0, 7.0)
    assert calibration.ppd.color == pytest.approx((11.0, 10.0))  # 22 x 20 at half size
    assert calibration.ppd.color_centre == (480.0, 270.0)


def test_nominal_calibration_lands_near_the_ntu_files_colour_pixels():
    # The NTU clip is a Kinect v2 recording with ground-truth colour pixels: the nominal model
    # is not this sensor's calibration, but it must land near them (median < 60 px of 1920).
    calibration = nominal_kinect_v2_calibration("n", (1920, 1080))
    frames = read_ntu_skeleton(SKELETON)
    joints = np.concatenate([f[0].joints for f in frames]).astype(np.float64)
    truth = np.concatenate([f[0].color_px for f in frames])
    error = np.linalg.norm(project_to_color(joints, calibration) - truth, axis=1)
    assert np.median(error) < 60.0


def test_kinect_csv_joints_project_inside_the_published_image():
    _, joints, _ = read_kinect_csv(KINECT_CSV)
    calibration = nominal_kinect_v2_calibration("n", (960, 540))
    pixels = project_to_color(joints.reshape(-1, 3).astype(np.float64), calibration)
    assert (pixels >= 0).all() and (pixels[:, 0] < 960).all() and (pixels[:, 1] < 540).all()
