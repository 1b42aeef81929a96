"""``hrc twin`` as real processes: recording, inspecting, datasets, one-line errors."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys


def _hrc(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hrc", "twin", *args], capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def _one_line_error(done: subprocess.CompletedProcess, *words: str) -> None:
    assert done.returncode == 1, done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("hrc ")]
    assert len(lines) == 1, done.stderr
    assert all(w in lines[0] for w in words), lines[0]


def test_bad_record_arguments_are_one_clear_line(tmp_path):
    out = str(tmp_path / "a.mcap")
    _one_line_error(_hrc("record", "--seed", "1", "--scenario", "ballet", "--out", out),
                    "scenario", "ballet", "production")  # fmt: skip
    _one_line_error(_hrc("record", "--seed", "1", "--cameras", "-1", "--out", out),
                    "cameras", "-1")  # fmt: skip
    _one_line_error(_hrc("record", "--seed", "1", "--out", str(tmp_path / "no" / "a.mcap")),
                    "cannot write")  # fmt: skip
    _one_line_error(_hrc("info", str(tmp_path / "missing.mcap")), "missing.mcap")


def test_record_then_info_shows_channels_labels_subject_and_cameras(tmp_path):
    out = tmp_path / "a.mcap"
    done = _hrc("record", "--seed", "1", "--duration", "1", "--cameras", "2", "--scenario",
                "mixed", "--out", str(out), "--width", "64", "--height", "36")  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "subject S00001" in done.stdout and "60 frames" in done.stdout
    info = _hrc("info", str(out))
    assert info.returncode == 0, info.stderr
    text = info.stdout
    expected = ("hrc/cell-1/camera/cam0/frame: 30", "hrc/cell-1/camera/cam1/frame: 30",
                "hrc/cell-1/robot/panda/joints: 20", "hrc/cell-1/labels: 80",
                "subjects: S00001", "cameras: cam0, cam1", "contact: no_contact=20")  # fmt: skip
    for line in expected:
        assert line in text, text


def test_a_training_dataset_refuses_held_out_seeds_in_one_line(tmp_path):
    done = _hrc("dataset", "--out", str(tmp_path), "--subjects", "89999-90000", "--views", "0")
    _one_line_error(done, "90000", "reserved", "--held-out")
    done = _hrc("dataset", "--out", str(tmp_path), "--subjects", "5", "--views", "0",
                "--held-out")  # fmt: skip
    _one_line_error(done, "held-out", "90000")


def test_dataset_shards_build_one_indexed_set_and_resume(tmp_path):
    base = ("dataset", "--out", str(tmp_path), "--subjects", "0-1", "--views", "0-2",
            "--scale", "0.02", "--width", "64", "--height", "36")  # fmt: skip
    first = _hrc(*base, "--shard", "0/2")
    assert first.returncode == 0, first.stderr
    assert "other shards pending" in first.stdout
    second = _hrc(*base, "--shard", "1/2")
    assert second.returncode == 0 and "8/8 recordings" in second.stdout, second.stderr
    again = _hrc(*base, "--shard", "0/2")
    assert again.stdout.count("done already") == 4, again.stdout
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["complete"] and len(index["recordings"]) == 8
    for entry in index["recordings"]:
        data = (tmp_path / entry["file"]).read_bytes()
        assert entry["sha256"] == hashlib.sha256(data).hexdigest()
        assert entry["seed"] < 90000 and entry["subject"] == f"S{entry['seed']:05d}"
    scenarios = {(e["seed"], e["scenario"]) for e in index["recordings"]}
    assert len(scenarios) == 8  # every subject in every scenario once
    contact = [e for e in index["recordings"] if e["scenario"] == "contact"]
    assert all(e["cameras"] == [] and e["frames"] == 0 for e in contact)  # no images


def test_a_dataset_of_some_scenarios_keeps_their_views_and_shards_by_subject(tmp_path):
    from edge.twin.dataset import plan

    base = ("dataset", "--out", str(tmp_path), "--subjects", "0-2", "--views", "0-5",
            "--scale", "0.02", "--width", "64", "--height", "36",
            "--scenarios", "safety")  # fmt: skip
    first = _hrc(*base, "--shard", "0/2")
    assert first.returncode == 0 and "2/3 recordings" in first.stdout, first.stderr
    second = _hrc(*base, "--shard", "1/2")
    assert second.returncode == 0 and "3/3 recordings" in second.stdout, second.stderr
    index = json.loads((tmp_path / "index.json").read_text())
    assert [p["scenario"] for p in index["plan"]] == ["safety"]
    whole = {(e.config.seed, e.config.view_id) for e in plan([0, 1, 2], list(range(6)))
             if e.config.scenario == "safety"}  # fmt: skip
    assert {(e["seed"], e["view"]) for e in index["recordings"]} == whole
    assert {e["scenario"] for e in index["recordings"]} == {"safety"}
    done = _hrc("dataset", "--out", str(tmp_path), "--subjects", "0", "--views", "0",
                "--scenarios", "safety,juggling")  # fmt: skip
    _one_line_error(done, "scenarios", "juggling")


def test_every_scenario_of_a_dataset_sees_every_view():
    from edge.twin.dataset import plan

    entries = plan(list(range(8)), list(range(8)))
    for scenario in ("production", "daily", "safety"):
        views = {e.config.view_id for e in entries if e.config.scenario == scenario}
        assert views == set(range(8)), (scenario, views)
