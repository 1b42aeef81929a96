"""``hrc calibrate``: reads an NTU recording and prints the fitting report."""

from __future__ import annotations

import pytest

from edge.sources.recordings import recordings_dir
from hrc.cli import main

SKELETON = recordings_dir() / "ntu" / "S001C001P001R001A001.skeleton"


def test_calibrate_prints_the_held_out_errors_of_the_ntu_clip(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["calibrate", "ntu", str(SKELETON), "--fit-fraction", "0.5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{SKELETON.name}: fit on 52 frames, errors on the other 51")
    assert out.count("median") == 6


def test_calibrate_on_a_missing_file_exits_1_in_one_line(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["calibrate", "ntu", str(tmp_path / "none.skeleton")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("hrc calibrate: SourceError")
