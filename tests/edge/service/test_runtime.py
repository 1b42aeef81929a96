"""The edge runtime in-process over real zenoh sessions on loopback and a real HTTP cloud stub."""

from __future__ import annotations

import json
import threading
import time

import msgpack
import numpy as np
import pytest

from edge.errors import ConfigError, ManifestError
from edge.service.runtime import EdgeRuntime
from edge.settings import EdgeSettings
from shared.keys import camera_calibration_key, robot_joints_key
from shared.messages import Prediction
from shared.wire import JointSamples, encode_calibration, encode_frame, encode_joints
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.frames import calibration, frame
from tests.edge.support.helpers import fill_spool_disk, free_spool_disk, wait_until
from tests.edge.support.onnx_models import model_path, write_model_dir
from tests.edge.support.runtime import Edge, frames_key


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


@pytest.fixture
def edge(tmp_path, cloud):
    e = Edge(tmp_path, cloud)
    yield e
    e.close()


def test_frames_become_predictions_in_the_cloud_and_on_zenoh(edge, cloud):
    local: list[Prediction] = []
    sub = edge.session.declare_subscriber(
        "hrc/cell-1/edge/edge-1/prediction",
        lambda s: local.append(Prediction.model_validate_json(s.payload.to_bytes())),
    )
    edge.put(camera_calibration_key("cell-1", "cam-1"), encode_calibration(calibration()))
    wait_until(lambda: edge.metric("hrc_edge_calibrations_received_total", camera="cam-1"))
    for tick in range(3):  # three ticks of 15 frames; each waits for its prediction
        for i in range(15 * tick, 15 * tick + 15):
            edge.put(frames_key(), encode_frame(frame(i, time.time(), calibration_id="cal-1")))
        wait_until(lambda n=tick + 1: len(cloud.received) == n, what=f"prediction {tick}")
    nonce = edge.runtime.predictor.nonce
    assert len(nonce) == 8
    assert cloud.ids() == [f"edge-1:1.{nonce}:cell-1:cam-1:{i}" for i in range(3)]
    assert all(p["operator_position"] is not None for p in cloud.received)
    wait_until(lambda: len(local) == 3, what="the zenoh copies")
    assert [p.id for p in local] == cloud.ids()
    sub.undeclare()


