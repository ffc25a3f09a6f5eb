"""Inference precision: bf16 only where the hardware runs it natively, fp32 everywhere else.

bf16 autocast is a speed-up only on CPUs with native bf16 arithmetic (Intel AMX or AVX512_BF16,
listed as ``amx_bf16`` / ``avx512_bf16`` in ``/proc/cpuinfo``) and on CUDA GPUs that support it.
Elsewhere PyTorch emulates bf16 and autocast is *slower* than fp32 (measured 1.4x on an AVX-512
Xeon without AMX), so ``auto`` picks float32 there. The node, ``bag_replay``, ``radarsfd
evaluate``, the demo and the benchmarks all default to :data:`DEFAULT_PRECISION` and resolve it
with :func:`resolve_precision`, so they run the same precision on the same machine.

``RADARSFD_PRECISION`` (:data:`PRECISION_ENV`) overrides what ``auto`` picks on this machine:
``float32`` or ``bfloat16`` (unset, empty or ``auto``: the hardware decides as above). Why: a whole
run -- a test session, a replay, a node and its children, which inherit the environment -- can then
check or use the other precision on the same CPU (e.g. ``RADARSFD_PRECISION=float32 make test`` on
a bf16 machine). It changes only ``auto``: an explicit ``float32`` / ``bfloat16`` argument wins, and
a ``flags`` argument (deciding for another machine) ignores it. Any other value is a
:class:`~radarsfd_core.errors.ConfigError` naming the variable, raised where ``auto`` is resolved.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable

from radarsfd_core.errors import ConfigError

__all__ = [
    "DEFAULT_PRECISION",
    "NATIVE_BF16_FLAGS",
    "PRECISIONS",
    "PRECISION_ENV",
    "auto_precision",
    "cpu_flags",
    "cpu_model_name",
    "forced_precision",
    "has_native_bf16",
    "resolve_precision",
]

#: accepted precision names; ``auto`` resolves per machine
PRECISIONS = ("auto", "float32", "bfloat16")
#: the default of every entry point
DEFAULT_PRECISION = "auto"
#: /proc/cpuinfo flags that mean bf16 runs in hardware (AMX tiles or AVX-512 BF16 dot products)
NATIVE_BF16_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})
#: environment variable that forces what ``auto`` resolves to (module docstring)
PRECISION_ENV = "RADARSFD_PRECISION"
_CPUINFO = Path("/proc/cpuinfo")


def forced_precision() -> str | None:
    """``$RADARSFD_PRECISION`` as a concrete precision, or None when it is unset, empty or ``auto``.

    Raises:
        ConfigError: the variable holds anything else (a typo must not silently mean ``auto``).
    """
    value = os.environ.get(PRECISION_ENV, "").strip()
    if value in ("", "auto"):
        return None
    if value not in PRECISIONS:
        raise ConfigError(f"{PRECISION_ENV}: expected 'float32' or 'bfloat16' (or unset / 'auto'), got {value!r}")
    return value


def _cpuinfo_field(name: str, cpuinfo: str | Path) -> str:
    try:
        text = Path(cpuinfo).read_text(errors="replace")
    except OSError:  # not Linux, or /proc not mounted: nothing is known
        return ""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == name:
            return value.strip()
    return ""


def cpu_flags(cpuinfo: str | Path = _CPUINFO) -> frozenset[str]:
    """The first CPU's feature flags from ``/proc/cpuinfo`` (empty where it cannot be read)."""
    return frozenset(_cpuinfo_field("flags", cpuinfo).split())


def cpu_model_name(cpuinfo: str | Path = _CPUINFO) -> str:
    """The CPU's model name (``platform.processor()`` where /proc/cpuinfo is missing)."""
    name = _cpuinfo_field("model name", cpuinfo)
    if not name:
        import platform

        name = platform.processor() or platform.machine()
    return name


def has_native_bf16(flags: Iterable[str]) -> bool:
    """True when the flag set names hardware bf16 (:data:`NATIVE_BF16_FLAGS`)."""
    return not NATIVE_BF16_FLAGS.isdisjoint(flags)


def _cuda_bf16(device: str) -> bool:
    import torch

    if not torch.cuda.is_available():
        return False
    index = torch.device(device).index
    with torch.cuda.device(0 if index is None else index):
        return bool(torch.cuda.is_bf16_supported())


def auto_precision(device: str = "cpu", flags: Iterable[str] | None = None) -> str:
    """``bfloat16`` where ``device`` computes bf16 natively, else ``float32``.

    ``flags`` replaces the CPU's own flag set (tests, or deciding for another machine); without it,
    ``$RADARSFD_PRECISION`` (:func:`forced_precision`) wins over the hardware.
    """
    if flags is None:
        forced = forced_precision()
        if forced is not None:
            return forced
    if str(device).startswith("cuda"):
        return "bfloat16" if _cuda_bf16(str(device)) else "float32"
    return "bfloat16" if has_native_bf16(cpu_flags() if flags is None else flags) else "float32"


def resolve_precision(precision: str, device: str = "cpu", flags: Iterable[str] | None = None) -> str:
    """Check ``precision`` (one of :data:`PRECISIONS`) and turn ``auto`` into a concrete one."""
    if precision not in PRECISIONS:
        raise ConfigError(f"dtype: expected one of {list(PRECISIONS)}, got {precision!r}")
    return auto_precision(device, flags) if precision == "auto" else precision
