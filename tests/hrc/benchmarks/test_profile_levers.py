"""The levers are timed in rotated rounds and paired with a reference round by round."""

from __future__ import annotations

import pytest

from hrc.benchmarks.profile_levers import interleave, pair


def test_levers_are_timed_in_rotated_rounds_and_report_median_clips_per_s():
    order: list[str] = []
    units = {
        key: ((lambda key=key: order.append(key)), clips, {"info": key})
        for key, clips in (("a", 1), ("b", 2), ("c", 4))
    }
    levers = [{"lever": "a"}, {"lever": "b"}, {"lever": "c"}, {"lever": "x", "error": "no"}]
    interleave(levers, units, rounds=3)
    assert order[:3] == ["a", "b", "c"]  # the warm-up
    assert order[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]
    for entry in levers[:3]:
        assert len(entry["clips_per_s_rounds"]) == 3 and entry["info"] == entry["lever"]
        assert entry["clips_per_s"] == pytest.approx(
            entry["clips_per_unit"] / (entry["ms_per_unit"] / 1e3)
        )
    assert levers[2]["clips_per_unit"] == 4
    assert "clips_per_s" not in levers[3]


def test_levers_are_paired_with_the_reference_round_by_round():
    levers = [
        {"lever": "ov-int8", "clips_per_s_rounds": [2.0, 4.0, 8.0]},
        {"lever": "b", "clips_per_s_rounds": [3.0, 2.0, 12.0]},
        {"lever": "c", "error": "no"},
    ]
    pair(levers, "ov-int8")
    assert levers[1]["paired_vs_ov-int8"] == pytest.approx(1.5)
    assert levers[1]["faster_than_ov-int8_rounds"] == "2/3"
    assert levers[0]["paired_vs_ov-int8"] == 1.0
    assert "paired_vs_ov-int8" not in levers[2]