def test_malformed_frames_are_counted_by_reason_and_good_frames_keep_flowing(edge, cloud):
    good = msgpack.unpackb(encode_frame(frame(0, 1000.0)), raw=False)
    nan_joints = dict(
        good, bodies=[dict(good["bodies"][0], joints=np.full((25, 3), np.nan, "<f4").tobytes())]
    )
    wrong_shape = dict(good, bodies=[dict(good["bodies"][0], joints=b"\0" * 12)])
    missing = {k: v for k, v in good.items() if k != "rgb"}
    huge = dict(good, rgb=dict(good["rgb"], width=60000))
    lying = dict(good, rgb=dict(good["rgb"], width=4000, height=3000))  # header says 320x240
    bad = {
        "truncated": encode_frame(frame(0, 1000.0))[:50],
        "non_finite": msgpack.packb(nan_joints),
        "bad_shape": msgpack.packb(wrong_shape),
        "missing_field": msgpack.packb(missing),
        "too_large": msgpack.packb(huge),
        "lying_header": msgpack.packb(lying),
    }
    seq = 0
    for k, payload in enumerate(bad.values()):
        for _ in range(5):  # good frames between the bad ones
            edge.put(frames_key(), encode_frame(frame(seq, time.time())))
            seq += 1
        edge.put(frames_key(), payload)
        if seq % 15 == 0:
            wait_until(lambda n=seq // 15: len(cloud.received) == n, what=f"tick {k}")
    for _ in range(15):
        edge.put(frames_key(), encode_frame(frame(seq, time.time())))
        seq += 1
    wait_until(lambda: len(cloud.received) == 3, what="ticks from the good frames")
    assert edge.metric("hrc_edge_ticks_total", camera="cam-1") == 3
    for reason in ("truncated", "non_finite", "bad_shape", "missing_field", "too_large"):
        assert edge.metric("hrc_edge_frames_dropped_total", reason=reason) >= 1, reason
    assert edge.metric("hrc_edge_frames_dropped_total", reason="bad_shape") == 2  # + lying
    assert edge.metric("hrc_edge_frames_received_total", camera="cam-1") == 45


def test_telemetry_reaches_the_prediction_as_contact_and_equation_1(edge, cloud):
    n = 220
    t = 1000.0 + np.arange(n) / 200.0
    calm = np.zeros((n, 7), np.float32)
    tau_ext = calm.copy()
    tau_ext[-5:, 4] = 30.0  # joint 5 beyond its 19 Nm epsilon
    samples = JointSamples(seq=0, t=t, tau_j=calm, tau_ext=tau_ext, q=calm, dq=calm)
    edge.put(robot_joints_key("cell-1", "panda"), encode_joints(samples))
    wait_until(
        lambda: edge.metric("hrc_edge_contact_runs_total", robot="panda") >= 1,
        what="a contact run",
    )
    edge.tick(0)
    wait_until(lambda: cloud.received, what="a prediction")
    got = cloud.received[0]
    assert got["contact_threshold"] is True
    assert got["contact"]["label"] in {
        "no_contact",
        "intentional_link5",
        "intentional_link6",
        "incidental_link5",
        "incidental_link6",
    }


def test_readyz_and_metrics_are_served(edge):
    status, body = edge.get("/readyz")
    assert status == 200
    assert json.loads(body)["ready"] is True
    assert edge.get("/healthz")[0] == 200
    status, text = edge.get("/metrics")
    assert status == 200
    assert b"hrc_edge_spool_depth" in text
    assert edge.get("/nope")[0] == 404


def test_readyz_fails_when_the_uplink_is_hopelessly_behind(tmp_path, cloud):
    cloud.stop()
    e = Edge(tmp_path, cloud, ready_max_spool=2)
    try:
        for k in range(3):
            e.tick(15 * k)
        wait_until(lambda: e.runtime.uplink.pending > 2, what="a backlog")
        status, body = e.get("/readyz")
        assert status == 503
        assert json.loads(body)["checks"]["uplink"]["ok"] is False
    finally:
        e.close()


def test_a_model_directory_that_does_not_match_refuses_to_start(tmp_path, cloud):
    models = write_model_dir(tmp_path / "models", window=100)
    settings = EdgeSettings(
        models=models,
        cloud_url=cloud.url,
        cloud_token="t",
        spool=tmp_path / "s",
        http_port=0,
        contact_window=200,
        allow_untrained=True,
    )
    with pytest.raises(ConfigError, match=r"contact_window 200 .* manifest says window 100"):
        EdgeRuntime(settings)
    model_path(models, "contact").write_text(
        model_path(models, "contact")
        .read_text()
        .replace(
            """
  "architecture_version": 1,""",
            """
  "architecture_version": 7,""",
        )
    )
    settings = EdgeSettings(
        models=models,
        cloud_url=cloud.url,
        cloud_token="t",
        spool=tmp_path / "s",
        http_port=0,
        allow_untrained=True,
    )
    with pytest.raises(ManifestError, match="contact/test: architecture version is 7"):
        EdgeRuntime(settings)


def test_the_tick_stride_and_histories_default_to_the_models_own_sizes(tmp_path, cloud):
    models = write_model_dir(tmp_path / "models", frames=4, skeleton_frames=12, window=100)
    settings = EdgeSettings(
        models=models,
        cloud_url=cloud.url,
        cloud_token="t",
        spool=tmp_path / "s",
        http_port=0,
        allow_untrained=True,
    )
    runtime = EdgeRuntime(settings)
    try:
        assert runtime.stride == 4  # N of the loaded fusion model (DESIGN.md section 5)
        assert (runtime.ingest.rgb_history, runtime.ingest.skeleton_history) == (8, 48)  # N * T
        assert runtime.contact.window == 100
    finally:
        runtime.stop()


def test_ids_of_a_restart_on_a_wiped_spool_never_repeat_the_earlier_ones(tmp_path, cloud):
    ids = []
    for run in range(2):
        e = Edge(tmp_path / f"run{run}", cloud)  # a fresh spool each time: boot 1 twice
        try:
            e.tick(0)
            wait_until(lambda: len(cloud.received) > len(ids), what="a prediction")
            ids.append(cloud.received[-1]["id"])
        finally:
            e.close()
    assert ids[0].split(":")[1].startswith("1.") and ids[1].split(":")[1].startswith("1.")
    assert ids[0] != ids[1]
    assert cloud.statuses.count(200) >= 2


def test_readyz_fails_and_says_why_while_the_spool_cannot_write(edge, cloud):
    cloud.stop()  # predictions stay in the spool until it is full
    fill_spool_disk(edge.runtime.spool)
    ticks = iter(range(0, 15 * 40, 15))

    def full() -> bool:  # the pending table's own page takes a few predictions more
        edge.tick(next(ticks))
        return edge.get("/readyz")[0] == 503

    wait_until(full, timeout=60, what="/readyz failing")
    body = json.loads(edge.get("/readyz")[1])
    assert "disk_full" in body["checks"]["uplink"]["detail"]["spool_error"]
    cloud.start()
    wait_until(lambda: len(cloud.received) >= 1, what="predictions, from spool and memory")
    free_spool_disk(edge.runtime.spool)
    edge.tick(next(ticks))
    wait_until(lambda: edge.get("/readyz")[0] == 200, what="/readyz ready again")


def test_readyz_names_a_camera_whose_frames_stopped_and_the_age_is_a_metric(tmp_path, cloud):
    e = Edge(tmp_path, cloud, camera_stale_s=0.5)
    try:
        e.tick(0)
        assert e.get("/readyz")[0] == 200
        text = e.get("/metrics")[1].decode()
        assert 'hrc_edge_camera_frame_age_seconds{camera="cam-1",cell="cell-1"}' in text
        wait_until(lambda: e.get("/readyz")[0] == 503, what="the silent camera named")
        cameras = json.loads(e.get("/readyz")[1])["checks"]["cameras"]
        assert cameras["detail"]["stale"] == ["cell-1/cam-1"]
        assert cameras["detail"]["frame_age_s"]["cell-1/cam-1"] > 0.5
    finally:
        e.close()


def test_the_edge_publishes_the_guard_per_frame_and_a_stop_without_a_robot(edge, cloud):
    """Frames and telemetry in, guard messages out on hrc/cell-1/guard, no cloud involved:
    without a robot calibration the guard says stop; with one (given at start or on the wire)
    the predictions carry the separation too."""
    from shared.guard import GuardClient
    from shared.keys import robot_calibration_key
    from shared.wire import encode_robot_calibration
    from tests.edge.pipeline.test_guard import robot_cal

    with GuardClient(edge.session, "cell-1") as client:
        # the edge serves every cell ('*'): it knows cell-1 from its first frame on
        assert client.current().reason == "no_guard_yet"
        edge.put(robot_calibration_key("cell-1", "panda"), encode_robot_calibration(robot_cal()))
        edge.put(camera_calibration_key("cell-1", "cam-1"), encode_calibration(calibration()))
        before = edge.metric("hrc_edge_guard_published_total", cell="cell-1", why="frame")
        edge.tick(0)
        wait_until(
            lambda: (
                edge.metric("hrc_edge_guard_published_total", cell="cell-1", why="frame")
                >= before
                + 15
                - edge.metric("hrc_edge_guard_frames_skipped_total", reason="coalesced")
            ),
            what="one guard message per frame",
        )
        command = client.current()
        assert command.edge_id == edge.settings.edge_id and not command.local
        assert command.level in ("safe", "caution", "danger")
        assert client.rejected == {}
        # a robot calibration but no telemetry: between frames too, the interval messages
        # carry the monitor's stop (unknown is not safe)
        wait_until(lambda: client.current().reason == "telemetry_stale", what="a stop")
        assert client.current().speed_scale == 0.0 and not client.current().local
    _, body = edge.get("/readyz")
    assert json.loads(body)["checks"]["guard"]["ok"] is True
    # the tick's prediction carries the monitor's verdict at the tick, and the cloud took it
    wait_until(lambda: cloud.received, what="a prediction")
    separation = cloud.received[0]["separation"]
    assert separation["level"] == "danger" and separation["speed_scale"] == 0.0
    assert separation["reason"] in ("telemetry_stale", "no_fresh_view")


def test_a_view_the_predictor_calls_fail_is_a_camera_fault_to_the_guard(edge, cloud):
    """A camera that still sends frames but shows nobody (a black image, its tracker silent)
    is P2's fail at the tick; the guard hears it and says stop (camera_fault), where it used
    to read the empty view as nobody there (nobody_seen, safe)."""
    from shared.guard import GuardClient
    from shared.keys import robot_calibration_key
    from shared.wire import encode_robot_calibration
    from tests.edge.pipeline.test_guard import robot_cal

    stop = threading.Event()

    def feed() -> None:
        seq = 0
        while not stop.is_set():
            now = time.time()
            z = np.zeros((2, 7))
            samples = JointSamples(seq=seq, t=np.array([now - 0.005, now]), tau_j=z,
                                   tau_ext=z, q=z, dq=z)  # fmt: skip
            edge.put(robot_joints_key("cell-1", "panda"), encode_joints(samples))
            edge.put(frames_key("cam-1"), encode_frame(frame(seq, now, bodies=False)))
            seq += 1
            time.sleep(1 / 30)

    feeder = threading.Thread(target=feed, daemon=True)
    with GuardClient(edge.session, "cell-1") as client:
        edge.put(robot_calibration_key("cell-1", "panda"), encode_robot_calibration(robot_cal()))
        edge.put(camera_calibration_key("cell-1", "cam-1"), encode_calibration(calibration()))
        feeder.start()
        try:
            wait_until(lambda: cloud.received, what="a prediction")
            assert cloud.received[0]["safety"]["label"] == "fail"  # nobody in view
            wait_until(lambda: client.current().reason == "camera_fault", what="a camera fault")
            assert client.current().speed_scale == 0.0
        finally:
            stop.set()
            feeder.join(5)


def test_a_robot_calibration_file_places_the_robot_from_the_start(tmp_path, cloud):
    from shared.guard import GuardClient

    path = tmp_path / "panda.json"
    base = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.8], [0, 0, 0, 1]]
    path.write_text(json.dumps({"robot_id": "panda", "model": "panda", "calibration_id": "f1",
                                "world_from_robot_base": base}))  # fmt: skip
    e = Edge(tmp_path, cloud, cells=["cell-1"], robot_calibrations=[str(path)])
    try:
        with GuardClient(e.session, "cell-1") as client:
            # the configured cell's interval messages: placed, but no telemetry yet
            wait_until(lambda: client.current().reason == "telemetry_stale", what="the robot")
    finally:
        e.close()


