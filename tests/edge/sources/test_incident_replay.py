"""``hrc sim replay`` of an edge incident file, as a real process: it opens and reads the file,
and publishes none of its recorded outputs (guard, predictions, instructions) on zenoh."""

from __future__ import annotations

import subprocess
import sys
import time

from edge.incidents.store import list_incidents
from tests.edge.incidents.helpers import Clock, recorder, run


def test_sim_replay_opens_an_incident_file_and_republishes_no_guard(tmp_path, endpoint, collect):
    clock = Clock()
    rec = recorder(tmp_path, clock, before_s=1.0, after_s=0.5)
    run(rec, clock, 1.0)
    run(rec, clock, 0.3, "danger")
    run(rec, clock, 1.0)
    (info,) = list_incidents(rec.config.directory)[0]
    collector = collect("hrc/**")
    done = subprocess.run(
        [sys.executable, "-m", "hrc", "sim", "replay", str(info.path), "--max-rate",
         "--zenoh-connect", endpoint],
        capture_output=True,
        text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "0 frames, 0 telemetry samples" in done.stdout
    assert "not published (recorded only): hrc/cell-1/edge/edge-1/prediction, " in done.stdout
    time.sleep(0.3)  # anything put would have arrived on loopback by now
    assert collector.samples() == []
