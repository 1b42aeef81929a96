"""Algorithm 1 as DESIGN.md section 5 reads it: worked examples and properties."""

from __future__ import annotations

import itertools
from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from edge.errors import EdgeError, SamplingError
from edge.sampler import (
    default_segments,
    history_needed,
    plan_segments,
    segment_counts,
    segment_shares,
    select_indices,
)


def _frame_numbers(available: int, n: int) -> list[int]:
    """DESIGN.md numbers frames 1..available; the sampler returns 0-based indices."""
    return [i + 1 for i in select_indices(available, n)]


def test_design_worked_example_sixty_frames_fifteen_inputs() -> None:
    assert default_segments(15) == 4
    assert segment_counts(15, 4) == [2, 2, 4, 7]
    assert _frame_numbers(60, 15) == [4, 12, 19, 27, 32, 36, 40, 44, 47, 49, 51, 53, 55, 57, 59]


def test_design_worked_example_thirty_frames_gives_two_segments_seven_and_eight() -> None:
    assert [s.count for s in plan_segments(30, 15)] == [7, 8]
    assert _frame_numbers(30, 15) == [*range(2, 15, 2), *range(16, 31, 2)]


def test_frames_older_than_n_times_t_are_never_selected() -> None:
    # 100 frames held, only the last 60 (4 segments of 15) are used, same pattern as above.
    assert [i - 40 + 1 for i in select_indices(100, 15)] == _frame_numbers(60, 15)
    assert history_needed(15) == 60


def test_warm_up_single_short_segment_spreads_over_what_is_there() -> None:
    # 5 frames, 15 wanted: one segment of 5, offsets floor((j + 0.5) * 5 / 15).
    assert select_indices(5, 15) == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]
    assert select_indices(1, 15) == [0] * 15


def test_only_the_oldest_segment_is_short_during_warm_up() -> None:
    plan = plan_segments(35, 15)
    assert [(s.start, s.length) for s in plan] == [(0, 5), (5, 15), (20, 15)]
    assert [s.count for s in plan] == [4, 4, 7]  # 15 * [1/4, 1/4, 1/2] = 3.75, 3.75, 7.5


def test_skeleton_stream_fifty_frames_uses_six_segments() -> None:
    assert default_segments(50) == 6
    assert history_needed(50) == 300
    # 50 * [1/32, 1/32, 1/16, 1/8, 1/4, 1/2] = 1.5625, 1.5625, 3.125, 6.25, 12.5, 25:
    # floors 1 1 3 6 12 25 (48), the two left go to the two largest remainders (.5625 each).
    assert segment_counts(50, 6) == [2, 2, 3, 6, 12, 25]
    idx = select_indices(300, 50)
    # Newest segment (frames 250..299), 25 frames at offsets floor((j + 0.5) * 2) = 2j + 1.
    assert idx[-25:] == list(range(251, 300, 2))
    # Oldest segment (0..49), 2 frames at floor(12.5) and floor(37.5).
    assert idx[:2] == [12, 37]
    assert len(set(idx)) == 50


def test_skeleton_stream_at_a_visual_tick_in_warm_up() -> None:
    # 60 frames at the fourth 15-frame tick: ceil(60 / 50) = 2 segments, 10 and 50 frames.
    plan = plan_segments(60, 50)
    assert [(s.start, s.length, s.count) for s in plan] == [(0, 10, 25), (10, 50, 25)]


def test_shares_follow_the_halving_rule() -> None:
    assert segment_shares(1) == [1]
    assert segment_shares(2) == [Fraction(1, 2)] * 2
    assert segment_shares(3) == [Fraction(1, 4), Fraction(1, 4), Fraction(1, 2)]
    assert segment_shares(4) == [Fraction(1, 8), Fraction(1, 8), Fraction(1, 4), Fraction(1, 2)]


def test_segments_argument_overrides_the_default() -> None:
    # T = 3 as P1's text example: shares 25 %, 25 %, 50 %.
    assert [s.count for s in plan_segments(45, 16, segments=3)] == [4, 4, 8]
    assert select_indices(45, 16, segments=1) == [29 + (2 * j + 1) * 16 // 32 for j in range(16)]


def test_n_of_one_still_has_one_segment() -> None:
    assert default_segments(1) == 1
    assert select_indices(10, 1) == [9]  # the middle of a 1-frame newest segment


@pytest.mark.parametrize(
    ("available", "n", "segments"),
    [(0, 15, None), (-3, 15, None), (10, 0, None), (10, 15, 0), (10, True, None), (1.5, 15, None)],
)
def test_impossible_requests_raise_a_value_error_that_is_an_edge_error(
    available: object, n: object, segments: object
) -> None:
    with pytest.raises(SamplingError) as info:
        select_indices(available, n, segments)  # type: ignore[arg-type]
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, EdgeError)


_cases = st.tuples(
    st.integers(min_value=1, max_value=2000),
    st.integers(min_value=1, max_value=120),
    st.one_of(st.none(), st.integers(min_value=1, max_value=10)),
)


@given(_cases)
def test_always_n_sorted_indices_in_range(case: tuple[int, int, int | None]) -> None:
    available, n, segments = case
    idx = select_indices(available, n, segments)
    assert len(idx) == n
    assert idx == sorted(idx)
    assert all(0 <= i < available for i in idx)
    t = default_segments(n) if segments is None else segments
    assert min(idx) >= available - history_needed(n, t)


@given(_cases)
def test_newest_segment_gets_the_largest_count(case: tuple[int, int, int | None]) -> None:
    available, n, segments = case
    plan = plan_segments(available, n, segments)
    assert sum(s.count for s in plan) == n
    if len(plan) >= 2:
        assert plan[-1].count == max(s.count for s in plan)
        assert plan[-1].count >= n // 2  # the newest share is one half


@given(_cases)
def test_segments_tile_the_recent_history_and_only_the_oldest_is_short(
    case: tuple[int, int, int | None],
) -> None:
    available, n, segments = case
    plan = plan_segments(available, n, segments)
    assert plan[-1].start + plan[-1].length == available
    for older, newer in itertools.pairwise(plan):
        assert older.start + older.length == newer.start
        assert newer.length == n
    assert 1 <= plan[0].length <= n


@given(_cases)
def test_an_index_repeats_only_where_a_segment_is_shorter_than_its_count(
    case: tuple[int, int, int | None],
) -> None:
    available, n, segments = case
    idx = select_indices(available, n, segments)
    for seg in plan_segments(available, n, segments):
        inside = [i for i in idx if seg.start <= i < seg.start + seg.length]
        assert len(inside) == seg.count
        if seg.count <= seg.length:
            assert len(set(inside)) == len(inside)
