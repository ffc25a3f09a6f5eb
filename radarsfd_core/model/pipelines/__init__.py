"""Inference pipelines: :class:`RadarSFDPipeline` (radar BEV -> lidar-like BEV) and test fixtures."""

from radarsfd_core.model.pipelines.radarsfd_pipeline import (
    PIPELINE_CONFIG_NAME,
    PipelineConfig,
    RadarSFDOutput,
    RadarSFDPipeline,
)

__all__ = ["PIPELINE_CONFIG_NAME", "PipelineConfig", "RadarSFDOutput", "RadarSFDPipeline"]
