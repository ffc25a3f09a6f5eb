"""Does a published confidence mean what it says? Reliability curves and calibration error.

Two products carry a probability-like number, and each gets its own check against the lidar:

- **Points**: a point's published ``intensity`` (:func:`radarsfd_core.postprocess.confidence_from_ensemble`:
  the ensemble mean discounted by the ensemble spread). A point counts as *correct* when a lidar
  point lies within ``radius_m`` (0.1 m by default) of it; both clouds are the (x, y) of polar
  nodes (:func:`radarsfd_core.radar.geometry.polar_points_table`), the positions the node publishes.
- **Occupancy cells**: the published cell probability
  (:func:`radarsfd_core.postprocess.occupancy_probability` of the cell maximum, as the grid is
  made); a cell is *occupied* when a lidar point falls in it (the same cell lookup). Only cells in
  range and field of view (the ones the grid does not mark unknown) count.

Per confidence bin (``bins`` equal-width bins over [0, 1]) the curve gives the mean confidence,
the observed frequency and the count; the expected calibration error (ECE) is the count-weighted
mean of |frequency - confidence| over the bins, 0 for a perfectly calibrated output. The counts
are accumulated frame by frame (:class:`ReliabilityCounts`), so thousands of frames need no more
memory than one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from scipy.spatial import cKDTree

from radarsfd_core.errors import BevFormatError
from radarsfd_core.postprocess import ConfidenceMap, as_confidence_map, confidence_from_ensemble, occupancy_probability
from radarsfd_core.radar.geometry import (
    AZIMUTH_LIMIT_DEG,
    LIDAR_AZ_BINS,
    RANGE_MAX_M,
    N_RANGE,
    occupancy_cell_max,
    occupancy_lookup,
    point_mask,
    polar_points_table,
)

__all__ = ["DEFAULT_BINS", "DEFAULT_RADIUS_M", "ReliabilityCounts", "cell_reliability_counts", "fit_confidence_map",
           "plot_reliability", "point_confidence_hits", "point_reliability_counts"]

#: bins of the curves
DEFAULT_BINS = 10
#: a point within this distance of a lidar point counts as correct (issue 9: 0.1 m)
DEFAULT_RADIUS_M = 0.1
_SHAPE = (N_RANGE, LIDAR_AZ_BINS)


@dataclass
class ReliabilityCounts:
    """Per-bin sums over any number of frames: how many, their summed confidence, how many were right."""

    bins: int = DEFAULT_BINS
    count: np.ndarray = field(default=None)  # type: ignore[assignment]
    confidence_sum: np.ndarray = field(default=None)  # type: ignore[assignment]
    correct: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.bins < 1:
            raise ValueError(f"bins: expected >= 1, got {self.bins}")
        for name in ("count", "confidence_sum", "correct"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(self.bins, dtype=np.float64))

    def add(self, confidence: np.ndarray, correct: np.ndarray) -> None:
        """Add one frame's values (``confidence`` in [0, 1], ``correct`` boolean, same length)."""
        conf = np.asarray(confidence, dtype=np.float64).reshape(-1)
        hit = np.asarray(correct, dtype=bool).reshape(-1)
        if conf.shape != hit.shape:
            raise ValueError(f"confidence / correct: lengths differ ({conf.size} vs {hit.size})")
        if conf.size and (not np.isfinite(conf).all() or conf.min() < 0.0 or conf.max() > 1.0):
            raise ValueError("confidence: expected finite values in [0, 1]")
        idx = np.minimum((conf * self.bins).astype(np.int64), self.bins - 1)
        self.count += np.bincount(idx, minlength=self.bins)
        self.confidence_sum += np.bincount(idx, weights=conf, minlength=self.bins)
        self.correct += np.bincount(idx, weights=hit.astype(np.float64), minlength=self.bins)

    def merge(self, other: "ReliabilityCounts") -> "ReliabilityCounts":
        if other.bins != self.bins:
            raise ValueError(f"bins differ: {self.bins} vs {other.bins}")
        return ReliabilityCounts(self.bins, self.count + other.count, self.confidence_sum + other.confidence_sum,
                                 self.correct + other.correct)

    @property
    def total(self) -> int:
        return int(self.count.sum())

    def curve(self) -> list[dict[str, float]]:
        """One row per non-empty bin: its edges, mean confidence, observed frequency, count."""
        rows = []
        for b in range(self.bins):
            n = self.count[b]
            if n == 0:
                continue
            rows.append(dict(lo=b / self.bins, hi=(b + 1) / self.bins, confidence=float(self.confidence_sum[b] / n),
                             frequency=float(self.correct[b] / n), count=int(n)))
        return rows

    def ece(self) -> float:
        """Expected calibration error: sum over bins of (count / total) * |frequency - confidence|."""
        total = self.count.sum()
        if total == 0:
            return float("nan")
        nonzero = self.count > 0
        gap = np.abs(self.correct[nonzero] - self.confidence_sum[nonzero])  # n * |freq - conf| per bin
        return float(gap.sum() / total)

    def summary(self) -> dict[str, Any]:
        """ECE, overall frequency and mean confidence, and the curve (JSON-ready)."""
        total = self.count.sum()
        return dict(ece=self.ece(), n=self.total,
                    frequency=float(self.correct.sum() / total) if total else float("nan"),
                    mean_confidence=float(self.confidence_sum.sum() / total) if total else float("nan"),
                    curve=self.curve())


