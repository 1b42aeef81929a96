"""hrc eval's separation section: the monitor replayed over a twin recording and scored on
the simulator's geometry (labels' separation_m and safety states)."""

from __future__ import annotations

import json

import pytest

from edge.datasets.synthetic import write_synthetic_recording
from edge.evaluation.separation import evaluate_separation, replay_separation
from edge.separation.protective import ProtectiveParams
from shared.vocab import SafetyState


@pytest.fixture(scope="module")
def scored(safety_recording):
    return evaluate_separation([safety_recording.path])


def test_every_labelled_frame_is_scored_against_its_own_truth(safety_recording, scored):
    frames = [lab for lab in safety_recording.labels if lab.key.endswith("/frame")]
    report = scored["all"]
    assert report["frames"] == len(frames)
    dangerous = sum(lab.safety is SafetyState.DANGEROUS_OBSERVATION for lab in frames)
    calm = sum(lab.safety in (SafetyState.PASSING, SafetyState.OBSERVATION) for lab in frames)
    assert dangerous > 0 and calm > 0
    assert report["danger_recall"]["n"] == dangerous
    assert report["false_stop_rate"]["n"] == calm == report["caution_rate"]["n"]
    truths = sum(lab.separation_m is not None for lab in frames)
    assert 0 < report["distance_error_m"]["n"] <= truths
    assert sum(report["reasons"].values()) == len(frames)
    assert scored["recordings"][safety_recording.path.stem] == report


def test_on_exact_skeletons_every_lean_in_is_danger_and_distances_are_close(scored):
    report = scored["all"]
    assert report["danger_recall"]["rate"] == 1.0
    error = report["distance_error_m"]
    assert error["p50"] <= error["p95"] <= error["max"]
    assert error["p50"] < 0.05  # the capsules' radii against the twin's body, exact joints


def test_the_approaching_reading_of_the_floor_stops_fewer_observers(safety_recording, scored):
    # Standing observers: the conservative floor (1.6 m/s always) puts them inside S_p, the
    # approaching reading (measured speed unless approaching) does not.
    approaching = replay_separation(
        safety_recording.path, ProtectiveParams(v_h_floor="approaching")
    )
    assert approaching.calm_stops <= scored["all"]["false_stop_rate"]["successes"]
    assert approaching.danger_hits == scored["all"]["danger_recall"]["successes"]


def test_a_recording_without_robot_calibration_is_danger_with_no_distance(tmp_path):
    path = write_synthetic_recording(tmp_path / "s.mcap", seed=90003, duration_s=2.0, cameras=1)
    report = evaluate_separation([path])["all"]
    assert report["frames"] > 0
    assert report["distance_error_m"] == {"p50": None, "p95": None, "max": None, "n": 0}
    assert set(report["reasons"]) <= {"no_robot_calibration", "telemetry_stale", "no_fresh_view"}
    json.dumps(report, allow_nan=False)  # strict JSON: figures without n are null, not NaN


def test_hrc_eval_without_models_is_the_separation_section_alone(
    safety_recording, tmp_path, capsys
):
    from hrc.cli import main

    out = tmp_path / "eval"
    argv = ["eval", "--data", str(safety_recording.path), "--out", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"separation"}
    sep = summary["separation"]
    assert set(sep) == {"danger_recall", "false_stop_rate", "distance_error_m", "set"}
    assert sep["danger_recall"]["n"] > 0 and sep["distance_error_m"]["n"] > 0
    assert {"p50", "p95", "n"} == set(sep["distance_error_m"])
    table = (out / "results.md").read_text()
    assert "## Separation monitor on files" in table
    json.loads((out / "results.json").read_text())
