"""Choose a model's point threshold on the validation split (never test), and store it in the model.

The validation split is the held-out *training* trajectories (``train_val_trajectories``): the
model densifies every ``every``-th of their frames once, with its default steps and samples,
through :class:`~radarsfd_core.frame_processing.FrameProcessor` (the node's code); every candidate
threshold is scored with the RadarHD protocol; the lowest CD mean wins. ``write`` stores it as
``point_threshold`` in ``MODEL/pipeline_config.json`` through :class:`PipelineConfig` (validated,
the one writer of that file), with the sweep under ``info.threshold_sweep``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple, Sequence

from radarsfd_core.errors import ConfigError

__all__ = ["DEFAULT_THRESHOLDS", "ThresholdCalibration", "calibrate_point_threshold", "format_calibration"]

DEFAULT_THRESHOLDS = (0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3)


class ThresholdCalibration(NamedTuple):
    """The sweep: per-threshold RadarHD summaries, the chosen threshold, and where it went."""

    threshold: float
    per_threshold: dict[float, dict[str, float]]
    frames: int
    val_trajs: list[int]
    every: int
    written_to: Path | None


def calibrate_point_threshold(
    model_dir: str | Path,
    radarhd_root: str | Path | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    every: int = 10,
    write: bool = False,
    progress: bool = True,
) -> ThresholdCalibration:
    """Sweep ``thresholds`` on the validation frames of ``radarhd_root`` (module docstring)."""
    from tqdm import tqdm

    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.io.datasets.radarhd import default_radarhd_root, list_pairs, load_png, train_val_trajectories
    from radarsfd_core.model.pipelines.radarsfd_pipeline import load_pipeline_config, write_pipeline_config
    from radarsfd_core.training.validation import score_thresholds

    candidates = sorted({float(t) for t in thresholds})
    if not candidates or any(not 0.0 <= t < 1.0 for t in candidates):
        raise ConfigError(f"thresholds: expected values in [0, 1), got {list(thresholds)}")
    if every < 1:
        raise ConfigError(f"every: expected >= 1, got {every}")
    processor = FrameProcessor(model_dir)  # checks the model directory before any data is read
    root = Path(radarhd_root) if radarhd_root is not None else default_radarhd_root()
    _, val_trajs = train_val_trajectories(root)
    pairs = list_pairs(root, "train", trajs=val_trajs, every=every)
    bevs, lidars = [], []
    for pair in tqdm(pairs, desc="validation frames", unit="frame", disable=not progress):
        bevs.append(processor.densify_bev(load_png(pair.radar_path)).bev)
        lidars.append(load_png(pair.lidar_path))
    sweep: dict[str, Any] = score_thresholds(bevs, lidars, candidates)
    written = None
    if write:
        config = load_pipeline_config(processor.model_dir)
        info = {**config.info, "threshold_sweep": {
            "frames": len(pairs), "val_trajs": list(val_trajs), "every": every,
            "per_threshold": {str(k): v for k, v in sweep["per_threshold"].items()}}}
        written = write_pipeline_config(processor.model_dir, replace(config, point_threshold=float(sweep["threshold"]), info=info))
    return ThresholdCalibration(float(sweep["threshold"]), sweep["per_threshold"], len(pairs), list(val_trajs), every, written)


def format_calibration(result: ThresholdCalibration) -> str:
    """The sweep as a table, the chosen threshold marked."""
    lines = [f"{result.frames} validation frames (every {result.every}th) of trajectories {result.val_trajs}"]
    for thr, m in result.per_threshold.items():
        mark = " <- best" if thr == result.threshold else ""
        lines.append(f"  threshold {thr:<6} CD {m['cd_mean']:.4f} / {m['cd_median']:.4f}  "
                     f"MHD {m['mhd_mean']:.4f} / {m['mhd_median']:.4f}{mark}")
    if result.written_to is not None:
        lines.append(f"wrote point_threshold {result.threshold} to {result.written_to}")
    return "\n".join(lines)
