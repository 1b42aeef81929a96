"""End to end on loopback: sources -> zenoh -> ``hrc edge`` -> HTTP -> ``hrc cloud``.

Real processes, real zenoh sessions, real onnxruntime on the exported tiny networks, the
real decision service on SQLite. Each test builds what it needs (conftest.py).
"""

from __future__ import annotations

import json
import subprocess
import threading
import time

import msgpack
import numpy as np
import pytest

from shared.keys import camera_frame_key
from shared.robot_client import RobotClient
from shared.wire import encode_frame
from tests.edge.support.frames import frame
from tests.edge.support.helpers import wait_until
from tests.edge.support.onnx_models import model_path
from tests.integration.conftest import CELL, HRC, NTU_SKELETON, Cloud, Edge, clean_env, free_port

KEY = camera_frame_key(CELL, "cam-1")


def tick(edge: Edge, first_seq: int, camera_key: str = KEY) -> None:
    """Publish one tick's 15 frames and wait until the edge has run it."""
    before = edge.metric("hrc_edge_ticks_total", camera=camera_key.split("/")[3])
    for i in range(first_seq, first_seq + 15):
        edge.put(camera_key, encode_frame(frame(i, time.time())))
    wait_until(
        lambda: edge.metric("hrc_edge_ticks_total", camera=camera_key.split("/")[3]) > before,
        timeout=30,
        what=f"the tick after frame {first_seq + 14}",
    )


