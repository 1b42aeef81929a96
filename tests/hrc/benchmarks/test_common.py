"""What every benchmark shares: the nearest-rank percentile, the machine line."""

from __future__ import annotations

import math

import pytest

from hrc.benchmarks.common import (
    ISA_FLAGS,
    cloud_env,
    machine,
    machine_line,
    percentile,
    summary_ms,
)

ONE_TO_TEN = [float(v) for v in range(1, 11)]


@pytest.mark.parametrize(
    ("q", "expected"),
    # rank max(1, ceil(q * 10)) of 1..10, by hand
    [(0.5, 5.0), (0.9, 9.0), (0.99, 10.0), (1.0, 10.0), (0.1, 1.0), (0.11, 2.0), (0.7, 7.0)],
)
def test_a_percentile_is_the_value_of_rank_ceil_q_n_of_the_sorted_values(q, expected) -> None:
    assert percentile(ONE_TO_TEN, q) == expected


def test_a_percentile_is_a_measured_value_whatever_the_order() -> None:
    values = [30.0, 10.0, 40.0, 20.0]  # sorted 10 20 30 40: p50 rank 2, p75 rank 3, p99 rank 4
    assert percentile(values, 0.5) == 20.0
    assert percentile(values, 0.75) == 30.0
    assert percentile(values, 0.99) == 40.0
    assert percentile([7.0], 0.5) == percentile([7.0], 0.99) == 7.0


def test_p0_is_the_minimum_and_no_values_give_nan() -> None:
    assert percentile(ONE_TO_TEN, 0.0) == 1.0
    assert math.isnan(percentile([], 0.5))


def test_a_quantile_outside_zero_to_one_is_refused() -> None:
    with pytest.raises(ValueError, match="between 0 and 1, got 99"):
        percentile(ONE_TO_TEN, 99)


def test_the_summary_gives_p50_p99_and_max_in_milliseconds() -> None:
    hundred = [v / 1000 for v in range(1, 101)]  # 1..100 ms
    assert summary_ms(hundred) == {"p50": 50.0, "p99": 99.0, "max": 100.0, "n": 100}
    assert summary_ms([0.1, 0.2]) == {"p50": 100.0, "p99": 200.0, "max": 200.0, "n": 2}
    empty = summary_ms([])
    assert empty["n"] == 0 and math.isnan(empty["p50"]) and math.isnan(empty["max"])


def test_machine_names_the_cpu_its_cores_isa_flags_and_the_load() -> None:
    info = machine()
    assert set(info) == {"cpu", "cores", "isa", "vector", "load", "python"}
    assert isinstance(info["cpu"], str) and info["cpu"]
    assert isinstance(info["cores"], int) and info["cores"] >= 1
    assert set(info["isa"]) <= set(ISA_FLAGS)
    assert set(info["vector"]) <= {"AVX2", "AVX-512", "VNNI", "AMX"}
    assert len(info["load"]) == 3 and all(isinstance(v, float) for v in info["load"])


def test_the_machine_line_carries_every_field() -> None:
    info = {"cpu": "Some CPU", "cores": 2, "isa": ["avx2", "amx_int8"], "vector": ["AVX2", "AMX"],
            "load": [1.5, 0.25, 0.0], "python": "3.11.7"}  # fmt: skip
    line = machine_line(info)
    assert line == (
        "machine: Some CPU, 2 cores, AVX2, AMX (avx2 amx_int8); load 1.50 0.25 0.00; python 3.11.7"
    )


def test_the_cloud_env_drops_the_callers_hrc_settings(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("HRC_DATABASE_URL", "postgresql://elsewhere")
    env = cloud_env(tmp_path, "tok", PYTHONUNBUFFERED="1")
    assert env["HRC_DATABASE_URL"] == f"sqlite:///{tmp_path / 'bench.db'}"
    assert '"token": "tok"' in (tmp_path / "tokens.json").read_text()
    assert env["PYTHONUNBUFFERED"] == "1"


def test_the_cloud_env_without_a_token_writes_none_and_takes_the_callers(tmp_path) -> None:
    mine = tmp_path / "mine.json"
    env = cloud_env(tmp_path, None, HRC_CLOUD_TOKENS_FILE=str(mine),
                    HRC_DATABASE_URL="postgresql://db/bench")  # fmt: skip
    assert not (tmp_path / "tokens.json").exists()
    assert env["HRC_CLOUD_TOKENS_FILE"] == str(mine)
    assert env["HRC_DATABASE_URL"] == "postgresql://db/bench"


def test_every_report_names_the_vector_extensions_proc_cpuinfo_lists(monkeypatch) -> None:
    from edge.inference.cpu import parse_cpuinfo
    from hrc.benchmarks import common

    text = "model name\t: Some Xeon\nflags\t\t: avx2 fma avx512f avx512_vnni amx_int8 amx_tile\n"
    monkeypatch.setattr(common, "cpu_info", lambda: parse_cpuinfo(text))
    info = common.machine()
    assert info["cpu"] == "Some Xeon"
    assert info["vector"] == ["AVX2", "AVX-512", "VNNI", "AMX"]
    assert "Some Xeon" in machine_line(info) and "AVX2, AVX-512, VNNI, AMX" in machine_line(info)