def test_an_unreadable_robot_calibration_file_refuses_to_start(tmp_path, cloud):
    (tmp_path / "bad.json").write_text("{")
    settings = EdgeSettings(models=write_model_dir(tmp_path / "models"), cloud_url=cloud.url,
                            cloud_token=cloud.token, spool=tmp_path / "spool",
                            allow_untrained=True, cells=["cell-1"],
                            robot_calibrations=[str(tmp_path / "bad.json")])  # fmt: skip
    with pytest.raises(ConfigError, match=r"bad\.json.*not JSON"):
        EdgeRuntime(settings)


def _int8_copies(models) -> None:
    """An int8 manifest beside each fp32 one (the same tiny graph: only the choice matters)."""
    for name in ("fusion", "safety", "contact"):
        fp32 = model_path(models, name)
        text = fp32.read_text().replace('"precision": "fp32"', '"precision": "int8"')
        fp32.with_name("model.int8.json").write_text(text)


@pytest.mark.parametrize(
    ("flags", "expected"),
    [("avx2 fma avx512f avx512_vnni amx_tile amx_int8", "int8"), ("avx2 fma", "fp32")],
)
def test_the_edge_loads_int8_only_on_a_cpu_that_multiplies_it_and_logs_why(
    tmp_path, cloud, monkeypatch, caplog, flags, expected
):
    from edge.inference import cpu
    from edge.service import runtime as runtime_module

    models = write_model_dir(tmp_path / "models")
    _int8_copies(models)
    fake = cpu.parse_cpuinfo(f"model name\t: Fake CPU 9000\nflags\t\t: {flags}\n")
    monkeypatch.setattr(runtime_module, "cpu_info", lambda: fake)
    settings = EdgeSettings(
        models=models,
        cloud_url=cloud.url,
        cloud_token="t",
        spool=tmp_path / "s",
        http_port=0,
        allow_untrained=True,
    )
    with caplog.at_level("INFO", logger="edge.service.runtime"):
        runtime = EdgeRuntime(settings)
    try:
        assert {m.manifest.precision for m in (runtime.models.fusion, runtime.models.safety)} == {
            expected
        }
        said = caplog.text
        assert "cpu Fake CPU 9000, vector extensions AVX2" in said
        assert "inference backend onnxruntime (the default)" in said
        assert f"precision {expected} (" in said
        assert ("VNNI" if expected == "int8" else "no VNNI or AMX") in said
        info = runtime.metrics.registry.get_sample_value(
            "hrc_edge_cpu_info",
            {
                "model": "Fake CPU 9000",
                "vector": ",".join(fake.vector_extensions),
                "precision": expected,
                "precision_reason": runtime.precision.reason,
            },
        )
        assert info == 1.0
    finally:
        runtime.stop()


