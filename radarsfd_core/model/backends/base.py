"""The interface every inference backend implements, so the frame processor need not know which runs.

A backend turns radar BEV(s) into the densified BEV and its ensemble spread, exactly like
:meth:`RadarSFDPipeline.__call__` (same arguments, same :class:`RadarSFDOutput`, same seeded
x_T), and says which engine, device and precision it runs.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from radarsfd_core.model.pipelines.pipeline_config import PipelineConfig, RadarSFDOutput

__all__ = ["BACKENDS", "BackendFallbackWarning", "InferenceBackend"]

#: accepted ``backend`` names; ``auto`` = onnxruntime when the model's graphs are present and valid, else torch
BACKENDS = ("auto", "torch", "onnxruntime")


class BackendFallbackWarning(UserWarning):
    """``backend: auto`` could not use ONNX Runtime and runs torch instead (the message says why)."""


class InferenceBackend(ABC):
    """Radar BEV -> lidar-like BEV with one engine.

    Attributes:
        name: ``torch`` or ``onnxruntime``.
        device: where the network runs (``cpu``, ``cuda:0``).
        precision: ``float32`` or ``bfloat16``, the arithmetic the network runs in.
        config: the model's :class:`PipelineConfig` (steps, samples, threshold recommendations).
        fallback_reason: why ``auto`` did not get ONNX Runtime (None when nothing fell back).
    """

    name: str
    device: str
    precision: str
    config: "PipelineConfig"
    fallback_reason: str | None = None

    @abstractmethod
    def __call__(self, radar_bev: "np.ndarray", steps: int | None = None, samples: int | None = None,
                 seed: int | None = 0) -> "RadarSFDOutput":
        """Densify ``(256,64)`` or ``(B,256,64)`` radar BEV(s), uint8 0..255 or float 0..1."""

    def describe(self) -> dict[str, Any]:
        """What runs, for logs, diagnostics and benchmark reports."""
        return {"backend": self.name, "device": self.device, "precision": self.precision,
                "fallback_reason": self.fallback_reason}
