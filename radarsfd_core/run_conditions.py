"""The conditions a run's figures were measured under, recorded in every metrics.json (one home).

Why: a CD / MHD / latency figure means little without what produced it: the backend and precision
as resolved (``auto`` hides both), the threads, the CPU (bf16 and AVX flags change both speed and
the numbers), the package version and the exact model weights. ``radarsfd evaluate``,
``radarsfd bag-replay`` / ``bag_replay`` and ``radarsfd demo`` all write this record under
``run_conditions``; nothing here imports torch.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from radarsfd_core.model.precision import NATIVE_BF16_FLAGS, cpu_flags, cpu_model_name

if TYPE_CHECKING:
    from radarsfd_core.frame_processing import FrameProcessor

__all__ = ["PRECISION_FLAGS", "RUN_CONDITIONS_KEY", "model_weights_hash", "run_conditions"]

#: the metrics.json key the record sits under
RUN_CONDITIONS_KEY = "run_conditions"
#: CPU flags that decide the precision (``auto`` picks bf16 only with native bf16) and the kernels
#: (AVX2 / FMA / AVX512: which SIMD paths torch and ONNX Runtime take, and so the last bits of the outputs)
PRECISION_FLAGS = tuple(sorted(set(NATIVE_BF16_FLAGS) | {"avx2", "fma", "avx512f", "avx512_vnni", "f16c"}))
_PACKAGE = "radarsfd_ros"


def _package_version() -> str | None:
    try:
        return metadata.version(_PACKAGE)
    except metadata.PackageNotFoundError:  # a source tree on sys.path, not installed
        return None


def model_weights_hash(model_dir: str | Path | None) -> dict[str, str] | None:
    """The weights' sha256 the model directory records (``onnx_manifest.json`` ``sources``, written by
    ``radarsfd export``), relative path -> hex; None where it records none (no graphs exported)."""
    if model_dir is None:
        return None
    manifest = Path(model_dir) / "onnx_manifest.json"
    try:
        sources = json.loads(manifest.read_text()).get("sources", {})
    except (OSError, ValueError, AttributeError):
        return None
    weights = {k: v for k, v in sources.items() if str(k).endswith(".safetensors")}
    return weights or None


def run_conditions(processor: "FrameProcessor | None" = None, model_dir: str | Path | None = None) -> dict[str, Any]:
    """The record of what ran: ``processor``'s backend, precision, device, threads and model (None:
    no model ran, e.g. an evaluation of the radar input and CFAR only), and the machine and package.

    Threads: ``requested`` is the ``torch_threads`` setting (0: the engine's default), ``cpu_count``
    what the machine offers."""
    flags = cpu_flags()
    record: dict[str, Any] = {
        "backend": None,
        "precision": None,
        "device": None,
        "fallback_reason": None,
        "threads": {"requested": None, "cpu_count": os.cpu_count()},
        "cpu": {"model_name": cpu_model_name(), "flags": sorted(f for f in PRECISION_FLAGS if f in flags),
                "machine": platform.machine()},
        "package_version": _package_version(),
        "python": platform.python_version(),
        "engines": {name: _version(name) for name in ("onnxruntime", "torch", "numpy")},
        "model_dir": None,
        "model_weights_sha256": None,
    }
    backend = getattr(processor, "backend", None)
    if backend is not None:
        record.update(backend=backend.name, precision=backend.precision, device=str(backend.device),
                      fallback_reason=getattr(backend, "fallback_reason", None))
    settings = getattr(processor, "settings", None)
    if settings is not None:
        record["threads"]["requested"] = int(settings.torch_threads)
    if model_dir is None:
        model_dir = getattr(processor, "model_dir", None)
    if model_dir is not None:
        record["model_dir"] = str(Path(model_dir).resolve())
        record["model_weights_sha256"] = model_weights_hash(model_dir)
    return record


def _version(module: str) -> str | None:
    """Installed version of ``module``'s distribution, None when absent; torch only when it is
    already imported or installed (reading metadata never imports it)."""
    if module in sys.modules and hasattr(sys.modules[module], "__version__"):
        return str(sys.modules[module].__version__)
    try:
        return metadata.version(module)
    except metadata.PackageNotFoundError:
        return None
