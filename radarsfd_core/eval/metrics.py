"""The RadarHD evaluation protocol (also the RadarSFD paper's): Chamfer and modified Hausdorff.

Per frame: polar image -> cartesian 256 x 512 raster (:func:`geometry.polar_to_cartesian_image`)
-> every pixel > 1 becomes a 2-D point at its grid coordinates -> nearest-neighbour distances
both ways (metres). Chamfer = 0.5 mean(A->B) + 0.5 mean(B->A); modified Hausdorff =
max(median(A->B), median(B->A)). An empty cloud is replaced by the single point (0, 0),
as RadarHD does, so a method that predicts nothing is penalised rather than skipped.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, NamedTuple, Sequence

import numpy as np
from scipy.spatial import cKDTree

from radarsfd_core.radar.geometry import (
    EVAL_PIXEL_THRESHOLD,
    cartesian_axes,
    cartesian_image_to_points,
    check_polar_image,
    polar_to_cartesian_image,
    polar_to_cartesian_index,
)

__all__ = [
    "FrameScore",
    "chamfer_mhd",
    "lidar_distance_map",
    "plot_cdf",
    "polar_to_eval_points",
    "score_polar_pair",
    "score_polar_predictions",
    "summarize",
]

_EMPTY_CLOUD = np.zeros((1, 2))


class FrameScore(NamedTuple):
    """Scores of one predicted frame against its ground truth."""

    cd: float  # Chamfer distance, m
    mhd: float  # modified Hausdorff distance, m
    n_pred: int  # points in the prediction (before the empty-cloud rule)
    n_gt: int  # points in the ground truth


def chamfer_mhd(points_a: np.ndarray, points_b: np.ndarray, tree_b: cKDTree | None = None) -> tuple[float, float]:
    """Chamfer and modified Hausdorff distance between two (N, 2) clouds, metres.

    ``tree_b``: a KD-tree already built on ``points_b`` (after the empty-cloud rule), so one
    ground truth scored against several predictions is indexed once; the distances are exact
    nearest-neighbour distances either way.
    """
    a = points_a if len(points_a) else _EMPTY_CLOUD
    b = points_b if len(points_b) else _EMPTY_CLOUD
    d_ab, _ = (tree_b if tree_b is not None else cKDTree(b)).query(a, k=1)
    d_ba, _ = cKDTree(a).query(b, k=1)
    cd = 0.5 * float(np.mean(d_ab)) + 0.5 * float(np.mean(d_ba))
    mhd = max(float(np.median(d_ab)), float(np.median(d_ba)))
    return cd, mhd


def polar_to_eval_points(img_polar: np.ndarray) -> np.ndarray:
    """The points the protocol scores for one polar uint8 image (any azimuth width)."""
    return cartesian_image_to_points(polar_to_cartesian_image(img_polar), EVAL_PIXEL_THRESHOLD)


def lidar_distance_map(lidar_polar: np.ndarray) -> np.ndarray:
    """Metres from each polar pixel's raster cell to the nearest scored lidar point, ``(256, W)`` float32.

    The distance the protocol would measure from a point predicted at that pixel to the lidar (the
    cartesian raster, the pixel > 1 rule and the empty cloud's point (0, 0), as :func:`chamfer_mhd`),
    so a training loss can weigh a false return by how far from the lidar it lies.
    """
    from scipy.ndimage import distance_transform_edt

    img = check_polar_image(lidar_polar, "lidar_polar")
    occupied = polar_to_cartesian_image(img) > EVAL_PIXEL_THRESHOLD
    xs, ys = cartesian_axes()
    if occupied.any():
        dist = distance_transform_edt(~occupied, sampling=(xs[1] - xs[0], ys[1] - ys[0]))
    else:  # the empty cloud's stand-in point (0, 0), which is no cell's centre
        dist = np.hypot(xs[:, None], ys[None, :])
    index = polar_to_cartesian_index(img.shape[0], img.shape[1])
    return dist.ravel()[index].reshape(img.shape).astype(np.float32)


def score_polar_pair(pred_polar: np.ndarray, gt_polar: np.ndarray) -> FrameScore:
    """Score a predicted polar image (uint8, 0..255) against a lidar polar image."""
    pred = polar_to_eval_points(pred_polar)
    gt = polar_to_eval_points(gt_polar)
    cd, mhd = chamfer_mhd(pred, gt)
    return FrameScore(cd=cd, mhd=mhd, n_pred=len(pred), n_gt=len(gt))


def score_polar_predictions(preds: Mapping[str, np.ndarray], gt_polar: np.ndarray) -> dict[str, FrameScore]:
    """:func:`score_polar_pair` of every prediction against one lidar image (its points and tree made once)."""
    gt = polar_to_eval_points(gt_polar)
    tree = cKDTree(gt if len(gt) else _EMPTY_CLOUD)
    scores = {}
    for name, pred_polar in preds.items():
        pred = polar_to_eval_points(pred_polar)
        cd, mhd = chamfer_mhd(pred, gt, tree_b=tree)
        scores[name] = FrameScore(cd=cd, mhd=mhd, n_pred=len(pred), n_gt=len(gt))
    return scores


def summarize(scores: Sequence[FrameScore]) -> dict[str, float]:
    """Mean and median CD / MHD over frames, the figures RadarHD and RadarSFD report."""
    if not scores:
        raise ValueError("summarize: no frames were scored")
    cd = np.array([s.cd for s in scores])
    mhd = np.array([s.mhd for s in scores])
    return {
        "cd_mean": float(cd.mean()),
        "cd_median": float(np.median(cd)),
        "mhd_mean": float(mhd.mean()),
        "mhd_median": float(np.median(mhd)),
    }


def plot_cdf(per_method: Mapping[str, Iterable[FrameScore]], path: str | Path, title: str = "") -> Path:
    """Write the per-frame CD and MHD cumulative distributions of each method to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for name, scores in per_method.items():
        scores = list(scores)
        for ax, key in zip(axes, ("cd", "mhd")):
            vals = np.sort([getattr(s, key) for s in scores])
            ax.plot(vals, np.arange(1, len(vals) + 1) / len(vals), label=f"{name} (n={len(vals)})")
    for ax, label in zip(axes, ("Chamfer distance (m)", "Modified Hausdorff distance (m)")):
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of frames")
        ax.set_xlim(0, 2.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right")
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
