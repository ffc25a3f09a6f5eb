"""Inference backends behind one interface (:class:`InferenceBackend`), and the ``backend`` choice.

``backend`` (node parameter, CLI flag, ``FrameProcessor`` argument):

- ``onnxruntime``: the model directory's exported ONNX graphs (``radarsfd export MODEL_DIR``); a
  missing, corrupt or stale graph is a :class:`CheckpointError`.
- ``torch``: eager :class:`RadarSFDPipeline` (the only one that runs bf16 autocast).
- ``auto`` (default): ``onnxruntime`` when its graphs are present and valid, else ``torch`` with
  ONE :class:`BackendFallbackWarning` naming why. An explicit ``bfloat16`` precision also selects
  torch (the graphs are float32); the ``auto`` precision resolves to float32 for the graphs.

Backend modules import torch / onnxruntime, so they are imported here only when a backend loads;
the ONNX Runtime one needs no torch at all (a slim install, docs/install.md). Without torch, a model
whose graphs are missing is one ConfigError naming the fix, not an ImportError.
"""

from __future__ import annotations

import argparse
import importlib.util
import warnings
from pathlib import Path

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends.base import BACKENDS, BackendFallbackWarning, InferenceBackend
from radarsfd_core.model.precision import DEFAULT_PRECISION, PRECISIONS, resolve_precision

__all__ = [
    "BACKENDS",
    "BackendFallbackWarning",
    "InferenceBackend",
    "add_backend_arguments",
    "check_backend",
    "load_backend",
]


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--dtype`` with the node's defaults, for every command that runs the model."""
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="inference engine (default auto: the ONNX Runtime graphs when valid, else torch)")
    parser.add_argument("--dtype", choices=PRECISIONS, default=DEFAULT_PRECISION,
                        help="inference precision (default auto: bfloat16 only on hardware with native bf16)")


def check_backend(backend: str) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else ConfigError."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    return backend


def load_backend(model_dir: str | Path, backend: str = "auto", device: str = "cpu",
                 precision: str = DEFAULT_PRECISION, threads: int | None = None) -> InferenceBackend:
    """Load ``model_dir`` with the chosen backend (module docstring for ``auto``).

    Args:
        model_dir: pipeline directory.
        backend: ``auto``, ``torch`` or ``onnxruntime``.
        device: ``cpu``, ``cuda``, ``cuda:N``.
        precision: ``auto``, ``float32`` or ``bfloat16`` (:mod:`radarsfd_core.model.precision`).
        threads: ONNX Runtime intra-op threads (torch's are set by the caller's thread).

    Raises:
        CheckpointError: the model (or, for ``onnxruntime``, its graphs) is missing or corrupt.
        ConfigError: unknown backend / precision / device, or bf16 asked of the float32 graphs.
    """
    check_backend(backend)
    resolved = resolve_precision(precision, device)
    if backend == "onnxruntime" and precision == "bfloat16":
        raise ConfigError("backend 'onnxruntime' runs float32 graphs; bfloat16 needs backend 'torch'")
    if backend == "auto" and precision == "bfloat16":
        backend = "torch"
    reason = None
    if backend == "auto":
        from radarsfd_core.model.pipelines.pipeline_config import load_pipeline_config

        load_pipeline_config(model_dir)  # a broken model is an error, not a reason to fall back
    if backend in ("auto", "onnxruntime"):
        try:
            from radarsfd_core.model.backends.onnxruntime_backend import OnnxRuntimeBackend

            return OnnxRuntimeBackend(model_dir, device=device, threads=threads)
        except (CheckpointError, ConfigError) as err:
            if backend == "onnxruntime":
                raise
            reason = str(err)
    if importlib.util.find_spec("torch") is None:  # a slim install (requirements-inference.txt): say the fix
        why = f"the ONNX graphs are not usable ({reason}); " if reason else ""
        raise ConfigError(
            f"backend {backend!r} needs torch, which is not installed: {why}export the graphs on a machine with torch "
            f"(`radarsfd export {model_dir}`) and copy the model directory here, or install torch "
            f"(docs/install.md, `make install`)"
        )
    if reason is not None:
        warnings.warn(f"backend auto: using torch, not onnxruntime: {reason}", BackendFallbackWarning, stacklevel=2)
    from radarsfd_core.model.backends.torch_backend import TorchBackend

    return TorchBackend.from_dir(model_dir, device=device, precision=resolved, fallback_reason=reason)
