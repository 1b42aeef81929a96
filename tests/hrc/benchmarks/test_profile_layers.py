"""OpenVINO's exec types read as precisions; the int8 ceiling runs an int8 kernel."""

from __future__ import annotations

import pytest

from hrc.benchmarks.profile_layers import exec_precision, int8_matmul_ceiling


def test_exec_precision_reads_the_last_token_of_openvino_exec_types():
    assert exec_precision("brgconv_avx512_amx_I8") == "int8"
    assert exec_precision("jit_avx512_amx_bf16") == "bf16"
    assert exec_precision("ref_any_f32") == "fp32"
    assert exec_precision("jit_avx512_U8") == "int8"


def test_int8_ceiling_runs_an_int8_kernel():
    pytest.importorskip("openvino")
    ceiling = int8_matmul_ceiling(threads=1, size=128, calls=2)
    assert ceiling["int8"] and ceiling["exec_types"]
    assert ceiling["gops"] >= ceiling["gops_call"] > 0
