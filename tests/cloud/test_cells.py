"""A cell's expected sources (cameras and robots, from the cells file) and unknown contact,
through the real service: a silent configured source shows in the basis and the metrics,
and telemetry that is expected but missing is never read as no_contact."""

from __future__ import annotations

import json
import re

import pytest

from cloud.cells import CellsConfig
from cloud.errors import ConfigError
from tests.cloud.conftest import ADMIN, EDGE, auth, post, prediction


def _cells_file(tmp_path, **cell):
    path = tmp_path / "cells.json"
    path.write_text(json.dumps({"cells": {"cell-1": {
        "tool_storage": {"x": 1, "y": 0}, "handover": {"x": 2, "y": 0}, "follow_distance": 1,
        **cell}}}))  # fmt: skip
    return path


def _plan(cell="cell-1", **kw):
    return [
        prediction(cell, action="part_picking", safety="passing", **kw),
        prediction(cell, action="robot_leaving", safety="passing", **kw),
    ]


def _metric(client, line: str) -> float | None:
    for row in client.get("/metrics", headers=auth(ADMIN)).text.splitlines():
        if row.startswith(line + " "):
            return float(row.split()[-1])
    return None


def test_a_configured_robot_without_telemetry_slows_the_plan_instead_of_full_speed(
    make_server, tmp_path
):
    # The probe: a dead telemetry feed gave safe at full speed.
    live = make_server(cells_file=_cells_file(tmp_path, robots=["panda"]))
    with live.client(EDGE) as edge, live.client(None) as anon:
        inst = post(edge, *_plan()).json()["instructions"][0]
        assert _metric(anon, 'hrc_cloud_source_up{cell="cell-1",kind="robot",source="panda"}') == 0
    assert inst["safety_level"] == "caution"
    assert inst["command"]["kind"] == "move" and inst["command"]["speed_scale"] == 0.3
    assert inst["basis"]["contact"] is None and inst["basis"]["contact_unknown"] == "missing"
    assert inst["basis"]["robots"] == {
        "panda": {"fresh": False, "prediction_id": None, "model": None}
    }


def test_interaction_with_unknown_contact_is_a_stop(make_server, tmp_path):
    live = make_server(cells_file=_cells_file(tmp_path, robots=["panda"]))
    with live.client(EDGE) as edge:
        r = post(edge, prediction("cell-1", safety="interaction", contact_unknown="stale"))
    inst = r.json()["instructions"][0]
    assert inst["safety_level"] == "danger" and inst["command"]["kind"] == "stop"
    assert inst["basis"]["contact_unknown"] == "stale"


def test_a_configured_camera_that_is_silent_shows_in_the_basis_and_the_metrics(
    make_server, tmp_path
):
    live = make_server(cells_file=_cells_file(tmp_path, cameras=["cam-1", "cam-2"]))
    with live.client(EDGE) as edge, live.client(None) as anon:
        inst = post(edge, *_plan()).json()["instructions"][0]
        up = 'hrc_cloud_source_up{cell="cell-1",kind="camera",source="%s"}'
        assert _metric(anon, up % "cam-1") == 1 and _metric(anon, up % "cam-2") == 0
    assert inst["basis"]["cameras"]["cam-2"] == {"state": None, "fresh": False,
                                                 "prediction_id": None, "model": None}  # fmt: skip
    # nobody may take over for cam-2: what it should see is unknown
    assert inst["command"]["kind"] == "hold" and inst["basis"]["reason"] == "camera_fault"
    assert inst["basis"]["camera_faults"] == ["cam-2"]


def test_a_camera_allowed_to_take_over_keeps_the_plan_when_the_other_fails(make_server, tmp_path):
    cells = _cells_file(tmp_path, cameras=["cam-1", "cam-2"], takeover={"cam-2": ["cam-1"]})
    live = make_server(cells_file=cells)
    with live.client(EDGE) as edge:
        post(edge, *_plan())
        inst = post(edge, prediction("cell-1", "cam-2", safety="fail")).json()["instructions"][0]
        assert inst["command"]["kind"] == "move" and inst["safety_level"] == "safe"
        assert inst["basis"]["camera_faults"] == []  # P2 fig. 5b: the second camera takes over
        # cam-1 fails too: nobody sees the cell
        inst = post(edge, prediction("cell-1", safety="fail")).json()["instructions"][0]
    assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] == "cameras_failed"
    assert inst["basis"]["camera_faults"] == ["cam-1", "cam-2"]


def test_the_only_camera_reporting_fail_stops_an_unconfigured_cell(make_server):
    live = make_server()
    with live.client(EDGE) as edge:
        post(edge, *_plan())
        inst = post(edge, prediction("cell-1", safety="fail")).json()["instructions"][0]
    assert inst["command"]["kind"] == "stop" and inst["safety_level"] == "danger"
    assert inst["basis"]["reason"] == "cameras_failed" and inst["basis"]["camera_faults"] == [
        "cam-1"
    ]


@pytest.mark.parametrize(
    "takeover,named",
    [
        ({"cam-9": ["cam-1"]}, "takeover.cam-9"),
        ({"cam-2": ["cam-9"]}, "takeover.cam-2: 'cam-9'"),
        ({"cam-1": ["cam-1"]}, "takeover.cam-1"),
    ],
)
def test_a_takeover_map_naming_an_unknown_camera_is_a_config_error(tmp_path, takeover, named):
    path = _cells_file(tmp_path, cameras=["cam-1", "cam-2"], takeover=takeover)
    with pytest.raises(ConfigError, match=re.escape(named)):
        CellsConfig.from_file(path)


def test_telemetry_seen_once_stays_expected_after_a_restart(make_server):
    live = make_server()
    with live.client(EDGE) as edge:
        first = post(edge, *_plan(contact="no_contact")).json()["instructions"][0]
        assert first["safety_level"] == "safe"
    live.stop()
    again = make_server()
    with again.client(EDGE) as edge:
        inst = post(edge, *_plan()).json()["instructions"][0]  # no telemetry now
    assert inst["basis"]["contact_unknown"] == "missing"
    assert inst["safety_level"] == "caution"


def test_a_cell_without_robots_configured_and_never_seen_may_use_no_contact(make_server):
    live = make_server()
    with live.client(EDGE) as edge:
        inst = post(edge, *_plan()).json()["instructions"][0]
    assert inst["basis"]["contact"] == "no_contact" and inst["basis"]["contact_unknown"] is None
    assert inst["safety_level"] == "safe" and inst["command"]["speed_scale"] == 1.0
