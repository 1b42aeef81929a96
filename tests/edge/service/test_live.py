"""The live view on a real edge runtime: real zenoh on loopback, real onnxruntime sessions, the
edge's real HTTP port, a real HTTP cloud stub. What it shows, what it costs nobody who does not
look, and who may look."""

from __future__ import annotations

import dataclasses
import json
import socket
import time

import cv2
import numpy as np
import pytest

from edge.sampler import select_indices
from shared.keys import robot_joints_key
from shared.messages import Prediction
from shared.wire import Image, JointSamples, encode_frame, encode_joints
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.frames import HEIGHT, WIDTH, frame
from tests.edge.support.helpers import wait_until
from tests.edge.support.runtime import Edge, frames_key


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


@pytest.fixture
def live(tmp_path, cloud):
    e = Edge(tmp_path, cloud, live=True)
    yield e
    e.close()


def state(edge: Edge) -> dict:
    status, body = edge.get("/live/api/state")
    assert status == 200, body
    return json.loads(body)


def jpeg(body: bytes) -> np.ndarray:
    """The pixels of a JPEG the view sent (decoded with cv2 directly: no size to declare)."""
    pixels = cv2.imdecode(np.frombuffer(body, np.uint8), cv2.IMREAD_COLOR)
    assert pixels is not None, "not a JPEG"
    return cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)


def telemetry(edge: Edge, n: int = 220) -> None:
    t = 1000.0 + np.arange(n) / 200.0
    calm = np.zeros((n, 7), np.float32)
    tau_ext = calm.copy()
    tau_ext[-3:, 5] = 40.0  # joint 6 beyond its 17 Nm epsilon for 15 ms
    edge.put(
        robot_joints_key("cell-1", "panda"),
        encode_joints(JointSamples(seq=0, t=t, tau_j=calm, tau_ext=tau_ext, q=calm, dq=calm)),
    )
    wait_until(lambda: edge.metric("hrc_edge_contact_runs_total", robot="panda") >= 1)


def test_the_live_view_is_off_by_default_and_says_how_to_turn_it_on(tmp_path, cloud):
    edge = Edge(tmp_path, cloud)
    try:
        assert edge.runtime.live is None and edge.runtime.predictor.live is None
        assert edge.runtime.contact.live is None
        edge.tick(0)
        for path in (
            "/live",
            "/live/",
            "/live/api/state",
            "/live/image/frame?cell=cell-1&camera=cam-1",
        ):
            status, body = edge.get(path)
            assert status == 404
            assert "--live" in json.loads(body)["detail"]
        assert edge.runtime.live_url is None
        assert edge.get("/metrics")[0] == 200  # the rest of the port is unchanged
    finally:
        edge.close()


def test_the_state_shows_the_newest_frame_the_ticks_picks_and_labels_and_the_robot(live, cloud):
    telemetry(live)
    live.tick(0)
    got = state(live)
    (camera,) = got["cameras"]
    assert (camera["cell"], camera["camera"]) == ("cell-1", "cam-1")
    assert camera["frame"]["seq"] == 14 and camera["frame"]["bodies"] == 1
    assert camera["frame"]["size"] == [WIDTH, HEIGHT]
    tick = camera["tick"]
    n = live.runtime.models.shapes.fusion.frames
    assert [p["seq"] for p in tick["picked"]] == select_indices(15, n)  # frames 0..14
    assert tick["history"] == 15 and len(tick["skeleton_picked"]) > 0
    assert tick["prediction_id"] == wait_until(cloud.ids, what="the prediction")[0]
    action = max(tick["action_probs"], key=lambda r: r["p"])
    assert tick["action"]["label"] == action["label"]
    assert sum(r["p"] for r in tick["safety_probs"]) == pytest.approx(1.0, abs=1e-3)
    assert tick["contact_threshold"] is True  # the spike is in the window
    (robot,) = got["robots"]
    assert robot["robot"] == "panda" and len(robot["thresholds"]) == 7
    series = robot["tau_ext"]
    assert series["samples"] == 220 and len(series["max"]) == 7
    assert max(series["max"][5]) == 40.0  # the 15 ms spike survives the reduction
    assert max(series["max"][4]) == 0.0
    assert series["t"][-1] <= 0 < -series["t"][0] < 1.2
    assert robot["latest"]["threshold"] is True
    assert len(robot["latest"]["probs"]) == 5


