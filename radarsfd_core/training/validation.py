"""Validation on held-out training trajectories: RadarHD-protocol CD / MHD with a threshold sweep.

A predicted BEV (float 0..1) becomes the uint8 image ``255 * (bev > threshold)`` and is scored
against the raw lidar PNG with :func:`radarsfd_core.eval.metrics.score_polar_pair`; the threshold with
the lowest mean Chamfer distance (``validation.criterion: cd``, the default) or the lowest sum of
the CD and MHD means (``cd+mhd``) is the one stored as the pipeline's ``point_threshold``, and the
same figure decides a run's best checkpoint.

The sweep itself (:func:`score_thresholds`) lives in :mod:`radarsfd_core.eval.threshold_calibration`,
with the threshold choice it uses; it is re-exported here for the trainers. The dependency runs one
way, training -> eval: eval never imports this module (the two used to import each other).
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from radarsfd_core.eval.threshold_calibration import score_thresholds
from radarsfd_core.training.data import PairSource

__all__ = ["ValResult", "score_thresholds", "validate"]

ValResult = dict[str, Any]


def validate(predict: Callable[[np.ndarray], np.ndarray], source: PairSource, thresholds: Sequence[float],
             batch_size: int = 8, target: str = "lidar", criterion: str = "cd") -> ValResult:
    """Run ``predict`` (uint8 batch ``(B,H,W)`` -> float BEVs ``(B,256,512)``) over ``source`` and score.

    ``target`` ``"lidar"``: ``predict`` gets the radar BEVs (densification); ``"lidar_recon"``: it
    gets the lidar BEVs themselves (autoencoder reconstruction). Both are scored against the lidar.
    """
    preds, gts = [], []
    for s in range(0, len(source), batch_size):
        pairs = [source.load(i) for i in range(s, min(len(source), s + batch_size))]
        inp = np.stack([p[1] if target == "lidar_recon" else p[0] for p in pairs])
        out = predict(inp)
        preds.extend(list(out))
        gts.extend(p[1] for p in pairs)
    result = score_thresholds(preds, gts, thresholds, criterion)
    result["n_frames"] = len(gts)
    return result
