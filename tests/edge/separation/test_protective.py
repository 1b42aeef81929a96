"""S_p, the speed scale and the level; the worked example of docs/separation.md."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from edge.separation.protective import (
    ProtectiveParams,
    level_of,
    protective_distance,
    protective_distances,
    speed_scale,
)
from shared.vocab import SafetyLevel

DOC = Path(__file__).resolve().parents[3] / "docs" / "separation.md"


def _worked_example() -> dict[str, str]:
    text = DOC.read_text()
    block = text.split("<!-- worked-example -->")[1].split("<!-- /worked-example -->")[0]
    return dict(re.findall(r"^\| `(\w+)` \| ([\w.]+) \|$", block, flags=re.M))


def test_the_documented_worked_example() -> None:
    ex = _worked_example()
    assert len(ex) == 13
    params = ProtectiveParams(
        t_r=float(ex["t_r"]), t_s=float(ex["t_s"]), s_s=float(ex["s_s"]), c=float(ex["c"]),
        z_d=float(ex["z_d"]), z_r=float(ex["z_r"]), margin=float(ex["margin"]),
    )  # fmt: skip
    s_p = protective_distance(params, float(ex["v_h_measured"]), float(ex["v_r"]))
    assert s_p == pytest.approx(float(ex["S_p"]), abs=5e-4)
    scale = speed_scale(float(ex["separation"]), s_p, params.margin)
    assert scale == pytest.approx(float(ex["speed_scale"]), abs=5e-4)
    assert level_of(scale) == SafetyLevel(ex["level"])
    # The documented values are the defaults.
    defaults = ProtectiveParams()
    for name in ("t_r", "t_s", "s_s", "c", "z_d", "z_r", "margin"):
        assert getattr(defaults, name) == pytest.approx(float(ex[name])), name


def test_the_human_speed_floor() -> None:
    always = ProtectiveParams(v_h_floor="always")
    assert always.human_speed(None) == 1.6
    assert always.human_speed(0.5) == 1.6
    assert always.human_speed(-1.0) == 1.6  # conservative: also when moving away
    assert always.human_speed(2.5) == 2.5
    approaching = ProtectiveParams()  # the default: DESIGN.md's "never below 1.6 when approaching"
    assert approaching.v_h_floor == "approaching"
    assert approaching.human_speed(None) == 1.6  # unknown is approaching
    assert approaching.human_speed(0.3) == 1.6
    assert approaching.human_speed(0.1) == 0.1  # within the deadband: measured
    assert approaching.human_speed(-0.5) == 0.0
    assert approaching.human_speed(2.0) == 2.0
    # Whether the person approaches may be judged by another speed (the monitor: the torso's).
    assert approaching.human_speed(0.5, approach=0.0) == 0.5
    assert approaching.human_speed(0.0, approach=0.5) == 1.6
    assert approaching.human_speed(0.0, approach=float("nan")) == 1.6  # unknown: approaching


def test_the_robot_moving_away_does_not_shrink_s_p() -> None:
    p = ProtectiveParams()
    assert protective_distance(p, 0.0, -1.0) == protective_distance(p, 0.0, 0.0)
    with pytest.raises(ValueError, match="robot"):
        protective_distance(p, 0.0, None)


def test_the_array_form_is_the_scalar_form() -> None:
    rng = np.random.default_rng(0)
    v_h = rng.uniform(-2, 3, 50)
    v_h[::7] = np.nan
    v_r = rng.uniform(-1, 2, 50)
    z_d = rng.choice([0.05, 0.15], 50)
    for mode in ("always", "approaching"):
        p = ProtectiveParams(v_h_floor=mode)
        got = protective_distances(p, v_h, v_r, z_d)
        want = [
            protective_distance(p, None if np.isnan(h) else h, r, z)
            for h, r, z in zip(v_h, v_r, z_d, strict=True)
        ]
        np.testing.assert_allclose(got, want)
        approach = rng.uniform(-1, 1, 50)
        approach[::5] = np.nan
        got = protective_distances(p, v_h, v_r, z_d, approach=approach)
        want = [
            protective_distance(p, None if np.isnan(h) else h, r, z, approach=a)
            for h, r, z, a in zip(v_h, v_r, z_d, approach, strict=True)
        ]
        np.testing.assert_allclose(got, want)


def test_speed_scale_and_level() -> None:
    assert speed_scale(0.9, 1.0, 0.3) == 0.0
    assert speed_scale(1.0, 1.0, 0.3) == 0.0
    assert speed_scale(1.15, 1.0, 0.3) == pytest.approx(0.5)
    assert speed_scale(1.3, 1.0, 0.3) == 1.0
    assert speed_scale(5.0, 1.0, 0.3) == 1.0
    assert speed_scale(1.01, 1.0, 0.0) == 1.0  # no band: a step
    assert level_of(1.0) == SafetyLevel.SAFE
    assert level_of(0.5) == SafetyLevel.CAUTION
    assert level_of(0.0) == SafetyLevel.DANGER


@pytest.mark.parametrize(
    "bad",
    [
        {"t_r": -0.1},
        {"margin": float("nan")},
        {"v_h_floor": "never"},
        {"z_d_inferred": 0.0},
        {"approach_deadband": -1.0},
    ],
)
def test_bad_parameters_are_refused(bad) -> None:
    with pytest.raises(ValueError):
        ProtectiveParams(**bad)
