"""The fault suite's criteria can fail: a frozen cloud does not pass for one that stops the
robot, and a duplicate the cloud took as new is counted."""

from __future__ import annotations

import os
import signal
import time

from hrc.faults.harness import World, kill, wait_for
from hrc.faults.scenarios import _flowing, _served_stop


def test_a_frozen_cloud_gives_only_the_clients_local_stop_which_the_criterion_refuses(
    exported_models, tmp_path
):
    world = World(tmp_path, exported_models["tiny"])
    try:
        cloud, _url, edge, _http, _endpoint, follower = _flowing(world)
        os.killpg(cloud.proc.pid, signal.SIGSTOP)  # alive, answering nothing
        frozen = time.monotonic()
        kill(edge)
        local = wait_for(lambda: follower.first_after(frozen, lambda s: s.kind == "stop"), 15)
        time.sleep(2.0)
        assert local is not None, "the robot client must stop on its own"
        assert follower.first_after(frozen, _served_stop) is None
    finally:
        os.killpg(cloud.proc.pid, signal.SIGCONT)
        world.close()
