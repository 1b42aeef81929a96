"""The CPU the edge reads from /proc/cpuinfo, and the precision it picks for it."""

from __future__ import annotations

from edge.inference.cpu import choose_precision, cpu_info, parse_cpuinfo

SAPPHIRE = """processor\t: 0
model name\t: Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz
flags\t\t: fpu sse2 avx2 fma avx512f avx512_vnni avx512_bf16 amx_bf16 amx_tile amx_int8
processor\t: 1
model name\t: another model the first processor's wins over
"""
EPYC = "model name\t: AMD EPYC\nflags\t\t: fpu sse2 avx2 fma\n"
ALDER = "model name\t: 12th Gen Intel(R) Core(TM) i7-1260P\nflags\t\t: avx2 fma avx_vnni\n"


def test_the_model_and_vector_extensions_come_from_the_first_processor() -> None:
    cpu = parse_cpuinfo(SAPPHIRE)
    assert cpu.model == "Intel(R) Xeon(R) Platinum 8481C CPU @ 2.70GHz"
    assert cpu.vector_extensions == ["AVX2", "AVX-512", "VNNI", "AMX"]
    assert cpu.isa == ["avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile",
                       "amx_bf16", "amx_int8"]  # fmt: skip
    assert parse_cpuinfo(EPYC).vector_extensions == ["AVX2"]
    assert parse_cpuinfo(ALDER).vector_extensions == ["AVX2", "VNNI"]  # AVX-VNNI, no AVX-512


def test_an_unreadable_cpuinfo_gives_a_name_and_no_flags(tmp_path) -> None:
    cpu = cpu_info(tmp_path / "missing")
    assert cpu.model and cpu.flags == frozenset()


def test_auto_picks_int8_only_where_vnni_or_amx_multiply_it() -> None:
    for text in (SAPPHIRE, ALDER):
        choice = choose_precision("auto", parse_cpuinfo(text), int8_available=True)
        assert choice.precision == "int8", text
    choice = choose_precision("auto", parse_cpuinfo(EPYC), int8_available=True)
    assert choice.precision == "fp32"
    assert "no VNNI or AMX" in choice.reason


def test_auto_stays_fp32_without_int8_files_and_the_operator_always_wins() -> None:
    amx, avx2 = parse_cpuinfo(SAPPHIRE), parse_cpuinfo(EPYC)
    missing = choose_precision("auto", amx, int8_available=False)
    assert missing.precision == "fp32" and "no int8 files" in missing.reason
    forced = choose_precision("int8", avx2, int8_available=True)
    assert forced.precision == "int8" and "operator" in forced.reason
    assert choose_precision("fp32", amx, int8_available=True).precision == "fp32"
