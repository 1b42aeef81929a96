"""The incident directory: its size cap and retention (oldest first, counted), and
``hrc incidents list|show|export`` on files the recorder wrote."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from edge.incidents.store import enforce, list_incidents, resolve
from hrc.cli import main
from tests.edge.incidents.helpers import T0, Clock, recorder, run


def fake_files(directory, sizes_by_age):
    """Files of the given sizes, the first the oldest (one hour apart)."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, size in enumerate(sizes_by_age):
        path = directory / f"2026122{i}T000000.000Z_cell-1_guard.mcap"
        path.write_bytes(b"\0" * size)
        mtime = T0 + i * 3600
        os.utime(path, (mtime, mtime))
        paths.append(path)
    return paths


def test_the_cap_removes_the_oldest_files_first(tmp_path):
    paths = fake_files(tmp_path, [400, 300, 200, 100])
    removed = enforce(tmp_path, max_bytes=350, retention_s=1e9, now=T0 + 4 * 3600)
    assert [r.path for r in removed] == paths[:2] and {r.why for r in removed} == {"size"}
    assert sorted(tmp_path.iterdir()) == paths[2:]


def test_the_retention_removes_files_older_than_it(tmp_path):
    paths = fake_files(tmp_path, [10, 10, 10])
    removed = enforce(tmp_path, max_bytes=10**9, retention_s=1.5 * 3600, now=T0 + 3 * 3600)
    assert [(r.path, r.why) for r in removed] == [(paths[0], "age"), (paths[1], "age")]
    assert list(tmp_path.iterdir()) == [paths[2]]


def test_a_part_file_of_a_dead_writer_is_removed_but_not_one_being_written(tmp_path):
    stale, fresh = tmp_path / "a.mcap.part", tmp_path / "b.mcap.part"
    for path in (stale, fresh):
        path.write_bytes(b"x")
    os.utime(stale, (T0, T0))
    os.utime(fresh, (T0 + 3590, T0 + 3590))
    removed = enforce(tmp_path, max_bytes=10**9, retention_s=1e9, now=T0 + 3600)
    assert [(r.path, r.why) for r in removed] == [(stale, "part")]
    assert fresh.exists()


def incidents(tmp_path, n: int = 2, **config):
    """``n`` incidents written by the recorder (a danger each, 4 s apart)."""
    clock = Clock()
    rec = recorder(tmp_path, clock, before_s=1.0, after_s=0.5, **config)
    for _ in range(n):
        run(rec, clock, 2.0)
        run(rec, clock, 0.3, "danger")
        run(rec, clock, 1.5)
    return rec


def test_the_recorder_keeps_its_directory_under_the_cap_and_counts_what_it_removed(tmp_path):
    rec = incidents(tmp_path, 1)
    (one,) = list_incidents(rec.config.directory)[0]
    capped = incidents(tmp_path / "capped", 4, max_bytes=int(one.size * 2.5))
    infos, _ = list_incidents(capped.config.directory)
    assert len(infos) == 2 and capped.stats.written == 4 and capped.stats.removed == 2
    assert [i.trigger_at for i in infos] == sorted(i.trigger_at for i in infos)
    assert infos[0].trigger_at > T0 + 2 * 3.8  # the two newest are kept
    assert (
        capped.metrics.registry.get_sample_value(
            "hrc_edge_incidents_removed_total", {"why": "size"}
        )
        == 2
    )


def test_a_listing_of_the_newest_reads_only_those(tmp_path):
    rec = incidents(tmp_path, 3)
    every, _ = list_incidents(rec.config.directory)
    newest, _ = list_incidents(rec.config.directory, newest=2)
    assert len(every) == 3 and newest == every[1:]


def test_resolve_by_prefix_and_says_what_is_there(tmp_path):
    paths = fake_files(tmp_path, [1, 1])
    assert resolve(tmp_path, paths[1].name[:9]) == paths[1]
    with pytest.raises(FileNotFoundError, match="2 incidents"):
        resolve(tmp_path, "2026122")
    with pytest.raises(FileNotFoundError, match="hrc incidents list"):
        resolve(tmp_path, "1999")


# --- the CLI ---------------------------------------------------------------------------------
def test_list_shows_time_cell_trigger_duration_and_file(tmp_path, capsys):
    rec = incidents(tmp_path)
    directory = str(rec.config.directory)
    assert main(["incidents", "list", "--dir", directory]) == 0
    lines = capsys.readouterr().out.splitlines()
    infos, _ = list_incidents(rec.config.directory)
    assert len(lines) == 1 + len(infos) == 3
    for line, info in zip(lines[1:], infos, strict=True):
        assert line.startswith(info.to_json()["trigger_at"][:23])
        assert "cell-1" in line and "guard: separation" in line and line.endswith(info.path.name)
        assert f"{info.duration_s:.1f}s" in line
    assert main(["incidents", "list", "--dir", directory, "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [i["file"] for i in listed["incidents"]] == [i.path.name for i in infos]


def test_show_summarises_the_trigger_and_the_messages_around_it(tmp_path, capsys):
    rec = incidents(tmp_path, 1)
    (info,) = list_incidents(rec.config.directory)[0]
    name = info.path.name[:12]
    assert main(["incidents", "show", name, "--dir", str(rec.config.directory), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["trigger"] == "guard" and shown["cell"] == "cell-1"
    assert shown["schemas"]["hrc/cell-1/guard"] == "hrc.Guard"
    at_trigger = [m for m in shown["around"] if m["t"] == 0.0]
    assert at_trigger and at_trigger[0]["what"].startswith("guard danger speed 0.0")
    assert any(m["t"] < 0 and "guard safe" in m["what"] for m in shown["around"])
    assert main(["incidents", "show", name, "--dir", str(rec.config.directory)]) == 0
    text = capsys.readouterr().out
    assert "trigger guard: separation" in text and "+0.000 s  guard danger" in text


def test_export_copies_the_file_out(tmp_path, capsys):
    rec = incidents(tmp_path, 1)
    (info,) = list_incidents(rec.config.directory)[0]
    out = tmp_path / "out"
    out.mkdir()
    assert main(["incidents", "export", info.path.name, "--dir", str(rec.config.directory),
                 "--to", str(out)]) == 0  # fmt: skip
    copy = out / info.path.name
    assert capsys.readouterr().out.strip() == str(copy)
    assert copy.read_bytes() == info.path.read_bytes()


def test_an_unknown_incident_is_a_clear_error(tmp_path, capsys):
    assert main(["incidents", "show", "nothing", "--dir", str(tmp_path)]) == 1
    assert "no incident 'nothing'" in capsys.readouterr().err


def test_the_directory_defaults_to_the_edges(tmp_path):
    """As a process: HRC_SPOOL's sibling ``incidents``, as the edge's settings choose it."""
    rec = incidents(tmp_path, 1)
    assert rec.config.directory == tmp_path / "incidents"
    done = subprocess.run(
        [sys.executable, "-m", "hrc", "incidents", "list", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "HRC_SPOOL": str(tmp_path / "spool")},
    )
    assert done.returncode == 0, done.stderr
    assert len(json.loads(done.stdout)["incidents"]) == 1
