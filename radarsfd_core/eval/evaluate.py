"""Score densification methods with the RadarHD protocol and write the standard outputs.

Outputs of one evaluation directory (also written by ``bag_replay``)::

    metrics.json    {"frames": N, "methods": {NAME: {cd_mean, cd_median, mhd_mean, mhd_median}}, ...}
    per_frame.csv   traj,index,method,cd,mhd,n_pred,n_gt
    cdf.png         per-frame CD / MHD cumulative distributions

All methods are scored on the same frames. On the RadarHD test split those are the frames
RadarHD published predictions for (every 5th index from 40 on), so our numbers and
theirs are comparable frame for frame.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Callable, Iterable, Mapping, NamedTuple, Sequence

import numpy as np
from PIL import Image
from tqdm import tqdm

from radarsfd_core.io.datasets.radarhd import (
    RadarHDPair,
    list_pairs,
    load_png,
    radarhd_prediction_path,
)
from radarsfd_core.errors import DatasetError
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RADAR_AZ_BINS
from radarsfd_core.eval.metrics import FrameScore, plot_cdf, score_polar_pair, summarize

__all__ = [
    "EvaluationResult",
    "FrameId",
    "Predictor",
    "evaluate_radarhd",
    "format_table",
    "parse_trajs",
    "radarhd_frames",
    "radarhd_predictor",
    "write_evaluation_outputs",
]

#: A method: (pair, radar uint8 256 x 64) -> predicted polar uint8 image (256 x W).
Predictor = Callable[[RadarHDPair, np.ndarray], np.ndarray]


class FrameId(NamedTuple):
    """Names one scored frame in per_frame.csv."""

    traj: int | str
    index: int


class EvaluationResult(NamedTuple):
    """What an evaluation measured: per-method summaries and per-frame scores."""

    frames: list[FrameId]
    scores: dict[str, list[FrameScore]]
    summary: dict[str, dict[str, float]]


def radarhd_frames(
    root: str | Path, split: str = "test", trajs: Iterable[int] | None = None, every: int = 1
) -> tuple[list[RadarHDPair], bool]:
    """The frames to score, and whether RadarHD's predictions cover them.

    Where RadarHD's prediction directory exists for the split, only frames with a
    prediction are kept, so every method is scored on exactly the same frames.
    """
    pairs = list_pairs(root, split, trajs=trajs, every=every)
    pred_dir = radarhd_prediction_path(root, 0, 0).parent
    if split != "test" or not pred_dir.is_dir():
        return pairs, False
    covered = [p for p in pairs if radarhd_prediction_path(root, p.traj, p.index).is_file()]
    if not covered:
        raise DatasetError(f"{pred_dir}: no RadarHD prediction matches the selected frames")
    return covered, True


def radarhd_predictor(root: str | Path) -> Predictor:
    """RadarHD's own stored prediction for a frame."""

    def predict(pair: RadarHDPair, radar: np.ndarray) -> np.ndarray:
        return load_png(radarhd_prediction_path(root, pair.traj, pair.index), (N_RANGE, LIDAR_AZ_BINS))

    return predict


def evaluate_radarhd(
    root: str | Path,
    methods: Mapping[str, Predictor],
    split: str = "test",
    trajs: Iterable[int] | None = None,
    every: int = 1,
    include_radarhd: bool = True,
    save_predictions: str | Path | None = None,
    progress: bool = True,
) -> EvaluationResult:
    """Score ``methods`` (plus RadarHD's stored predictions where present) frame by frame."""
    pairs, has_radarhd = radarhd_frames(root, split, trajs, every)
    all_methods = dict(methods)
    if include_radarhd and has_radarhd:
        all_methods["radarhd"] = radarhd_predictor(root)
    scores: dict[str, list[FrameScore]] = {name: [] for name in all_methods}
    save_dir = Path(save_predictions) if save_predictions else None
    if save_dir:
        for name in all_methods:
            (save_dir / name).mkdir(parents=True, exist_ok=True)
    for pair in tqdm(pairs, desc=f"evaluate {split}", unit="frame", disable=not progress):
        radar = load_png(pair.radar_path, (N_RANGE, RADAR_AZ_BINS))
        lidar = load_png(pair.lidar_path, (N_RANGE, LIDAR_AZ_BINS))
        for name, predict in all_methods.items():
            pred = np.asarray(predict(pair, radar))
            if pred.dtype != np.uint8 or pred.ndim != 2 or pred.shape[0] != N_RANGE:
                raise DatasetError(f"method {name}: expected a uint8 (256, W) polar image, got {pred.dtype} {pred.shape}")
            scores[name].append(score_polar_pair(pred, lidar))
            if save_dir:
                Image.fromarray(pred).save(save_dir / name / f"{pair.traj}_{pair.index}.png")
    frames = [FrameId(p.traj, p.index) for p in pairs]
    return EvaluationResult(frames, scores, {name: summarize(s) for name, s in scores.items()})


def write_evaluation_outputs(
    out_dir: str | Path,
    result: EvaluationResult,
    extra: Mapping[str, object] | None = None,
    title: str = "",
) -> Path:
    """Write metrics.json, per_frame.csv and cdf.png; returns the metrics.json path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = {"frames": len(result.frames), "methods": result.summary}
    if extra:
        metrics.update(extra)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    with open(out / "per_frame.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["traj", "index", "method", "cd", "mhd", "n_pred", "n_gt"])
        for name, scores in result.scores.items():
            for frame, s in zip(result.frames, scores):
                writer.writerow([frame.traj, frame.index, name, f"{s.cd:.6f}", f"{s.mhd:.6f}", s.n_pred, s.n_gt])
    plot_cdf(result.scores, out / "cdf.png", title=title)
    return out / "metrics.json"


def format_table(summary: Mapping[str, Mapping[str, float]], frames: int) -> str:
    """A plain-text metrics table (metres), one row per method."""
    lines = [f"{'method':<14} {'CD mean':>8} {'CD med':>8} {'MHD mean':>9} {'MHD med':>8}   ({frames} frames)"]
    for name, m in summary.items():
        lines.append(
            f"{name:<14} {m['cd_mean']:>8.3f} {m['cd_median']:>8.3f} {m['mhd_mean']:>9.3f} {m['mhd_median']:>8.3f}"
        )
    return "\n".join(lines)


def parse_trajs(text: str | None) -> Sequence[int] | None:
    """'117,132' -> [117, 132]; None stays None."""
    if not text:
        return None
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise DatasetError(f"--trajs: expected comma-separated integers, got {text!r}") from None
