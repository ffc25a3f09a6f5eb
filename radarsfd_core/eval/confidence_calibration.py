"""Make the published point confidence a probability: a monotone map fitted on validation.

The raw confidence (:func:`radarsfd_core.postprocess.confidence_from_ensemble`) ranks points well
(more confident points are more often right) but its values are not frequencies: on the validation
split a point at raw confidence 0.03 has a lidar return within 0.1 m about 40 % of the time. This
module densifies the validation frames once with the setting asked for (FrameProcessor, the node's
path), collects each point's raw confidence and whether a lidar return lies within ``radius_m``, and
fits :func:`radarsfd_core.eval.reliability.fit_confidence_map` (binned, pool-adjacent-violators:
order-preserving). The published intensity then reads as "probability that lidar sees something
within 0.1 m of this point".

Honest figures: the validation trajectories are split in two halves; the map fitted on one half is
scored on the other (and the other way round), so the reported calibrated ECE is on frames the map
never saw. The map written with ``write`` is fitted on all of them, into
``PipelineConfig.confidence_maps["STEPSxK"]``; the figures go to ``info.confidence_calibration``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from radarsfd_core.errors import ConfigError
from radarsfd_core.radar.geometry import point_threshold_rows
from radarsfd_core.eval.reliability import DEFAULT_BINS, DEFAULT_RADIUS_M, ReliabilityCounts, fit_confidence_map, point_confidence_hits

__all__ = ["ConfidenceCalibration", "calibrate_confidence", "format_confidence_calibration"]


class ConfidenceCalibration(NamedTuple):
    setting: str  # "STEPSxK"
    threshold: float
    x: list[float]
    y: list[float]
    ece_raw: float  # raw confidence, all validation points
    ece_raw_heldout: float  # raw confidence on the two halves (count-weighted), for the same points as below
    ece_calibrated_heldout: float  # each half mapped by the map fitted on the other half
    points: int
    frames: int
    halves: list[list[int]]
    written_to: Path | None


def _counts(conf: np.ndarray, hit: np.ndarray, bins: int, cmap: tuple[list[float], list[float]] | None = None) -> ReliabilityCounts:
    counts = ReliabilityCounts(bins)
    counts.add(np.interp(conf, cmap[0], cmap[1]) if cmap is not None else conf, hit)
    return counts


def calibrate_confidence(model_dir: str | Path, radarhd_root: str | Path | None = None, every: int = 10,
                         steps: int | None = None, samples: int | None = None, seed: int = 0, bins: int = DEFAULT_BINS,
                         radius_m: float = DEFAULT_RADIUS_M, write: bool = False,
                         progress: bool = True) -> ConfidenceCalibration:
    """Fit, cross-check and optionally store the confidence map of one sampling setting (module docstring)."""
    from radarsfd_core.eval.threshold_calibration import validation_outputs
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.model.pipelines.pipeline_config import load_pipeline_config, setting_key, write_pipeline_config

    if not 0.0 < radius_m < 1.0:
        raise ConfigError(f"radius_m: expected in (0, 1) metres, got {radius_m}")
    if bins < 2:
        raise ConfigError(f"bins: expected >= 2, got {bins}")
    processor = FrameProcessor(model_dir, steps=steps, samples=samples, seed=seed)
    s = processor.settings
    threshold = point_threshold_rows(s.point_threshold, s.point_threshold_far)  # the points the setting publishes
    outputs = validation_outputs(processor, radarhd_root, every, progress)
    per_traj: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for bev, spread, lidar, traj in zip(outputs.bevs, outputs.spreads, outputs.lidars, outputs.frame_trajs):
        per_traj.setdefault(traj, []).append(point_confidence_hits(bev, spread, threshold, lidar, radius_m))
    trajs = sorted(per_traj)
    if len(trajs) < 2:
        raise ConfigError(f"confidence calibration needs >= 2 validation trajectories, got {trajs}")
    halves = [trajs[: len(trajs) // 2], trajs[len(trajs) // 2:]]

    def gather(selected: list[int]) -> tuple[np.ndarray, np.ndarray]:
        parts = [p for t in selected for p in per_traj[t]]
        return np.concatenate([c for c, _ in parts]), np.concatenate([h for _, h in parts])

    gathered = [gather(half) for half in halves]  # each half's (confidence, correct), concatenated once
    for half, (conf, _) in zip(halves, gathered):
        if conf.size == 0:
            raise ConfigError(f"confidence calibration: no points above the threshold {s.point_threshold} on "
                              f"validation trajectories {half}; use more frames (a smaller every)")
    raw_total = calibrated_total = 0.0
    n_total = 0
    for fit, (conf, hit) in ((gathered[0], gathered[1]), (gathered[1], gathered[0])):
        cmap = fit_confidence_map(_counts(*fit, bins))
        raw_total += _counts(conf, hit, bins).ece() * conf.size
        calibrated_total += _counts(conf, hit, bins, cmap).ece() * conf.size
        n_total += conf.size
    conf_all, hit_all = np.concatenate([g[0] for g in gathered]), np.concatenate([g[1] for g in gathered])
    x, y = fit_confidence_map(_counts(conf_all, hit_all, bins))
    written = None
    key = setting_key(s.steps, s.samples)
    result = dict(threshold=s.point_threshold, **({} if s.point_threshold_far is None else
                                                  {"threshold_far": s.point_threshold_far}), radius_m=radius_m, bins=bins, frames=len(outputs.bevs), every=every,
                  val_trajs=trajs, halves=halves, points=int(conf_all.size),
                  ece_raw=_counts(conf_all, hit_all, bins).ece(), ece_raw_heldout=raw_total / n_total,
                  ece_calibrated_heldout=calibrated_total / n_total)
    if write:
        config = load_pipeline_config(processor.model_dir)
        info: dict[str, Any] = {**config.info, "confidence_calibration": {**config.info.get("confidence_calibration", {}),
                                                                          key: result}}
        updated = replace(config, confidence_maps={**config.confidence_maps, key: {"x": x, "y": y, "radius_m": radius_m}},
                          info=info)
        written = write_pipeline_config(processor.model_dir, updated)
    return ConfidenceCalibration(key, s.point_threshold, x, y, result["ece_raw"], result["ece_raw_heldout"],
                                 result["ece_calibrated_heldout"], result["points"], result["frames"], halves, written)


def format_confidence_calibration(r: ConfidenceCalibration) -> str:
    lines = [f"setting {r.setting}, threshold {r.threshold}: {r.points} points on {r.frames} validation frames",
             f"  ECE raw {r.ece_raw:.4f}; held-out halves {r.halves}: raw {r.ece_raw_heldout:.4f} -> "
             f"calibrated {r.ece_calibrated_heldout:.4f}",
             "  map: " + ", ".join(f"{a:.3f}->{b:.3f}" for a, b in zip(r.x, r.y))]
    if r.written_to is not None:
        lines.append(f"wrote confidence_maps[{r.setting!r}] to {r.written_to}")
    return "\n".join(lines)