def test_an_operator_forced_precision_wins_over_the_cpu_table(tmp_path, cloud, monkeypatch):
    from edge.inference import cpu
    from edge.service import runtime as runtime_module

    models = write_model_dir(tmp_path / "models")
    _int8_copies(models)
    avx2 = cpu.parse_cpuinfo("model name\t: AMD EPYC\nflags\t\t: avx2 fma\n")
    monkeypatch.setattr(runtime_module, "cpu_info", lambda: avx2)
    settings = EdgeSettings(
        models=models,
        cloud_url=cloud.url,
        cloud_token="t",
        spool=tmp_path / "s",
        http_port=0,
        allow_untrained=True,
        precision="int8",
    )
    runtime = EdgeRuntime(settings)
    try:
        assert runtime.models.fusion.manifest.precision == "int8"
        assert runtime.precision.reason == "set by the operator (--precision)"
    finally:
        runtime.stop()


def test_readyz_and_a_gauge_say_when_the_models_cannot_keep_up_and_a_camera_slows(tmp_path, cloud):
    e = Edge(tmp_path, cloud, keep_up_interval_s=0.5, keep_up_max_tick_s=5.0)
    try:

        def publish(seconds: float, first: int) -> int:
            seq, end = first, time.monotonic() + seconds
            while time.monotonic() < end:
                e.put(frames_key(), encode_frame(frame(seq, time.time())))
                seq += 1
                time.sleep(1 / 30)
            return seq

        seq = publish(3.5, 0)  # more than half the 5 s window: the frame rate is measured
        checks = json.loads(e.get("/readyz")[1])["checks"]
        state = checks["keeping_up"]["detail"]
        assert checks["keeping_up"]["ok"] is True, state
        assert state["keeping_up"] is True and state["served_vps"] > state["offered_vps"] > 0, state
        assert e.metric("hrc_edge_models_keep_up_ratio") > 1
        # the models now report 10 s per video: far below the 1-2 videos/s offered
        runtime = e.runtime
        runtime.predictor.on_models = lambda videos, _s: runtime.keep_up.observe_models(
            videos, 10.0 * videos
        )
        publish(3.0, seq)
        status, body = e.get("/readyz")
        state = json.loads(body)["checks"]["keeping_up"]["detail"]
        assert status == 200  # visible, not failing
        assert state["keeping_up"] is False
        assert state["strides"]["cell-1/cam-1"] > 15
        assert e.metric("hrc_edge_models_keep_up_ratio") < 1
        assert e.metric("hrc_edge_camera_stride", cell="cell-1", camera="cam-1") > 15
    finally:
        e.close()


