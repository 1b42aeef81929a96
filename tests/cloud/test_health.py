"""Liveness: an error in one engine message never ends the engine thread; a dead or hung
engine makes /healthz 503 (the liveness probe restarts the process), and ``hrc cloud`` exits
non-zero when the engine thread ends."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from concurrent.futures import Future
from pathlib import Path

import httpx
import pytest

from tests.cloud.conftest import EDGE, ROBOT_1, post, prediction
from tests.polling import wait_until

ROOT = Path(__file__).resolve().parents[2]


class _Dies(BaseException):
    """Not an ``Exception``: nothing in the engine may swallow it, so the thread ends."""


class _Job:
    """A queued job whose handling raises (or hangs): what a bug in a job type does."""

    weight = 0

    def __init__(self, raises: BaseException | None = None, hold: threading.Event | None = None):
        self.future: Future = Future()
        self._raises, self._hold = raises, hold

    def cells(self) -> set[str]:
        if self._hold is not None:
            self._hold.wait(30)
        if self._raises is not None:
            raise self._raises
        return set()


def _engine(live):
    return live.server.config.app.state.services.engine


def _engine_errors(client: httpx.Client) -> float:
    for row in client.get("/metrics").text.splitlines():
        if row.startswith("hrc_cloud_engine_errors_total "):
            return float(row.split()[1])
    raise AssertionError("no hrc_cloud_engine_errors_total")


def test_a_message_that_raises_is_counted_and_the_engine_keeps_deciding(make_server):
    live = make_server()
    with live.client() as admin, live.client(EDGE) as edge, live.client(ROBOT_1) as robot:
        before = _engine_errors(admin)
        bad = _Job(raises=RuntimeError("a bug in one message"))
        _engine(live)._queue.put(bad)
        wait_until(lambda: _engine_errors(admin) == before + 1, what="the error counted")
        assert isinstance(bad.future.exception(timeout=5), RuntimeError)  # answered, not hung
        # the engine still decides: a fresh prediction moves the cell off no_data
        assert post(edge, prediction("cell-1", action="part_picking", safety="passing")).is_success
        inst = robot.get("/v1/cells/cell-1/instruction").json()
        assert inst["basis"]["reason"] != "no_data"
        assert admin.get("/healthz").status_code == 200
        assert admin.get("/readyz").status_code == 200


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_dead_engine_fails_healthz_and_readyz(make_server):
    live = make_server()
    with live.client(None) as anon:
        assert anon.get("/healthz").status_code == 200
        _engine(live)._queue.put(_Job(raises=_Dies()))
        r = wait_until(
            lambda: (r := anon.get("/healthz")).status_code == 503 and r, what="/healthz 503"
        )
        assert r.json()["status"] == "failing"
        assert "engine" in r.json()["detail"]
        ready = anon.get("/readyz")
        assert ready.status_code == 503 and "engine" in ready.json()["detail"]


def test_a_hung_engine_fails_healthz_until_it_turns_again(make_server):
    live = make_server(engine_stall_after=1.0)
    hold = threading.Event()
    with live.client(None) as anon:
        _engine(live)._queue.put(_Job(hold=hold))
        try:
            r = wait_until(
                lambda: (r := anon.get("/healthz")).status_code == 503 and r,
                what="/healthz 503 while the engine hangs",
            )
            assert "engine: stalled" in r.json()["detail"]
        finally:
            hold.set()
        wait_until(lambda: anon.get("/healthz").status_code == 200, what="alive again")


# The engine thread is ended from inside the real `hrc cloud` process: its first message
# after start raises something no handler may swallow.
_KILL_ENGINE = """
import sys, threading
from concurrent.futures import Future
from cloud.engine import loop

class Dies(BaseException):
    pass

class Job:
    weight = 0
    def __init__(self):
        self.future = Future()
    def cells(self):
        raise Dies()

start = loop.Engine.start
def start_then_kill(self):
    out = start(self)
    threading.Timer(1.0, lambda: self._queue.put(Job())).start()
    return out
loop.Engine.start = start_then_kill

from hrc.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_hrc_cloud_exits_non_zero_when_the_engine_thread_ends(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "HRC_DATABASE_URL": f"sqlite:///{tmp_path / 'cloud.db'}",
    }
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILL_ENGINE, "cloud", "--dev", "--port", "0"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"hrc cloud kept running, its engine dead: {err[-2000:]}") from None
    assert "HRC_CLOUD_URL=" in out  # it did start
    assert proc.returncode not in (0, None)
    assert "engine: thread ended" in err
