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
from radarsfd_core.radar.geometry import N_RANGE, RANGE_MAX_M, point_threshold_rows
from radarsfd_core.eval.reliability import DEFAULT_BINS, DEFAULT_RADIUS_M, ReliabilityCounts, fit_confidence_map, point_confidence_hits

__all__ = ["MIN_BAND_POINTS", "MIN_BIN_POINTS", "ConfidenceCalibration", "calibrate_confidence", "fit_range_maps",
           "format_confidence_calibration"]


class ConfidenceCalibration(NamedTuple):
    setting: str  # "STEPSxK"
    threshold: float
    x: list[float]
    y: list[float]
    ece_raw: float  # raw confidence, all validation points
    ece_raw_heldout: float  # raw confidence, the same points (the baseline of the held-out figure)
    ece_calibrated_heldout: float  # the map fitted on the other half, scored on each half
    points: int
    frames: int
    halves: list[list[int]]
    written_to: Path | None
    range_edges_m: list[float] | None = None  # the range bands, where they were fitted
    range_maps: list[tuple[list[float], list[float]]] | None = None  # (x, y) per band
    brier_heldout: dict[str, float] | None = None  # raw / value map / range map, on the other half
    threshold_far: float | None = None  # the far end of the setting's ramp; None = the constant ``threshold``


#: a range band with fewer validation points than this takes the value map instead of its own
MIN_BAND_POINTS = 500
#: within a band, a confidence bin with fewer points than this is left out of its map (too few to
#: say a frequency; the map interpolates over it from the neighbouring bins)
MIN_BIN_POINTS = 100


def _counts(conf: np.ndarray, hit: np.ndarray, bins: int, cmap: tuple[list[float], list[float]] | None = None) -> ReliabilityCounts:
    counts = ReliabilityCounts(bins)
    counts.add(np.interp(conf, cmap[0], cmap[1]) if cmap is not None else conf, hit)
    return counts


def _brier(values: np.ndarray, hit: np.ndarray) -> float:
    """Mean squared gap between the published value and whether the point was right (lower is better)."""
    return float(np.mean((np.asarray(values, dtype=np.float64) - hit) ** 2))


def fit_range_maps(conf: np.ndarray, hit: np.ndarray, rows: np.ndarray, edges_m: np.ndarray, bins: int,
                   fallback: tuple[list[float], list[float]]) -> list[tuple[list[float], list[float]]]:
    """One :func:`fit_confidence_map` per range band of ``edges_m`` (points by their polar row), its
    bins of under :data:`MIN_BIN_POINTS` points left out; a band with under :data:`MIN_BAND_POINTS`
    points in its other bins takes ``fallback`` (the map of the value alone)."""
    from radarsfd_core.postprocess import _row_bands

    band = _row_bands(tuple(float(e) for e in edges_m)).take(rows)
    maps = []
    for b in range(len(edges_m) - 1):
        sel = band == b
        counts = _counts(conf[sel], hit[sel], bins)
        sparse = counts.count < MIN_BIN_POINTS
        for arr in (counts.count, counts.confidence_sum, counts.correct):
            arr[sparse] = 0.0
        maps.append(fit_confidence_map(counts) if counts.total >= MIN_BAND_POINTS else fallback)
    return maps


def _map_entry(value_map: tuple[list[float], list[float]], radius_m: float, edges_m: np.ndarray | None = None,
               range_maps: list[tuple[list[float], list[float]]] | None = None) -> dict[str, Any]:
    """The ``PipelineConfig.confidence_maps`` entry of a value map and, with ``edges_m``, its band maps."""
    entry: dict[str, Any] = {"x": value_map[0], "y": value_map[1], "radius_m": radius_m}
    if edges_m is not None:
        entry.update(range_edges_m=[float(e) for e in edges_m], range_maps=[{"x": bx, "y": by} for bx, by in range_maps])
    return entry