def test_a_scripted_lean_in_leaves_an_incident_file_that_replays(tmp_path, cloud):
    """The real runtime, guard and uplink: a person walks up to the robot; the guard's danger
    opens an incident whose file holds the seconds before (safe), the danger, the predictions
    and the cloud's stop instruction (from the ingest reply), and opens as a replay."""
    from edge.incidents.store import list_incidents
    from edge.sources.mcap_replay import RecordingReplay
    from edge.twin.recording import RecordingReader
    from tests.edge.incidents.helpers import instruction
    from tests.edge.support.separation_cell import feeding_separation

    edge = Edge(tmp_path, cloud, incidents_before_s=3.0, incidents_after_s=0.5)
    directory = tmp_path / "incidents"  # beside the spool by default
    lean_in = threading.Event()

    def lean_in_files():
        return [i for i in list_incidents(directory)[0] if i.reason == "separation"]

    try:
        with feeding_separation(edge, lean_in=lean_in):
            wait_until(
                lambda: (g := edge.runtime.guard.last.get("cell-1")) and g.reason == "clear",
                what="a clear verdict",
            )
            wait_until(lambda: cloud.received, what="a prediction")
            time.sleep(1.0)  # a second of safe in the ring
            cloud.instructions = [instruction(time.time(), 2, stop=True)]  # the cloud stops
            lean_in.set()
            wait_until(lambda: edge.runtime.guard.last["cell-1"].level == "danger", what="danger")
            time.sleep(0.5)
            lean_in.clear()  # back out: the incident ends after_s later
            (info,) = wait_until(lean_in_files, timeout=20, what="the incident file")
        _, body = edge.get("/incidents")
        listed = json.loads(body)
        assert info.path.name in [i["file"] for i in listed["incidents"]]
        assert listed["recorder"]["queue_dropped"] == 0
        _, ready = edge.get("/readyz")
        assert json.loads(ready)["checks"]["incidents"]["ok"] is True
    finally:
        edge.close()
    with RecordingReader(info.path) as reader:
        records = list(reader.records())
        assert set(reader.schemas) == {r.topic for r in records}
    guards = [(r.t, json.loads(r.data)) for r in records if r.topic == "hrc/cell-1/guard"]
    # the second before the lean-in was safe (earlier, the start's stop may be in the window)
    before = [g for t, g in guards if 0 < info.trigger_at - t <= 1.0]
    assert before and all(g["level"] != "danger" for g in before)
    guards = [g for _, g in guards]
    assert any(g["level"] == "danger" and g["reason"] == "separation" for g in guards)
    assert any(r.topic == "hrc/cell-1/edge/edge-1/prediction" for r in records)
    stops = [json.loads(r.data) for r in records if r.topic == "hrc/cell-1/instruction"]
    assert [s["seq"] for s in stops] == [2] and stops[0]["command"]["kind"] == "stop"
    replay = RecordingReplay(info.path)
    assert replay.keys() == [] and list(replay.schedule()) == []
    replay.close()


def test_an_incident_directory_it_cannot_create_refuses_to_start(tmp_path, cloud):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    settings = EdgeSettings(
        models=write_model_dir(tmp_path / "models"),
        cloud_url=cloud.url,
        cloud_token=cloud.token,
        spool=tmp_path / "spool",
        http_port=0,
        allow_untrained=True,
        incidents_dir=blocker / "incidents",
    )
    runtime = EdgeRuntime(settings)
    with pytest.raises(ConfigError, match=r"incident directory .*incidents_dir"):
        runtime.start()
    assert runtime.health is None and runtime.session is None  # nothing left running


def test_with_incidents_off_nothing_is_recorded_and_the_route_says_so(tmp_path, cloud):
    edge = Edge(tmp_path, cloud, incidents=False)
    try:
        edge.tick(0)  # the guard says stop (no robot): no incident without the recorder
        status, body = edge.get("/incidents")
        assert status == 404 and "off" in json.loads(body)["detail"]
    finally:
        edge.close()
    assert not (tmp_path / "incidents").exists()
