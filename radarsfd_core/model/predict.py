"""A loaded model as an evaluation method: radar BEV (uint8 256 x 64) -> scored polar image.

Sits on top of an inference backend (:func:`~radarsfd_core.model.backends.load_backend`, the
node's choice of ONNX Runtime or torch): the model loads once, each call densifies one frame and
thresholds it with the model's validation-chosen ``point_threshold`` via
:func:`~radarsfd_core.radar.geometry.polar_uint8` (the same rule the node publishes with).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from radarsfd_core.model.precision import DEFAULT_PRECISION

__all__ = ["polar_predictor"]


def polar_predictor(
    model_dir: str | Path,
    steps: int | None = None,
    samples: int | None = None,
    seed: int = 0,
    device: str = "cpu",
    dtype: str = DEFAULT_PRECISION,
    backend: str = "auto",
) -> Callable[[np.ndarray], np.ndarray]:
    """Load ``model_dir`` once; return ``radar_bev -> uint8 (256, 512)`` polar prediction."""
    from radarsfd_core.model.backends import load_backend
    from radarsfd_core.radar.geometry import polar_uint8

    model = load_backend(model_dir, backend, device, dtype)
    threshold = model.config.point_threshold

    def predict(radar_bev: np.ndarray) -> np.ndarray:
        return polar_uint8(model(radar_bev, steps=steps, samples=samples, seed=seed).bev, threshold)

    return predict
