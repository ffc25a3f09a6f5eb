"""Densified BEV -> what a frame publishes: the thresholded polar image, points, confidence, occupancy.

The last stage of :class:`radarsfd_core.frame_processing.FrameProcessor`, kept apart so it is one
function of arrays (no model) with every per-pixel lookup precomputed per geometry in
:mod:`radarsfd_core.radar.geometry`; timed by ``benchmarks/bench_postprocess.py`` (docs/evaluation.md).

Two forms give the same bits. The shipped model's BEV is 94-96 % exact zeros (its decoder output
is clamped to [0, 1]); where under a quarter of the pixels are above 0 and the threshold is >= 0,
only those pixels are visited: they hold every point, and a cell without one reads 0 (free), so
the cell maxima are scattered from them (:func:`geometry.occupancy_cell_max_positive`) and only
the touched cells are mapped. Any other BEV takes the dense form (every cell's pixel set gathered).

Points: every BEV pixel strictly above the point threshold (:func:`geometry.point_mask`), at the
(x, y, 0) of its polar node (:func:`geometry.polar_points_table`), in polar row-major order. The
threshold is one value, or a ramp from ``threshold`` at 0 m to ``threshold_far`` at 10.8 m
(:func:`geometry.point_threshold_rows`): each pixel is compared with its row's value.

Confidence (the published ``intensity``): the ensemble mean times one minus the normalised
ensemble spread, ``bev * (1 - spread / 0.5)`` clipped to [0, 1]. 0.5 is the largest standard
deviation values in [0, 1] can have (half the samples 0, half 1), so a pixel the K samples
agree on keeps its value and one they split on evenly gets 0. With K = 1 it is the BEV value.

Occupancy: the BEV is mapped to a probability whose 0.5 sits at the point threshold
(``0.5 * bev / thr`` below it, ``0.5 + 0.5 * (bev - thr) / (1 - thr)`` above, and at least
:data:`OCCUPIED_MIN` on every point cell) and rasterised as :func:`geometry.occupancy_from_polar`
does: every cell holding a point reads occupied (> 50), every other cell in the field of view and
range reads free-ish (<= 50), everything outside is unknown (-1). The map is non-decreasing and
computed element-wise, so the maximum over a cell's pixels commutes with it: the cell maxima are
taken on the BEV and only those are mapped, bit-identical to mapping the whole image first. With a
ramp the map differs from row to row, so each pixel is mapped with its own row's threshold first
and the cells take the maxima of the probabilities.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable, NamedTuple, Sequence

import numpy as np

from radarsfd_core.errors import BevFormatError
from radarsfd_core.radar.geometry import (
    LIDAR_AZ_BINS,
    N_RANGE,
    RANGE_MAX_M,
    OccupancyGridArray,
    OccupancyLookup,
    mask_uint8,
    occupancy_cell_max,
    occupancy_cell_max_positive,
    occupancy_grid_from_cells,
    occupancy_lookup,
    point_mask,
    point_threshold_rows,
    polar_points_table,
)

__all__ = ["OCCUPIED_MIN", "ConfidenceMap", "Postprocessed", "as_confidence_map", "confidence_from_ensemble",
           "occupancy_probability", "postprocess"]

#: occupancy probability given at least to a cell holding a point (reads as 51 %, "occupied")
OCCUPIED_MIN = 0.51
#: the largest standard deviation of values in [0, 1]
_MAX_SPREAD = 0.5
_BEV_SHAPE = (N_RANGE, LIDAR_AZ_BINS)
#: below one pixel (or cell) in this many above 0, the sparse forms are the faster ones (benchmarks/bench_postprocess.py)
_SPARSE_ONE_IN = 4


class Postprocessed(NamedTuple):
    """The published products of one BEV."""

    polar_uint8: np.ndarray  # uint8 (256, 512): 255 where bev > threshold, else 0 (what the metric scores)
    points: np.ndarray  # float32 (N, 3) x, y, z metres, sensor frame, z = 0, polar row-major order
    intensity: np.ndarray  # float32 (N,) confidence in [0, 1] of each point
    occupancy: OccupancyGridArray  # int8 [rows = y, cols = x], origin = corner of cell (0, 0)


class ConfidenceMap(NamedTuple):
    """A validated map raw confidence -> observed frequency of a lidar return near the point.

    ``x`` / ``y``: the knots of one non-decreasing map (``np.interp``). With ``range_edges_m`` (R + 1
    increasing edges from 0 m) and ``range_knots`` (R knot pairs), a point is mapped by the knots
    of the range band it lies in: where a point is says as much about whether it is right as its
    value does (near points are right more often), which one map of the value cannot show.
    """

    x: np.ndarray
    y: np.ndarray
    range_edges_m: np.ndarray | None = None
    range_knots: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    def apply(self, raw: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """float32 mapped confidence of points with raw confidence ``raw`` on polar range rows ``rows``."""
        raw = np.asarray(raw, dtype=np.float32)
        if self.range_edges_m is None:
            return np.interp(raw, self.x, self.y).astype(np.float32)
        band = _row_bands(tuple(float(e) for e in self.range_edges_m)).take(np.asarray(rows, dtype=np.int64))
        out = np.empty(raw.shape, dtype=np.float32)
        for b, (bx, by) in enumerate(self.range_knots):
            sel = np.flatnonzero(band == b)
            if sel.size:
                out[sel] = np.interp(raw.take(sel), bx, by)
        return out


def as_confidence_map(value: "ConfidenceMap | Sequence[np.ndarray] | None") -> ConfidenceMap | None:
    """A :class:`ConfidenceMap` from one, or from a plain ``(x, y)`` knot pair (None stays None)."""
    if value is None or isinstance(value, ConfidenceMap):
        return value
    x, y = value
    return ConfidenceMap(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))


@lru_cache(maxsize=8)
def _row_bands(edges_m: tuple[float, ...]) -> np.ndarray:
    """The range band of each polar row (``linspace(0, 10.8, 256)``), for edges ``edges_m``."""
    ranges = np.linspace(0.0, RANGE_MAX_M, N_RANGE)
    return np.clip(np.searchsorted(np.asarray(edges_m), ranges, side="right") - 1, 0, len(edges_m) - 2)


def confidence_from_ensemble(bev: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """``bev * (1 - spread / 0.5)`` clipped to [0, 1], float32 (module docstring)."""
    conf = np.asarray(bev, dtype=np.float32) * (1.0 - np.asarray(spread, dtype=np.float32) / _MAX_SPREAD)
    return np.clip(conf, 0.0, 1.0).astype(np.float32, copy=False)


def occupancy_probability(bev: np.ndarray, threshold: float | np.ndarray) -> np.ndarray:
    """Map BEV values to occupancy probability with 0.5 at ``threshold`` (module docstring), float32.

    ``0.5 * bev / thr`` at or below the threshold, ``max(0.5 + 0.5 * (bev - thr) / (1 - thr),
    OCCUPIED_MIN)`` above, clipped to [0, 1]; evaluated in place, the upper branch only on the
    (few) values above the threshold. ``threshold`` may be an array that broadcasts against
    ``bev`` (a per-row ramp, or one value per pixel): each value is then mapped with its own.
    """
    bev = np.asarray(bev, dtype=np.float32)
    if np.ndim(threshold) > 0:
        return _occupancy_probability_per_value(bev, np.asarray(threshold, dtype=np.float32))
    prob = np.multiply(bev, 0.5)
    if threshold > 0:
        np.divide(prob, threshold, out=prob)
    else:
        prob.fill(0.0)
    above = np.flatnonzero(bev > threshold)
    high = np.subtract(bev.reshape(-1).take(above), threshold)
    np.multiply(high, 0.5, out=high)
    np.divide(high, 1.0 - threshold, out=high)
    np.add(high, 0.5, out=high)
    np.maximum(high, OCCUPIED_MIN, out=high)
    prob.reshape(-1)[above] = high
    return np.clip(prob, 0.0, 1.0, out=prob)


def _occupancy_probability_per_value(bev: np.ndarray, threshold: np.ndarray) -> np.ndarray:
    """:func:`occupancy_probability` with a threshold array broadcast against ``bev``."""
    thr = np.broadcast_to(threshold, bev.shape)
    safe = np.where(thr > 0, thr, np.float32(1.0))
    low = np.where(thr > 0, np.float32(0.5) * bev / safe, np.float32(0.0))
    high = np.maximum(np.float32(0.5) + np.float32(0.5) * (bev - thr) / (np.float32(1.0) - thr),
                      np.float32(OCCUPIED_MIN))
    prob = np.where(bev > thr, high, low).astype(np.float32, copy=False)
    return np.clip(prob, 0.0, 1.0, out=prob)


def postprocess(
    bev: np.ndarray,
    spread: np.ndarray,
    threshold: float,
    resolution_m: float,
    extent_m: float,
    field_of_view_deg: float,
    confidence_map: ConfidenceMap | tuple[np.ndarray, np.ndarray] | None = None,
    threshold_far: float | None = None,
) -> Postprocessed:
    """Threshold, points, confidence and occupancy of one float32 BEV ``(256, 512)`` and its spread.

    ``threshold_far``: the threshold at 10.8 m of a ramp that starts at ``threshold`` at 0 m
    (:func:`geometry.point_threshold_rows`); None is the constant ``threshold``.

    ``confidence_map``: the model's validated map from the raw confidence to the observed frequency
    of a lidar return within 0.1 m (``PipelineConfig.confidence_map_for``: a :class:`ConfidenceMap`,
    per range band where the model carries bands; a plain ``(x, y)`` knot pair is one map). None
    publishes the raw confidence.

    Raises BevFormatError on a wrong shape or non-finite values (a broken model output), naming them.
    """
    bev = np.asarray(bev, dtype=np.float32)
    spread = np.asarray(spread, dtype=np.float32)
    if bev.shape != _BEV_SHAPE or spread.shape != _BEV_SHAPE:
        raise BevFormatError(f"bev / spread: expected shape {_BEV_SHAPE}, got {bev.shape} / {spread.shape}")
    if not np.isfinite(bev).all():
        raise BevFormatError(f"bev: the model returned {int((~np.isfinite(bev)).sum())} NaN or infinite values")
    lookup = occupancy_lookup(N_RANGE, LIDAR_AZ_BINS, resolution_m, extent_m, field_of_view_deg)
    flat_bev = bev.reshape(-1)
    rows = point_threshold_rows(threshold, threshold_far)
    if not isinstance(rows, float):
        polar, flat, occupancy = _threshold_ramp(bev, rows, lookup)
        return _published(polar, flat, bev, spread, confidence_map, occupancy)
    positive = _positive_pixels(flat_bev) if threshold >= 0 else None
    if positive is not None:
        # a threshold >= 0 keeps no pixel <= 0, and a cell without a positive pixel reads 0
        flat = positive[point_mask(flat_bev.take(positive), threshold)]
        polar = np.zeros(_BEV_SHAPE, dtype=np.uint8)
        polar.reshape(-1)[flat] = 255
        cell_max = occupancy_cell_max_positive(flat_bev, positive, lookup)
    else:
        mask = point_mask(bev, threshold)
        polar = mask_uint8(mask)
        flat = np.flatnonzero(mask)  # polar row-major order (nonzero is several times faster on bool than on uint8)
        cell_max = occupancy_cell_max(bev, lookup)
    return _published(polar, flat, bev, spread, confidence_map, _occupancy(cell_max, threshold, lookup))


def _published(polar: np.ndarray, flat: np.ndarray, bev: np.ndarray, spread: np.ndarray,
               confidence_map: ConfidenceMap | tuple[np.ndarray, np.ndarray] | None,
               occupancy: OccupancyGridArray) -> Postprocessed:
    """Points and intensity of the point pixels ``flat`` (polar row-major), with the polar image and grid."""
    points = polar_points_table(N_RANGE, LIDAR_AZ_BINS).take(flat, axis=0)
    point_spread = spread.reshape(-1).take(flat)
    if not np.isfinite(point_spread).all():
        raise BevFormatError("spread: the model returned NaN or infinite values at point pixels")
    intensity = confidence_from_ensemble(bev.reshape(-1).take(flat), point_spread)
    if confidence_map is not None:
        intensity = as_confidence_map(confidence_map).apply(intensity, flat // LIDAR_AZ_BINS)
    return Postprocessed(polar, points, intensity, occupancy)


def _threshold_ramp(bev: np.ndarray, rows: np.ndarray, lookup: OccupancyLookup
                    ) -> tuple[np.ndarray, np.ndarray, OccupancyGridArray]:
    """Polar image, point pixels and grid of a per-row threshold ``rows`` ``(256, 1)`` (thresholds >= 0).

    Each pixel is mapped to a probability with its own row's threshold before the cells take
    their maxima (the per-row maps differ, so the maximum no longer commutes with the map). Where
    few pixels are above 0 only those are visited: a pixel <= 0 is no point and maps to 0, as
    every cell without a positive pixel reads.
    """
    flat_bev = bev.reshape(-1)
    positive = _positive_pixels(flat_bev)
    polar = np.zeros(_BEV_SHAPE, dtype=np.uint8)
    if positive is not None:
        values = flat_bev.take(positive)
        pixel_thr = rows.reshape(-1).take(positive // LIDAR_AZ_BINS)
        flat = positive[point_mask(values, pixel_thr)]
        prob = np.zeros(flat_bev.size, dtype=np.float32)
        prob[positive] = occupancy_probability(values, pixel_thr)
        grid = _grid_from_cells(occupancy_cell_max_positive(prob, positive, lookup), lookup)
    else:
        mask = point_mask(bev, rows)
        flat = np.flatnonzero(mask)
        grid = occupancy_grid_from_cells(occupancy_cell_max(occupancy_probability(bev, rows), lookup), lookup)
    polar.reshape(-1)[flat] = 255
    return polar, flat, grid


def _positive_pixels(flat_bev: np.ndarray) -> np.ndarray | None:
    """Flat indices of the pixels above 0 when they are few (under 1 in :data:`_SPARSE_ONE_IN`), else None."""
    above = flat_bev > 0
    if np.count_nonzero(above) * _SPARSE_ONE_IN >= flat_bev.size:
        return None
    return np.flatnonzero(above)


def _occupancy(cell_max: np.ndarray, threshold: float, lookup: OccupancyLookup) -> OccupancyGridArray:
    """The grid from the visible cells' maxima; with a threshold >= 0 a cell whose maximum is <= 0
    reads 0, so where few cells are above 0 only those are mapped and scattered."""
    return _grid_from_cells(cell_max, lookup, lambda values: occupancy_probability(values, threshold),
                            sparse=threshold >= 0)


def _grid_from_cells(cell_values: np.ndarray, lookup: OccupancyLookup,
                     to_probability: Callable[[np.ndarray], np.ndarray] = lambda values: values,
                     sparse: bool = True) -> OccupancyGridArray:
    """The grid from one value per visible cell, mapped by ``to_probability`` (a map that sends
    values <= 0 to 0); with ``sparse``, where few cells are above 0 only those are mapped and
    scattered, the others reading 0 (free)."""
    if sparse:
        touched = np.flatnonzero(cell_values > 0)
        if touched.size * _SPARSE_ONE_IN < cell_values.size:
            return occupancy_grid_from_cells(to_probability(cell_values.take(touched)), lookup, touched)
    return occupancy_grid_from_cells(to_probability(cell_values), lookup)
