"""An edge runtime started in-process on a real zenoh listener, a free HTTP port and a real
HTTP cloud stub, with a publisher session connected to it (the runtime's and live view's
tests)."""

from __future__ import annotations

import socket
import time
import urllib.error
import urllib.request

from edge.service.runtime import EdgeRuntime
from edge.settings import EdgeSettings
from edge.zenoh_config import build_zenoh_config, open_session
from shared.keys import camera_frame_key
from shared.wire import encode_frame
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.frames import frame
from tests.edge.support.helpers import MatchedPublishers, wait_until
from tests.edge.support.onnx_models import write_model_dir


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Edge:
    """A started runtime plus a publisher session connected to it."""

    def __init__(self, tmp_path, cloud: CloudStub, **overrides) -> None:
        port = free_port()
        self.settings = EdgeSettings(
            models=overrides.pop("models", None) or write_model_dir(tmp_path / "models"),
            cloud_url=cloud.url,
            cloud_token=cloud.token,
            zenoh_listen=[f"tcp/127.0.0.1:{port}"],
            spool=tmp_path / "spool",
            http_port=0,
            uplink_backoff_base_s=0.02,
            uplink_backoff_max_s=0.2,
            allow_untrained=overrides.pop("allow_untrained", True),  # test models are random
            **overrides,
        )
        self.runtime = EdgeRuntime(self.settings)
        self.runtime.start()
        self.session = open_session(build_zenoh_config(connect=[f"tcp/127.0.0.1:{port}"]))
        self._publishers = MatchedPublishers(self.session, "a subscriber")

    def put(self, key: str, payload: bytes) -> None:
        self._publishers.put(key, payload)

    def tick(self, first_seq: int, camera: str = "cam-1") -> None:
        """Publish one tick's 15 frames, captured now (the edge drops frames far from its clock),
        and wait until the edge ran that tick."""
        before = self.metric("hrc_edge_ticks_total", camera=camera)
        for i in range(first_seq, first_seq + 15):
            self.put(frames_key(camera), encode_frame(frame(i, time.time())))
        wait_until(
            lambda: self.metric("hrc_edge_ticks_total", camera=camera) > before, what="a tick"
        )

    def metric(self, name: str, **labels: str) -> float:
        return self.runtime.metrics.registry.get_sample_value(name, labels) or 0.0

    def get(self, path: str) -> tuple[int, bytes]:
        status, _, body = self.fetch(path)
        return status, body

    def fetch(
        self, path: str, headers: dict[str, str] | None = None, base: str | None = None
    ) -> tuple[int, dict[str, str], bytes]:
        """(status, headers, body) of a GET on the edge's HTTP port (or ``base``)."""
        request = urllib.request.Request(
            (base or self.runtime.health.url) + path, headers=headers or {}
        )
        try:
            with urllib.request.urlopen(request, timeout=10) as resp:
                return resp.status, dict(resp.headers), resp.read()
        except urllib.error.HTTPError as exc:
            return exc.code, dict(exc.headers), exc.read()

    def close(self) -> None:
        self.session.close()
        self.runtime.stop()


def frames_key(camera: str = "cam-1") -> str:
    return camera_frame_key("cell-1", camera)
