"""Which inference precision a run uses, decided without importing torch.

An evaluation names the resolved precision in every result's identity before any episode runs; importing torch
for that (about 2-4 s) held up the start of every learned evaluation while no worker had begun. On Linux the
kernel's CPU flags say what torch's own probe finds (``precision.cpu_has_native_bf16``: AMX tiles or AVX-512
BF16, which the kernel lists only when it enabled them); elsewhere the probe is torch's.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Callable

PRECISIONS: tuple[str, ...] = ("auto", "fp32", "bf16")
NATIVE_BF16_FLAGS = frozenset({"amx_tile", "avx512_bf16"})  # /proc/cpuinfo names of the hardware bfloat16
CPUINFO = Path("/proc/cpuinfo")


def kernel_cpu_flags(cpuinfo: Path = CPUINFO) -> frozenset[str] | None:
    """The CPU feature flags the Linux kernel reports, or None where it reports none (no /proc/cpuinfo)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return None
    flags = frozenset(flag for line in text.splitlines() if line.startswith("flags")
                      for flag in line.partition(":")[2].split())
    return flags or None


@cache  # the CPU does not change under a process; an evaluation asks once per learned job
def cpu_has_native_bf16_without_torch() -> bool:
    """`precision.cpu_has_native_bf16` from the kernel's flags where it has them, else from torch's probe."""
    flags = kernel_cpu_flags()
    if flags is not None:
        return bool(flags & NATIVE_BF16_FLAGS)
    from perception.affordancenet.precision import cpu_has_native_bf16

    return cpu_has_native_bf16()


def choose_precision(precision: str, device_type: str, native_bf16: Callable[[], bool]) -> str:
    """``"auto"`` -> ``"bf16"`` on a CPU where `native_bf16()` says it has bfloat16 in hardware, else ``"fp32"``;
    the others are returned as given.

    Raises ``ValueError`` for an unknown name, and for ``"bf16"`` on a device other than the CPU (the autocast
    policy here is the CPU's).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"unknown inference precision {precision!r}; choose one of {list(PRECISIONS)}")
    if precision == "auto":
        return "bf16" if device_type == "cpu" and native_bf16() else "fp32"
    if precision == "bf16" and device_type != "cpu":
        raise ValueError(f"precision 'bf16' is implemented for the CPU only, not {device_type}; use 'fp32' there")
    return precision