def _check(name: str, arr: np.ndarray) -> np.ndarray:
    a = np.asarray(arr)
    if a.shape != _SHAPE:
        raise BevFormatError(f"{name}: expected shape {_SHAPE}, got {a.shape}")
    return a


def point_confidence_hits(bev: np.ndarray, spread: np.ndarray, threshold: float | np.ndarray, lidar_polar: np.ndarray,
                          radius_m: float = DEFAULT_RADIUS_M, with_rows: bool = False) -> tuple[np.ndarray, ...]:
    """(raw confidence, correct) of one frame's points: BEV pixels above ``threshold``, confidence
    :func:`confidence_from_ensemble`, correct = a lidar pixel's node within ``radius_m`` (none
    correct in a frame without lidar points). ``threshold``: a float or a per-row ramp
    (``geometry.point_threshold_rows``). ``with_rows``: also each point's polar range row (third)."""
    bev = _check("bev", bev).astype(np.float32, copy=False)
    spread = _check("spread", spread).astype(np.float32, copy=False)
    lidar = _check("lidar_polar", lidar_polar)
    table = polar_points_table(N_RANGE, LIDAR_AZ_BINS)[:, :2]
    flat = np.flatnonzero(point_mask(bev, threshold))
    conf = confidence_from_ensemble(bev.reshape(-1).take(flat), spread.reshape(-1).take(flat))
    lidar_flat = np.flatnonzero(lidar.reshape(-1) > 0)
    rows = (flat // LIDAR_AZ_BINS,) if with_rows else ()
    if flat.size == 0 or lidar_flat.size == 0:
        return (conf, np.zeros(flat.size, dtype=bool), *rows)
    dist, _ = cKDTree(table.take(lidar_flat, axis=0)).query(table.take(flat, axis=0), k=1,
                                                           distance_upper_bound=radius_m + 1e-9)
    return (conf, dist <= radius_m, *rows)


def point_reliability_counts(bev: np.ndarray, spread: np.ndarray, threshold: float | np.ndarray, lidar_polar: np.ndarray,
                             counts: ReliabilityCounts, radius_m: float = DEFAULT_RADIUS_M,
                             confidence_map: "ConfidenceMap | tuple[np.ndarray, np.ndarray] | None" = None) -> int:
    """Add one frame's points (BEV pixels above ``threshold``) to ``counts``; returns how many points.

    Confidence is the published intensity (the raw one, or mapped by ``confidence_map`` as
    :func:`radarsfd_core.postprocess.postprocess` maps it); correct = a lidar pixel's node within
    ``radius_m``. A frame without lidar points makes every point incorrect.
    """
    conf, hit, rows = point_confidence_hits(bev, spread, threshold, lidar_polar, radius_m, with_rows=True)
    if confidence_map is not None:
        conf = as_confidence_map(confidence_map).apply(conf, rows)
    counts.add(conf, hit)
    return int(conf.size)


def cell_reliability_counts(bev: np.ndarray, threshold: float | np.ndarray, lidar_polar: np.ndarray, counts: ReliabilityCounts,
                            resolution_m: float = 0.05, extent_m: float = RANGE_MAX_M,
                            field_of_view_deg: float = 2 * AZIMUTH_LIMIT_DEG) -> int:
    """Add one frame's visible occupancy cells to ``counts``; returns how many cells.

    Probability = the published one: the largest of the cell's pixels' :func:`occupancy_probability`
    (each pixel with its row's threshold under a ramp; for one threshold the map is non-decreasing,
    so this is the map of the cell's largest BEV value, as :func:`radarsfd_core.postprocess.postprocess`
    computes it); occupied = the cell holds a lidar pixel (the grid's own cell lookup).
    """
    bev = _check("bev", bev).astype(np.float32, copy=False)
    lidar = _check("lidar_polar", lidar_polar)
    lookup = occupancy_lookup(N_RANGE, LIDAR_AZ_BINS, resolution_m, extent_m, field_of_view_deg)
    prob = occupancy_cell_max(occupancy_probability(bev, threshold), lookup)
    occupied = occupancy_cell_max((lidar > 0).astype(np.float32), lookup) > 0
    counts.add(prob, occupied)
    return int(prob.size)


def plot_reliability(curves: Mapping[str, Mapping[str, Any]], path: str | Path, title: str = "") -> Path:
    """Reliability diagram: observed frequency against mean confidence per bin, one line per setting.

    ``curves``: label -> a :meth:`ReliabilityCounts.summary` (its ``curve`` and ``ece``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.8, 4.4))
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="perfectly calibrated")
    for label, summary in curves.items():
        rows = summary["curve"]
        ax.plot([r["confidence"] for r in rows], [r["frequency"] for r in rows], marker="o", markersize=3,
                label=f"{label} (ECE {summary['ece']:.3f})")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("confidence (bin mean)")
    ax.set_ylabel("observed frequency")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fit_confidence_map(counts: ReliabilityCounts) -> tuple[list[float], list[float]]:
    """A non-decreasing piecewise-linear map raw confidence -> observed frequency, fitted on ``counts``.

    Knots: each non-empty bin's mean confidence and its frequency, pooled where a bin's frequency
    falls below its left neighbour's (pool-adjacent-violators on the bins, weighted by count), so the
    map keeps the confidence's order; flat beyond the first and last knot. Apply with
    ``np.interp(raw, x, y)``.
    """
    blocks: list[list[float]] = []  # [count, confidence_sum, correct] per pooled block
    for b in range(counts.bins):
        if counts.count[b] == 0:
            continue
        blocks.append([float(counts.count[b]), float(counts.confidence_sum[b]), float(counts.correct[b])])
        while len(blocks) > 1 and blocks[-1][2] / blocks[-1][0] < blocks[-2][2] / blocks[-2][0]:
            n, c, k = blocks.pop()
            blocks[-1] = [blocks[-1][0] + n, blocks[-1][1] + c, blocks[-1][2] + k]
    if not blocks:
        raise ValueError("fit_confidence_map: no values to fit")
    x = [c / n for n, c, _ in blocks]
    y = [k / n for n, _, k in blocks]
    if len(x) == 1:  # one pooled block: a constant map
        return [0.0, 1.0], [y[0], y[0]]
    return x, y
