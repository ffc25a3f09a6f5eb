"""Inference pipelines: :class:`RadarSFDPipeline` (radar BEV -> lidar-like BEV) and test fixtures.

The settings (:mod:`.pipeline_config`) import eagerly; :class:`RadarSFDPipeline` (diffusers and the
model classes) only when it is first asked for, so loading a model for the ONNX Runtime backend
does not pay for diffusers.
"""

from typing import Any

from radarsfd_core.model.pipelines.pipeline_config import PIPELINE_CONFIG_NAME, PipelineConfig, RadarSFDOutput

__all__ = ["PIPELINE_CONFIG_NAME", "PipelineConfig", "RadarSFDOutput", "RadarSFDPipeline"]


def __getattr__(name: str) -> Any:
    if name == "RadarSFDPipeline":
        from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline

        return RadarSFDPipeline
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
