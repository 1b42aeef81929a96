"""Supervision: a dead critical thread fails /readyz and /healthz by name and ends the edge
non-zero; zenoh readiness means connected to a router when one is configured."""

from __future__ import annotations

import json
import threading

import pytest

from edge.delivery.uplink import Uplink
from edge.pipeline.contact import ContactMonitor
from edge.pipeline.guard import GuardLoop
from edge.pipeline.ingest import Ingest
from edge.service.runtime import EdgeRuntime
from edge.settings import EdgeSettings
from edge.zenoh_config import build_zenoh_config, open_session
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.onnx_models import write_model_dir
from tests.edge.support.runtime import Edge, free_port
from tests.polling import wait_until


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


def _die(*_args, **_kwargs):
    raise SystemExit("injected: the thread ends")  # ends a thread without a trace, as a bug might


# Each thread's loop calls one of these every pass; raising SystemExit there ends the thread.
# (name, pipeline depth): the serial ``worker`` is there at depth 0 only, the two stages at 1.
LOOPS = {
    ("worker", 0): (Ingest, "wait_due"),
    ("prepare", 1): (Ingest, "wait_due"),
    ("inference", 1): (EdgeRuntime, "_next_batch"),
    ("contact", 1): (ContactMonitor, "expire"),
    ("uplink", 1): (Uplink, "_drain_to_spool"),
    ("guard", 1): (GuardLoop, "step"),
}


pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")


@pytest.mark.parametrize(("name", "depth"), sorted(LOOPS))
def test_a_dead_critical_thread_fails_readiness_and_health_by_name_and_ends_the_run(
    name, depth, tmp_path, cloud, monkeypatch
):
    e = Edge(tmp_path, cloud, pipeline_depth=depth)
    try:
        assert e.get("/healthz")[0] == 200
        cls, method = LOOPS[name, depth]
        monkeypatch.setattr(cls, method, _die)
        wait_until(lambda: e.get("/readyz")[0] == 503, what=f"/readyz failing on {name}")
        checks = json.loads(e.get("/readyz")[1])["checks"]
        detail = checks[name]["detail"]
        assert checks[name]["ok"] is False
        assert detail == "dead" or detail["thread"] == "dead"
        status, body = e.get("/healthz")
        assert status == 503
        assert json.loads(body)["parts"][name] == "dead"
        never = threading.Event()
        assert e.runtime.wait(never) == f"{name}: dead"  # returns instead of waiting forever
    finally:
        monkeypatch.undo()
        e.close()


def test_hrc_edge_exits_non_zero_when_a_critical_thread_dies(tmp_path, cloud, monkeypatch, capsys):
    from hrc.cli import main

    monkeypatch.setattr(Ingest, "wait_due", _die)
    code = main(
        [
            "edge",
            "--models", str(write_model_dir(tmp_path / "models")),
            "--cloud-url", cloud.url,
            "--cloud-token", cloud.token,
            "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}",
            "--spool", str(tmp_path / "spool"),
            "--http-port", "0",
            "--allow-untrained",  # the test's models are random
        ]
    )  # fmt: skip
    assert code == 3
    assert "hrc edge: failed: prepare: dead" in capsys.readouterr().err


def test_zenoh_is_ready_only_while_connected_to_the_configured_router(tmp_path, cloud):
    port = free_port()
    settings = EdgeSettings(
        models=write_model_dir(tmp_path / "models"),
        cloud_url=cloud.url,
        cloud_token=cloud.token,
        zenoh_connect=[f"tcp/127.0.0.1:{port}"],
        spool=tmp_path / "spool",
        http_port=0,
        allow_untrained=True,
    )
    runtime = EdgeRuntime(settings)
    runtime.start()
    try:
        zenoh_check = lambda: runtime.readiness()["zenoh"]  # noqa: E731
        assert zenoh_check()[0] is False  # no router there
        router = open_session(build_zenoh_config(listen=[f"tcp/127.0.0.1:{port}"], mode="router"))
        try:
            wait_until(lambda: zenoh_check()[0], timeout=30, what="connected to the router")
            assert zenoh_check()[1]["routers"] == 1
        finally:
            router.close()
        wait_until(lambda: not zenoh_check()[0], timeout=30, what="the router gone")
    finally:
        runtime.stop()
