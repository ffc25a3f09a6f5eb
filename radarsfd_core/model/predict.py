"""A loaded model as an evaluation method: radar BEV (uint8 256 x 64) -> scored polar image.

Sits on top of :class:`~radarsfd_core.model.pipelines.RadarSFDPipeline`: the model loads once,
each call densifies one frame and thresholds it with the model's validation-chosen
``point_threshold`` via ``pipeline.to_uint8`` (the same rule the node publishes with).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Literal

import numpy as np

__all__ = ["polar_predictor"]


def polar_predictor(
    model_dir: str | Path,
    steps: int | None = None,
    samples: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    dtype: Literal["float32", "bfloat16"] = "bfloat16",
) -> Callable[[np.ndarray], np.ndarray]:
    """Load ``model_dir`` once; return ``radar_bev -> uint8 (256, 512)`` polar prediction."""
    from radarsfd_core.model.pipelines import RadarSFDPipeline

    pipe = RadarSFDPipeline.from_pretrained(model_dir, device=device, dtype=dtype)

    def predict(radar_bev: np.ndarray) -> np.ndarray:
        return pipe.to_uint8(pipe(radar_bev, steps=steps, samples=samples, seed=seed).bev)

    return predict
