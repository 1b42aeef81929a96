"""The edge checks its token when it starts, and /readyz and the metrics show the cloud
refusing its uploads or judging its live predictions old (a real HTTP cloud stub)."""

from __future__ import annotations

import json

import pytest

from edge.errors import ConfigError
from edge.service.runtime import EdgeRuntime
from edge.settings import EdgeSettings
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.helpers import wait_until
from tests.edge.support.onnx_models import write_model_dir
from tests.edge.support.runtime import Edge, free_port


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


def _settings(tmp_path, cloud: CloudStub, token: str) -> EdgeSettings:
    return EdgeSettings(
        models=write_model_dir(tmp_path / "models"),
        cloud_url=cloud.url,
        cloud_token=token,
        zenoh_listen=[f"tcp/127.0.0.1:{free_port()}"],
        spool=tmp_path / "spool",
        http_port=0,
        allow_untrained=True,
    )


def test_a_token_the_cloud_refuses_stops_the_start_naming_the_401(tmp_path, cloud):
    runtime = EdgeRuntime(_settings(tmp_path, cloud, "not-the-token"))
    with pytest.raises(ConfigError, match=r"refused the edge's token: HTTP 401 from .*/v1/whoami"):
        runtime.start()
    assert runtime.health is None and runtime.session is None
    assert cloud.statuses == []  # no prediction was posted


def test_a_token_of_another_role_stops_the_start(tmp_path, cloud):
    cloud.role = "robot"
    runtime = EdgeRuntime(_settings(tmp_path, cloud, cloud.token))
    with pytest.raises(ConfigError, match="has role robot; the edge needs role edge"):
        runtime.start()


def _cloud_check(edge: Edge) -> tuple[int, dict]:
    status, body = edge.get("/readyz")
    return status, json.loads(body)["checks"]["cloud"]


@pytest.mark.parametrize(("status", "label"), [(401, "401"), (403, "403"), (503, "5xx")])
def test_refused_uploads_make_the_edge_not_ready_and_are_counted(tmp_path, cloud, status, label):
    edge = Edge(tmp_path, cloud)
    try:
        assert _cloud_check(edge)[1]["ok"] is True
        cloud.status_override = status
        edge.tick(0)
        wait_until(
            lambda: edge.metric("hrc_edge_uplink_refusals_total", status=label) >= 3,
            what="three refusals",
        )
        code, check = _cloud_check(edge)
        assert code == 503
        assert check["ok"] is False
        assert check["detail"]["last_refusal"]["status"] == label
        assert check["detail"]["refusals_in_a_row"] >= 3
        assert edge.runtime.uplink.pending >= 1  # kept for when the cloud takes it
        cloud.status_override = None
        wait_until(lambda: _cloud_check(edge)[1]["ok"], what="ready again")
        assert len(cloud.received) == 1
    finally:
        edge.close()


def test_live_predictions_the_cloud_judges_old_make_the_edge_not_ready(tmp_path, cloud):
    edge = Edge(tmp_path, cloud)
    try:
        cloud.judge_old = True
        edge.tick(0)
        wait_until(
            lambda: edge.metric("hrc_edge_uplink_verdicts_total", verdict="old") >= 1,
            what="an old verdict",
        )
        code, check = _cloud_check(edge)
        assert code == 503 and check["ok"] is False
        assert check["detail"]["old_fraction"] == 1.0
        assert edge.metric("hrc_edge_uplink_old_fraction") == 1.0
        cloud.judge_old = False
        seq = 15
        while not _cloud_check(edge)[1]["ok"]:  # fresh verdicts outweigh the old ones
            assert seq < 15 * 10, _cloud_check(edge)
            edge.tick(seq)
            seq += 15
        assert edge.metric("hrc_edge_uplink_verdicts_total", verdict="applied") >= 1
    finally:
        edge.close()
