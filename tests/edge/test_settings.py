"""Edge settings: HRC_ environment, flags over env, lists, validation, no default secret."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from edge.settings import DEFAULT_CONTACT_THRESHOLDS, EdgeSettings

REQUIRED = {"models": "m", "cloud_url": "http://cloud:8080", "cloud_token": "t"}


@pytest.fixture(autouse=True)
def clean_env(monkeypatch):
    import os

    for key in list(os.environ):
        if key.startswith("HRC_"):
            monkeypatch.delenv(key)


def test_every_setting_comes_from_the_hrc_environment(monkeypatch):
    monkeypatch.setenv("HRC_MODELS", "/models")
    monkeypatch.setenv("HRC_CLOUD_URL", "http://cloud:8080/")
    monkeypatch.setenv("HRC_CLOUD_TOKEN", "secret")
    monkeypatch.setenv("HRC_ZENOH_CONNECT", "tcp/10.0.0.5:7447, tcp/10.0.0.6:7447")
    monkeypatch.setenv("HRC_CELLS", "cell-1,cell-2")
    monkeypatch.setenv("HRC_CONTACT_THRESHOLDS", "1,2,3,4,5,6,7")
    monkeypatch.setenv("HRC_HTTP_PORT", "9200")
    monkeypatch.setenv("HRC_VARIANTS", "safety=edge,contact=tiny")
    s = EdgeSettings()
    assert str(s.models) == "/models"
    assert s.variants == ["safety=edge", "contact=tiny"]
    assert s.cloud_url == "http://cloud:8080"
    assert s.cloud_token.get_secret_value() == "secret"
    assert s.zenoh_connect == ["tcp/10.0.0.5:7447", "tcp/10.0.0.6:7447"]
    assert s.cells == ["cell-1", "cell-2"]
    assert s.contact_thresholds == [1, 2, 3, 4, 5, 6, 7]
    assert s.http_port == 9200


def test_an_explicit_value_wins_over_the_environment(monkeypatch):
    monkeypatch.setenv("HRC_EDGE_ID", "from-env")
    assert EdgeSettings(**REQUIRED, edge_id="from-flag").edge_id == "from-flag"


def test_the_cloud_token_has_no_default_and_is_not_printed():
    with pytest.raises(ValidationError, match="cloud_token"):
        EdgeSettings(models="m", cloud_url="http://c:1")
    shown = repr(EdgeSettings(**{**REQUIRED, "cloud_token": "s3cr3t-value"}))
    assert "s3cr3t-value" not in shown


def test_model_shaped_values_default_to_the_manifests_and_the_rest_follow_the_papers():
    s = EdgeSettings(**REQUIRED)
    # None: the loaded manifests say (edge.inference.shapes); stride None: N of the model.
    assert (s.frames, s.skeleton_frames, s.max_bodies, s.contact_window) == (None,) * 4
    assert s.stride is None
    assert s.contact_stride == 10
    assert s.contact_thresholds == list(DEFAULT_CONTACT_THRESHOLDS)
    assert EdgeSettings(**REQUIRED, stride=5, frames=15).stride == 5


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("contact_thresholds", [1.0] * 6, "7 finite positive"),
        ("contact_thresholds", [1.0] * 6 + [-1.0], "7 finite positive"),
        ("edge_id", "bad id/", "A-Za-z0-9"),
        ("cells", ["ok", "no/slash"], "cell"),
        ("cloud_url", "cloud:8080", "http"),
        ("cloud_token", "  ", "empty"),
        ("frames", 0, "greater than or equal"),
    ],
)
def test_bad_values_are_refused_saying_what_was_expected(field, value, message):
    with pytest.raises(ValidationError, match=message):
        EdgeSettings(**{**REQUIRED, field: value})


def test_listen_and_connect_are_exclusive():
    with pytest.raises(ValidationError, match="not both"):
        EdgeSettings(**REQUIRED, zenoh_listen=["tcp/a:1"], zenoh_connect=["tcp/b:1"])


def test_the_cloud_token_is_read_from_the_secret_file_hrc_cloud_token_file(monkeypatch, tmp_path):
    secret = tmp_path / "edge.token"
    secret.write_text("token-from-a-secret-file\n")
    monkeypatch.setenv("HRC_MODELS", "/models")
    monkeypatch.setenv("HRC_CLOUD_URL", "https://cloud:8443")
    monkeypatch.setenv("HRC_CLOUD_TOKEN_FILE", str(secret))
    s = EdgeSettings()
    assert s.cloud_token.get_secret_value() == "token-from-a-secret-file"
    assert "token-from-a-secret-file" not in repr(s)


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "cannot read it"), ("  \n", "the cloud token is empty")],
    ids=["missing-file", "empty-file"],
)
def test_an_unreadable_or_empty_token_file_is_refused(tmp_path, content, message):
    secret = tmp_path / "edge.token"
    if content is not None:
        secret.write_text(content)
    with pytest.raises(ValidationError, match=message):
        EdgeSettings(models="m", cloud_url="http://cloud:8080", cloud_token_file=secret)


def test_without_a_token_or_a_token_file_the_edge_refuses_to_start():
    with pytest.raises(ValidationError, match="cloud_token"):
        EdgeSettings(models="m", cloud_url="http://cloud:8080")


def test_guard_settings_and_robot_calibration_files(tmp_path):
    from pathlib import Path

    from pydantic import ValidationError

    from edge.settings import EdgeSettings

    base = {"cloud_url": "http://c", "cloud_token": "t", "models": tmp_path}
    s = EdgeSettings(**base, cells=["c1"], robot_calibrations=["a.json", "c2=b.yaml"],
                     robot_models=["ur5e=/opt/ur5e.urdf"])  # fmt: skip
    assert s.guard_valid_for_s == 0.2 and s.guard_interval_s == 0.1
    assert [(c, p.name) for c, p in s.robot_calibration_files()] == [
        ("c1", "a.json"), ("c2", "b.yaml"),
    ]  # fmt: skip
    assert s.robot_model_files() == {"ur5e": Path("/opt/ur5e.urdf")}
    with pytest.raises(ValueError, match="CELL=FILE"):
        EdgeSettings(**base, robot_calibrations=["a.json"]).robot_calibration_files()
    with pytest.raises(ValidationError, match="must exceed guard_interval_s"):
        EdgeSettings(**base, guard_valid_for_s=0.1, guard_interval_s=0.1)
    with pytest.raises(ValidationError, match="NAME=URDF"):
        EdgeSettings(**base, robot_models=["no-path"])
    assert s.v_h_floor == "approaching"
    assert EdgeSettings(**base, v_h_floor="always").v_h_floor == "always"
    with pytest.raises(ValidationError, match="v_h_floor"):
        EdgeSettings(**base, v_h_floor="sometimes")


def test_the_edge_monitors_with_the_configured_reading_of_the_speed_floor(tmp_path):
    from edge.service.runtime import separation_monitor
    from edge.settings import EdgeSettings

    base = {"cloud_url": "http://c", "cloud_token": "t", "models": tmp_path}
    for floor in ("approaching", "always"):
        monitor = separation_monitor("c1", EdgeSettings(**base, v_h_floor=floor))
        assert monitor.cell == "c1" and monitor.params.v_h_floor == floor


def test_guard_takeover_pairs_configure_the_cells_monitor_and_bad_ones_are_refused(tmp_path):
    from edge.service.runtime import separation_monitor
    from edge.settings import EdgeSettings

    base = {"cloud_url": "http://c", "cloud_token": "t", "models": tmp_path}
    s = EdgeSettings(**base, guard_takeover="c1/cam-0=cam-1,c1/cam-0=cam-2,c1/cam-1=cam-0")
    assert separation_monitor("c1", s).takeover == {
        "cam-0": frozenset({"cam-1", "cam-2"}),
        "cam-1": frozenset({"cam-0"}),
    }
    assert separation_monitor("c2", s).takeover is None  # not named: any camera covers
    for bad in ("c1/cam-0", "cam-0=cam-1", "c1/cam-0=cam-0", "c1/cam 0=cam-1"):
        with pytest.raises(ValidationError, match="CELL/CAMERA=OTHER"):
            EdgeSettings(**base, guard_takeover=[bad])
