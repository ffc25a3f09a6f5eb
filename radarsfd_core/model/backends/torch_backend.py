"""The eager PyTorch backend: :class:`RadarSFDPipeline` as it is, on any torch device and precision."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.backends.base import InferenceBackend
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDOutput, RadarSFDPipeline

__all__ = ["TorchBackend", "torch_device"]


def torch_device(device: str) -> torch.device:
    """``device`` as a torch device; ConfigError when it is malformed or its CUDA is absent."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"device: not a torch device: {device!r}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: {device!r} requested but CUDA is not available")
    return dev


class TorchBackend(InferenceBackend):
    """Runs a loaded :class:`RadarSFDPipeline` (eager torch, bf16 autocast when asked)."""

    name = "torch"

    def __init__(self, pipeline: RadarSFDPipeline, fallback_reason: str | None = None):
        self.pipeline = pipeline
        self.config = pipeline.config
        self.device = str(pipeline.device)
        self.fallback_reason = fallback_reason

    @property
    def precision(self) -> str:  # type: ignore[override]
        return "bfloat16" if self.pipeline.autocast_dtype is not None else "float32"

    @classmethod
    def from_dir(cls, model_dir: str | Path, device: str = "cpu", precision: str = "float32",
                 fallback_reason: str | None = None) -> "TorchBackend":
        """Load the pipeline directory on ``device`` at ``precision`` (``float32`` / ``bfloat16``)."""
        pipe = RadarSFDPipeline.from_pretrained(model_dir, device=torch_device(device), dtype=precision)
        return cls(pipe, fallback_reason)

    def __call__(self, radar_bev: np.ndarray, steps: int | None = None, samples: int | None = None,
                 seed: int | None = 0) -> RadarSFDOutput:
        return self.pipeline(radar_bev, steps=steps, samples=samples, seed=seed)