def test_the_frame_is_drawn_with_its_skeleton_at_the_joints_the_state_names(live):
    live.tick(0)
    f = state(live)["cameras"][0]["frame"]
    status, headers, body = live.fetch(f["image"])
    assert status == 200 and headers["Content-Type"] == "image/jpeg"
    pixels = jpeg(body)
    assert pixels.shape[:2] == (f["display"][1], f["display"][0])
    (joints,) = f["skeletons"]
    assert sum(j is not None for j in joints) == 25
    # the test frame is grey 90 everywhere: red is the joints the edge drew
    assert _red_at(pixels, joints) >= 0.8


def _red_at(pixels: np.ndarray, joints: list) -> float:
    """The share of the joints (display pixels) where the picture is red (a drawn joint)."""
    at = [pixels[round(y), round(x)] for x, y in (j for j in joints if j is not None)]
    return sum(1 for p in at if p[0] > 140 and p[1] < 110 and p[2] < 110) / max(1, len(at))


def test_the_frame_the_state_named_is_drawn_even_after_the_history_moved_on(live):
    live.tick(0)
    named = state(live)["cameras"][0]["frame"]
    history = live.runtime.ingest.rgb_history
    for k in range(1, history // 15 + 2):  # the named frame falls out of the history
        live.tick(15 * k)
    assert live.runtime.ingest.frame_of("cell-1", "cam-1", named["seq"]).frame.seq != named["seq"]
    pixels = jpeg(live.fetch(named["image"])[2])
    assert _red_at(pixels, named["skeletons"][0]) >= 0.8  # frame 14's joints, not the newest's


def test_crop_strip_and_safety_pictures_are_what_the_models_got(live):
    live.tick(0)
    urls = state(live)["cameras"][0]["tick"]["images"]
    view = live.runtime.live.tick("cell-1", "cam-1")
    _, n, h, w = view.crops.shape
    strip = jpeg(live.fetch(urls["strip"])[2])
    assert strip.shape == (h, n * w + (n - 1) * 2, 3)  # N crops, 2 px between
    first = view.crops[:, 0].transpose(1, 2, 0).astype(int)
    assert np.abs(strip[:, :w].astype(int) - first).mean() < 8  # JPEG's loss only
    crop = jpeg(live.fetch(urls["crop"])[2])
    assert crop.shape == (h, w, 3)
    safety = jpeg(live.fetch(urls["safety"])[2])
    assert safety.shape == (view.safety.shape[2], 3 * view.safety.shape[3] + 4, 3)


def test_a_picture_is_made_once_per_version_however_often_it_is_asked_for(live):
    live.tick(0)
    url = state(live)["cameras"][0]["frame"]["image"]
    for _ in range(3):
        assert live.fetch(url)[0] == 200
    assert live.metric("hrc_edge_live_render_seconds_count", kind="frame") == 1
    live.tick(15)
    assert live.fetch(state(live)["cameras"][0]["frame"]["image"])[0] == 200
    assert live.metric("hrc_edge_live_render_seconds_count", kind="frame") == 2


def test_a_frame_that_cannot_be_decoded_is_a_clear_error_and_the_view_keeps_serving(live):
    live.tick(0)
    good = frame(15, time.time())
    broken = Image("jpeg", WIDTH, HEIGHT, good.rgb.data[:400])  # its header, half its data
    live.put(frames_key(), encode_frame(dataclasses.replace(good, rgb=broken)))
    wait_until(lambda: state(live)["cameras"][0]["frame"]["seq"] == 15)
    status, _, body = live.fetch("/live/image/frame?cell=cell-1&camera=cam-1")
    assert status == 422 and "cannot be decoded" in json.loads(body)["detail"]
    assert live.get("/live/api/state")[0] == 200


def test_replies_tell_the_browser_to_keep_nothing_and_the_page_loads_only_from_here(live):
    live.tick(0)
    camera = state(live)["cameras"][0]
    for path in ("/live/", "/live/api/state", "/live/static/live.js", camera["frame"]["image"]):
        status, headers, _ = live.fetch(path)
        assert status == 200, path
        assert headers["Cache-Control"] == "no-store"
    _, headers, page = live.fetch("/live/")
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    assert "frame-ancestors 'none'" in headers["Content-Security-Policy"]
    assert b"/live/static/live.js" in page and b"http" not in page
    assert live.fetch("/live/static/../settings.py")[0] == 404
    assert live.fetch("/live/image/nope?cell=cell-1&camera=cam-1")[0] == 422


def test_a_host_header_that_does_not_name_this_machine_is_refused(live):
    status, _, body = live.fetch("/live/api/state", headers={"Host": "rebound.example:9107"})
    assert status == 403 and "Host" in json.loads(body)["detail"]
    assert live.metric("hrc_edge_live_refused_total", reason="host") == 1
    assert live.fetch("/live/api/state", headers={"Host": "localhost:1"})[0] == 200


def _this_machines_address() -> str | None:
    """A non-loopback IPv4 address of this machine, if it has one (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))
        except OSError:
            return None
        address = s.getsockname()[0]
    return None if address.startswith("127.") or address == "0.0.0.0" else address


@pytest.mark.parametrize("allow_remote", [False, True])
def test_a_client_on_another_address_is_refused_unless_remote_viewers_are_allowed(
    tmp_path, cloud, allow_remote
):
    address = _this_machines_address()
    if address is None:
        pytest.skip("this machine has no non-loopback address to connect from")
    edge = Edge(tmp_path, cloud, live=True, http_host="0.0.0.0", live_allow_remote=allow_remote)
    try:
        base = f"http://{address}:{edge.runtime.health.port}"
        status, _, body = edge.fetch("/live/api/state", base=base)
        if allow_remote:
            assert status == 200
        else:
            assert status == 403 and "loopback" in json.loads(body)["detail"]
            assert edge.metric("hrc_edge_live_refused_total", reason="remote") == 1
            assert edge.fetch("/metrics", base=base)[0] == 200  # the metrics stay open
        local = f"http://127.0.0.1:{edge.runtime.health.port}"
        assert edge.fetch("/live/api/state", base=local)[0] == 200  # from loopback: always
    finally:
        edge.close()


def test_the_cloud_gets_predictions_only_with_the_live_view_on(live, cloud):
    live.tick(0)
    live.tick(15)
    wait_until(lambda: len(cloud.received) == 2, what="two predictions in the cloud")
    assert all(set(p) <= set(Prediction.model_fields) for p in cloud.received)
    assert all(len(json.dumps(p)) < 2000 for p in cloud.received)  # no picture in them


def test_the_state_carries_the_robots_capsules_and_the_closest_pair_on_a_calibrated_frame(live):
    """A cell with a robot calibration, fresh telemetry and a person in front of a calibrated
    camera: the guard's verdict and, in the camera's display pixels, every capsule of the arm
    and the closest pair (projected through the camera's calibration)."""
    from edge.separation import ArmModel
    from tests.edge.separation.scene import HOME
    from tests.edge.support.separation_cell import feeding_separation

    with feeding_separation(live) as cal:
        got = wait_until(
            lambda: (
                (s := state(live))["guard"]
                and s["guard"][0]["closest"] is not None
                and s["cameras"][0]["frame"]["separation"]["closest"] is not None
                and s
            ),
            what="a verdict with a closest pair",
        )
    (verdict,) = got["guard"]
    assert verdict["cell"] == "cell-1" and verdict["level"] in ("safe", "caution", "danger")
    assert verdict["reason"] in ("clear", "separation")
    assert 0.5 < verdict["separation_m"] < 2.0 and verdict["protective_m"] > 0
    overlay = got["cameras"][0]["frame"]["separation"]
    assert overlay["level"] == verdict["level"]
    capsules = overlay["capsules"]
    assert len(capsules) == len(ArmModel.panda().capsules(HOME)[1])
    assert {c["robot"] for c in capsules} == {"panda"}
    assert all(c["a"] and c["b"] and c["radius"] > 0 for c in capsules)  # all in front
    closest = overlay["closest"]
    assert closest["robot_link"] == verdict["closest"]["robot_link"]
    # the projection is the camera's pinhole of R^T (p - t), at the 640 x 360 display size
    m = cal.world_from_camera_array()
    for key, point in (("human", "human_point"), ("robot", "robot_point")):
        p = (np.array(verdict["closest"][point]) - m[:3, 3]) @ m[:3, :3]
        expected = [500.0 * p[0] / p[2] + 320.0, 500.0 * p[1] / p[2] + 180.0]
        assert closest[key] == pytest.approx(expected, abs=0.3)
        assert 0 <= closest[key][0] < 640 and 0 <= closest[key][1] < 360


def test_without_a_calibration_or_a_guard_verdict_a_frame_has_no_overlay(live):
    live.tick(0)
    (camera,) = state(live)["cameras"]
    assert camera["frame"]["separation"] is None  # the test frames' camera is uncalibrated
