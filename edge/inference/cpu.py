"""The CPU the edge runs on, and the precision that pays on it.

``cpu_info()`` reads ``/proc/cpuinfo`` (model name and flags); ``vector_extensions`` names
the instruction sets that decide which kernels the runtimes pick: AVX2, AVX-512
(``avx512f``), VNNI (``avx512_vnni`` or ``avx_vnni``) and AMX (``amx_int8`` /
``amx_bf16``). The benchmarks print the same (``hrc.benchmarks.common.machine``).

``choose_precision`` is the edge's rule (docs/edge.md, "Precision per CPU"): int8 only where
the CPU multiplies int8 in hardware, fp32 elsewhere, unless the operator forces one.

- AMX (``amx_int8``): int8 pays. Tile int8 matmuls: OpenVINO int8 ran a full fusion clip in
  56.5 ms against 140 bf16 and 663 onnxruntime fp32 (DESIGN.md section 10, Sapphire Rapids).
- VNNI (``avx512_vnni`` / ``avx_vnni``): int8 pays. One instruction per int8 dot product
  (``vpdpbusd``), the kernels both runtimes use for int8.
- AVX2 only: int8 does not pay. No int8 dot-product instruction: OpenVINO's int8 matmul ran a
  reference kernel (``jit_gemm_I8``, 31 GOP/s) on an AVX2-only EPYC, slower than its fp32.
"""

from __future__ import annotations

import platform
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ISA_FLAGS",
    "CpuInfo",
    "PrecisionChoice",
    "choose_precision",
    "cpu_info",
    "int8_pays",
    "parse_cpuinfo",
]

#: The ``/proc/cpuinfo`` flags that decide the kernels the runtimes pick.
ISA_FLAGS = (
    "avx2",
    "fma",
    "avx512f",
    "avx512_vnni",
    "avx_vnni",
    "avx512_bf16",
    "amx_tile",
    "amx_bf16",
    "amx_int8",
)


@dataclass(frozen=True)
class CpuInfo:
    model: str
    flags: frozenset[str]

    @property
    def isa(self) -> list[str]:
        """The ``ISA_FLAGS`` this CPU has, in that order."""
        return [f for f in ISA_FLAGS if f in self.flags]

    @property
    def vector_extensions(self) -> list[str]:
        """Human names of what it has: of AVX2, AVX-512, VNNI, AMX."""
        f = self.flags
        out = []
        if "avx2" in f:
            out.append("AVX2")
        if "avx512f" in f:
            out.append("AVX-512")
        if f & {"avx512_vnni", "avx_vnni"}:
            out.append("VNNI")
        if f & {"amx_int8", "amx_bf16"}:
            out.append("AMX")
        return out


def parse_cpuinfo(text: str) -> CpuInfo:
    """The first processor's model name and flags of a ``/proc/cpuinfo`` text."""
    model, flags = "", frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and not model:
            model = value.strip()
        elif key == "flags" and not flags:
            flags = frozenset(value.split())
    return CpuInfo(model or platform.processor() or platform.machine() or "unknown", flags)


def cpu_info(path: Path = Path("/proc/cpuinfo")) -> CpuInfo:
    """This machine's CPU (no flags where ``path`` cannot be read: not Linux)."""
    try:
        text = path.read_text()
    except OSError:
        text = ""
    return parse_cpuinfo(text)


@dataclass(frozen=True)
class PrecisionChoice:
    precision: str  # "fp32" | "int8"
    reason: str


def int8_pays(cpu: CpuInfo) -> tuple[bool, str]:
    """The table of the module doc: (whether int8 runs faster than fp32 here, why)."""
    if "amx_int8" in cpu.flags:
        return True, "AMX int8 tiles: int8 runs several times faster than fp32"
    if cpu.flags & {"avx512_vnni", "avx_vnni"}:
        return True, "VNNI int8 dot products: int8 runs faster than fp32"
    return False, (
        "no VNNI or AMX: int8 matmuls fall back to slow kernels (a reference kernel at "
        "31 GOP/s on an AVX2-only EPYC), so fp32 is faster"
    )


def choose_precision(requested: str, cpu: CpuInfo, *, int8_available: bool) -> PrecisionChoice:
    """``requested`` (``fp32`` / ``int8``: the operator's, kept) or ``auto``: int8 where
    ``int8_pays`` and the repository has int8 files, else fp32."""
    if requested != "auto":
        return PrecisionChoice(requested, "set by the operator (--precision)")
    pays, why = int8_pays(cpu)
    if pays and not int8_available:
        return PrecisionChoice("fp32", f"{why}, but the models have no int8 files")
    return PrecisionChoice("int8" if pays else "fp32", why)