def test_the_ntu_clip_comes_back_from_the_cloud_as_an_instruction(tiny_models, tmp_path, processes):
    cloud = Cloud(tmp_path).start()
    processes.append(cloud)
    edge = Edge(tmp_path, tiny_models, cloud)
    processes.append(edge)
    seen = []
    done = threading.Event()

    def follow() -> None:
        with RobotClient(cloud.url, cloud.token, CELL, wait=1.0) as client:
            while not done.is_set():
                seen.append(client.next())

    follower = threading.Thread(target=follow, daemon=True)
    follower.start()
    sim = subprocess.run(
        [*HRC, "sim", "ntu", str(NTU_SKELETON), "--cell", CELL, "--camera", "ntu",
         "--zenoh-connect", edge.endpoint, "--max-rate", "--block-frames",
         "--wait-subscribers", "20"],
        env=clean_env(), capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert sim.returncode == 0, sim.stdout + sim.stderr
    # Every one of the clip's 103 frames went through ingest, and ticks ran on them.
    wait_until(lambda: edge.metric("hrc_edge_frames_received_total", camera="ntu") == 103)
    assert edge.metric("hrc_edge_ticks_total", camera="ntu") >= 1
    assert edge.metric("hrc_edge_images_decoded_total", camera="ntu") >= 1

    def based_on_ntu():
        return [
            i
            for i in seen
            if "ntu" in i.basis.cameras and any(":ntu:" in p for p in i.basis.prediction_ids)
        ]

    found = wait_until(based_on_ntu, timeout=30, what="an instruction based on the NTU camera")
    ids = set(cloud.audit_ids())
    assert set(found[0].basis.prediction_ids) <= ids
    assert all(p.startswith("it-edge:") for p in found[0].basis.prediction_ids)
    # Provenance: the basis names the files the edge loaded, by their manifests.
    shas = {
        name: json.loads(model_path(tiny_models, name).read_text())["onnx_sha256"][:12]
        for name in ("fusion", "safety", "contact")
    }

    def modelled():
        return [i for i in based_on_ntu() if i.basis.cameras["ntu"].model is not None]

    basis = wait_until(modelled, timeout=30, what="a basis naming the NTU camera's model")[0].basis
    done.set()
    assert basis.cameras["ntu"].model.sha256 == shas["safety"]
    assert basis.models and {m.name: m.sha256 for m in basis.models}.items() <= shas.items()
    assert basis.unattributed == []
    audit = cloud.get(f"/v1/cells/{CELL}/predictions", limit=1000)["predictions"]
    named = [m for e in audit for m in e["prediction"]["models"]]
    assert named and {m["name"]: m["sha256"] for m in named}.items() <= shas.items()
    follower.join(5)


def test_malformed_frames_are_counted_and_dropped_while_good_frames_flow(
    tiny_models, tmp_path, processes
):
    cloud = Cloud(tmp_path).start()
    processes.append(cloud)
    edge = Edge(tmp_path, tiny_models, cloud)
    processes.append(edge)
    tick(edge, 0)
    good = msgpack.unpackb(encode_frame(frame(99, 1_700_000_000.0)), raw=False)
    body = good["bodies"][0]
    bad = [
        encode_frame(frame(99, 1_700_000_000.0))[:60],  # truncated msgpack
        msgpack.packb(dict(good, bodies=[dict(body, joints=b"\0" * 24)])),  # wrong shape
        msgpack.packb(
            dict(good, bodies=[dict(body, joints=np.full((25, 3), np.nan, "<f4").tobytes())])
        ),  # NaN joints
        msgpack.packb({k: v for k, v in good.items() if k != "seq"}),  # missing field
        msgpack.packb(dict(good, rgb=dict(good["rgb"], width=100_000, height=100_000))),
        b"\x00\x01not msgpack at all",
    ]
    for payload in bad:
        edge.put(KEY, payload)
    tick(edge, 15)
    tick(edge, 30)
    dropped = {
        dict(labels)["reason"]: value
        for (name, labels), value in edge.metrics().items()
        if name == "hrc_edge_frames_dropped_total"
    }
    for reason in ("truncated", "bad_shape", "non_finite", "missing_field", "too_large"):
        assert dropped.get(reason, 0) >= 1, (reason, dropped)
    assert sum(dropped.values()) == len(bad)
    assert edge.metric("hrc_edge_frames_received_total", camera="cam-1") == 45
    assert edge.metric("hrc_edge_ticks_total", camera="cam-1") == 3
    wait_until(lambda: len(cloud.audit_ids()) == 3, what="the three predictions in the cloud")


def test_while_the_cloud_is_down_nothing_is_lost_and_the_order_is_kept(
    tiny_models, tmp_path, processes
):
    cloud = Cloud(tmp_path).start()
    processes.append(cloud)
    # The uplink posts predictions younger than uplink_live_s before the backlog (by design:
    # the cell's state is current at once after an outage); with a tiny live window every
    # spooled prediction is backlog, whose order this test checks (with the default 2 s,
    # predictions 3 and 4 were still live when a loaded box restarted the cloud in time).
    edge = Edge(tmp_path, tiny_models, cloud, env={"HRC_UPLINK_LIVE_S": "0.001"})
    processes.append(edge)
    tick(edge, 0)
    wait_until(lambda: len(cloud.audit_ids()) == 1, what="the first prediction in the cloud")
    cloud.stop()
    for k in range(1, 5):
        tick(edge, 15 * k)
    wait_until(lambda: edge.metric("hrc_edge_uplink_errors_total", kind="network") >= 1)
    # All four in the spool before the cloud returns (one still in memory would be sent first).
    wait_until(lambda: edge.metric("hrc_edge_spool_depth") == 4, what="four spooled predictions")
    cloud.start()  # same port, same database
    wait_until(lambda: len(cloud.audit_ids()) == 5, timeout=30, what="all five after recovery")
    wait_until(lambda: len(edge.produced) == 5, what="five predictions on zenoh")
    produced = [p.id for p in edge.produced]
    assert cloud.audit_ids() == produced
    wait_until(lambda: edge.metric("hrc_edge_spool_depth") == 0, what="an empty spool")


@pytest.mark.slow
def test_a_restarted_edge_replays_its_spool(tiny_models, tmp_path, processes):
    cloud = Cloud(tmp_path, port=free_port())  # not started: the cloud is away
    processes.append(cloud)
    spool = tmp_path / "spool"
    first = Edge(tmp_path, tiny_models, cloud, name="edge-1", spool=spool)
    processes.append(first)
    for k in range(3):
        tick(first, 15 * k)
    wait_until(lambda: len(first.produced) == 3, what="three predictions on zenoh")
    produced = [p.id for p in first.produced]
    assert first.stop() == 0
    assert "3 predictions kept in the spool" in first.child.tail()
    cloud.start()
    second = Edge(tmp_path, tiny_models, cloud, name="edge-2", spool=spool)
    processes.append(second)
    wait_until(lambda: len(cloud.audit_ids()) == 3, timeout=30, what="the replayed spool")
    assert cloud.audit_ids() == produced
    tick(second, 0)  # the restarted edge's own ids do not collide with the first run's
    wait_until(lambda: len(cloud.audit_ids()) == 4, what="the new prediction")
    new = cloud.audit_ids()[-1]
    assert new.split(":")[1] != produced[0].split(":")[1]  # boot counter moved on