def calibrate_confidence(model_dir: str | Path, radarhd_root: str | Path | None = None, every: int = 10,
                         steps: int | None = None, samples: int | None = None, seed: int = 0, bins: int = DEFAULT_BINS,
                         radius_m: float = DEFAULT_RADIUS_M, write: bool = False,
                         progress: bool = True, range_bands: int = 0,
                         pairs: str | Path | None = None) -> ConfidenceCalibration:
    """Fit, cross-check and optionally store the confidence map of one sampling setting (module docstring).

    ``range_bands`` > 0 also fits one map per band of that many equal range bands (0-10.8 m) and
    stores them with the value map; 0 fits the value map alone. ``pairs``: fit on this folder of
    pair files instead of RadarHD's validation trajectories (``validation_outputs``).
    """
    from radarsfd_core.eval.threshold_calibration import validation_outputs
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.model.pipelines.pipeline_config import (confidence_map_from_entry, load_pipeline_config, setting_key,
                                                               write_pipeline_config)

    if not 0.0 < radius_m < 1.0:
        raise ConfigError(f"radius_m: expected in (0, 1) metres, got {radius_m}")
    if bins < 2:
        raise ConfigError(f"bins: expected >= 2, got {bins}")
    if isinstance(range_bands, bool) or not isinstance(range_bands, int) or not 0 <= range_bands <= N_RANGE:
        raise ConfigError(f"range_bands: expected an integer in [0, {N_RANGE}], got {range_bands!r}")
    processor = FrameProcessor(model_dir, steps=steps, samples=samples, seed=seed)
    s = processor.settings
    threshold = point_threshold_rows(s.point_threshold, s.point_threshold_far)  # the points the setting publishes
    outputs = validation_outputs(processor, radarhd_root, every, progress, pairs)
    per_traj: dict[int, list[tuple[np.ndarray, ...]]] = {}
    for bev, spread, lidar, traj in zip(outputs.bevs, outputs.spreads, outputs.lidars, outputs.frame_trajs):
        per_traj.setdefault(traj, []).append(point_confidence_hits(bev, spread, threshold, lidar, radius_m, with_rows=True))
    trajs = sorted(per_traj)
    if len(trajs) < 2:
        raise ConfigError(f"confidence calibration needs >= 2 validation trajectories, got {trajs}")
    halves = [trajs[: len(trajs) // 2], trajs[len(trajs) // 2:]]

    def gather(selected: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        parts = [p for t in selected for p in per_traj[t]]
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))  # type: ignore[return-value]

    gathered = [gather(half) for half in halves]  # each half's (confidence, correct, row), concatenated once
    for half, (conf, _, _) in zip(halves, gathered):
        if conf.size == 0:
            raise ConfigError(f"confidence calibration: no points above the threshold {s.point_threshold} on "
                              f"validation trajectories {half}; use more frames (a smaller every)")
    edges = np.linspace(0.0, RANGE_MAX_M, range_bands + 1) if range_bands else None
    totals = dict(ece_raw=0.0, ece_value=0.0, ece_range=0.0, brier_raw=0.0, brier_value=0.0, brier_range=0.0)
    n_total = 0
    for fit, (conf, hit, rows) in ((gathered[0], gathered[1]), (gathered[1], gathered[0])):
        value_map = fit_confidence_map(_counts(fit[0], fit[1], bins))
        valued = np.interp(conf, value_map[0], value_map[1])
        totals["ece_raw"] += _counts(conf, hit, bins).ece() * conf.size
        totals["ece_value"] += _counts(valued, hit, bins).ece() * conf.size
        totals["brier_raw"] += _brier(conf, hit) * conf.size
        totals["brier_value"] += _brier(valued, hit) * conf.size
        if edges is not None:
            entry = _map_entry(value_map, radius_m, edges, fit_range_maps(*fit, edges, bins, value_map))
            ranged = confidence_map_from_entry(entry).apply(conf, rows)  # as the processor will apply it
            totals["ece_range"] += _counts(ranged, hit, bins).ece() * conf.size
            totals["brier_range"] += _brier(ranged, hit) * conf.size
        n_total += conf.size
    heldout = {k: v / n_total for k, v in totals.items()}
    conf_all, hit_all, rows_all = (np.concatenate([g[i] for g in gathered]) for i in range(3))
    x, y = fit_confidence_map(_counts(conf_all, hit_all, bins))
    range_maps = fit_range_maps(conf_all, hit_all, rows_all, edges, bins, (x, y)) if edges is not None else None
    brier = {"raw": heldout["brier_raw"], "value_map": heldout["brier_value"]}
    if edges is not None:
        brier["range_map"] = heldout["brier_range"]
    written = None
    key = setting_key(s.steps, s.samples)
    result = dict(threshold=s.point_threshold, **({} if s.point_threshold_far is None else
                                                  {"threshold_far": s.point_threshold_far}),
                  radius_m=radius_m, bins=bins, frames=len(outputs.bevs), every=every,
                  val_trajs=trajs, halves=halves, points=int(conf_all.size),
                  ece_raw=_counts(conf_all, hit_all, bins).ece(), ece_raw_heldout=heldout["ece_raw"],
                  ece_calibrated_heldout=heldout["ece_range"] if edges is not None else heldout["ece_value"],
                  brier_heldout=brier)
    if edges is not None:
        result.update(range_bands=range_bands, ece_value_map_heldout=heldout["ece_value"])
    if write:
        config = load_pipeline_config(processor.model_dir)
        info: dict[str, Any] = {**config.info, "confidence_calibration": {**config.info.get("confidence_calibration", {}),
                                                                          key: result}}
        entry = _map_entry((x, y), radius_m, edges, range_maps)
        updated = replace(config, confidence_maps={**config.confidence_maps, key: entry}, info=info)
        written = write_pipeline_config(processor.model_dir, updated)
    return ConfidenceCalibration(key, s.point_threshold, x, y, result["ece_raw"], result["ece_raw_heldout"],
                                 result["ece_calibrated_heldout"], result["points"], result["frames"], halves, written,
                                 [float(e) for e in edges] if edges is not None else None, range_maps, brier,
                                 s.point_threshold_far)


def format_confidence_calibration(r: ConfidenceCalibration) -> str:
    threshold = f"{r.threshold}" if r.threshold_far is None else f"{r.threshold} at 0 m -> {r.threshold_far} at 10.8 m"
    lines = [f"setting {r.setting}, threshold {threshold}: {r.points} points on {r.frames} validation frames",
             f"  ECE raw {r.ece_raw:.4f}; held-out halves {r.halves}: raw {r.ece_raw_heldout:.4f} -> "
             f"calibrated {r.ece_calibrated_heldout:.4f}",
             "  map: " + ", ".join(f"{a:.3f}->{b:.3f}" for a, b in zip(r.x, r.y))]
    if r.brier_heldout is not None:
        lines.append("  held-out Brier score (lower is better): "
                     + ", ".join(f"{name.replace('_', ' ')} {value:.4f}" for name, value in r.brier_heldout.items()))
    if r.range_maps is not None:
        lines.append(f"  {len(r.range_maps)} range bands of {r.range_edges_m[1]:.2f} m, each its own map "
                     f"(the calibrated ECE above is theirs):")
        for lo, hi, (bx, by) in zip(r.range_edges_m[:-1], r.range_edges_m[1:], r.range_maps):
            lines.append(f"    {lo:5.2f}-{hi:5.2f} m: {min(by):.3f}..{max(by):.3f}")
    if r.written_to is not None:
        lines.append(f"wrote confidence_maps[{r.setting!r}] to {r.written_to}")
    return "\n".join(lines)
