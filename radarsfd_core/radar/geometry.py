"""Polar BEV <-> cartesian geometry, BEV -> points, points -> occupancy.

Conventions (the RadarHD dataset's, measured on its PNGs):

- A polar BEV image has rows = range, ``linspace(0, 10.8, 256)`` metres, and columns =
  azimuth, ``linspace(-90, 90, W)`` degrees; column 0 is -90 deg, i.e. the right-hand
  side (y < 0) in REP-103 (x forward, y left). Radar BEVs have W = 64, lidar BEVs W = 512.
- Binning a continuous value onto a grid takes "the first grid index whose value is >=
  the value" (``np.searchsorted(grid, v, side="left")``), exactly as RadarHD does; this is
  not nearest-neighbour binning, and it is what makes our images pixel-identical to theirs.
- The evaluation raster is cartesian 256 x 512: rows x = ``linspace(0, 10.8, 256)``,
  columns y = ``linspace(-10.8, 10.8, 512)``.
- Occupancy grids follow ``nav_msgs/OccupancyGrid``: row-major ``[row = y, col = x]``; cell
  (0, 0) is the one at the origin (smallest x, smallest y: the bottom-left cell in RViz);
  columns advance along +x, rows along +y; -1 = unknown, 0..100 = occupancy probability.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import BevFormatError

__all__ = [
    "AZIMUTH_LIMIT_DEG",
    "CART_X_BINS",
    "CART_Y_BINS",
    "EVAL_PIXEL_THRESHOLD",
    "LIDAR_AZ_BINS",
    "N_RANGE",
    "RADAR_AZ_BINS",
    "RANGE_MAX_M",
    "OccupancyGridArray",
    "OccupancyLookup",
    "cartesian_axes",
    "cartesian_image_to_points",
    "check_polar_image",
    "mask_uint8",
    "grouped_max",
    "occupancy_cell_max",
    "occupancy_cell_max_positive",
    "occupancy_from_polar",
    "occupancy_grid_from_cells",
    "occupancy_lookup",
    "polar_axes",
    "polar_image_to_points",
    "polar_points_table",
    "polar_uint8",
    "polar_to_cartesian_image",
    "point_mask",
    "point_threshold_rows",
    "points_to_polar_image",
]

RANGE_MAX_M = 10.8
N_RANGE = 256
RADAR_AZ_BINS = 64
LIDAR_AZ_BINS = 512
CART_X_BINS = 256
CART_Y_BINS = 512
#: RadarHD evaluation turns every cartesian pixel above this value (of 255) into a point.
EVAL_PIXEL_THRESHOLD = 1
#: RadarHD keeps only |azimuth| <= 70 deg in its radar images: the radar's field of view is 140 deg
AZIMUTH_LIMIT_DEG = 70.0


def polar_axes(n_range: int = N_RANGE, n_az: int = LIDAR_AZ_BINS) -> tuple[np.ndarray, np.ndarray]:
    """Range (m) and azimuth (rad) of each row / column of a polar BEV image."""
    ranges = np.linspace(0.0, RANGE_MAX_M, n_range)
    azimuths = np.deg2rad(np.linspace(-90.0, 90.0, n_az))
    return ranges, azimuths


def cartesian_axes() -> tuple[np.ndarray, np.ndarray]:
    """x (rows) and y (columns) of the RadarHD evaluation raster, metres."""
    return np.linspace(0.0, RANGE_MAX_M, CART_X_BINS), np.linspace(-RANGE_MAX_M, RANGE_MAX_M, CART_Y_BINS)


def point_threshold_rows(near: float, far: float | None, n_range: int = N_RANGE) -> float | np.ndarray:
    """The point threshold of each polar row: ``near`` at 0 m rising linearly to ``far`` at 10.8 m.

    Why: the scored raster is cartesian, so a far polar pixel covers more of it than a near one,
    and the model's range uncertainty grows with range; a threshold that rises with range keeps
    near returns and drops far guesses. ``far`` None (or equal to ``near``) is the constant
    threshold, returned as the float itself so the comparison is the scalar one; otherwise a
    float32 ``(n_range, 1)`` column that broadcasts over a BEV or a batch of them.
    """
    if far is None or float(far) == float(near):
        return float(near)
    frac = np.linspace(0.0, 1.0, n_range, dtype=np.float64)[:, None]
    return (float(near) + (float(far) - float(near)) * frac).astype(np.float32)


def point_mask(bev: np.ndarray, threshold: float | np.ndarray) -> np.ndarray:
    """The one thresholding rule of a predicted BEV: True where ``bev > threshold`` (bool, any shape).

    ``threshold``: a float, or :func:`point_threshold_rows`'s per-row column. Its True pixels are
    the published points, and :func:`polar_uint8` is its image form.
    """
    return np.asarray(bev) > threshold


def polar_uint8(bev: np.ndarray, threshold: float | np.ndarray) -> np.ndarray:
    """uint8 255 where :func:`point_mask` holds (``bev > threshold``), else 0.

    This image is what the RadarHD protocol scores and what the published points are made of;
    any shape (a single BEV or a batch) is kept.
    """
    return mask_uint8(point_mask(bev, threshold))


def mask_uint8(mask: np.ndarray) -> np.ndarray:
    """A bool mask as the uint8 image RadarHD scores: 255 where True, else 0."""
    return np.multiply(np.asarray(mask, dtype=bool).view(np.uint8), np.uint8(255), dtype=np.uint8)


@lru_cache(maxsize=4)
def polar_points_table(n_range: int = N_RANGE, n_az: int = LIDAR_AZ_BINS) -> np.ndarray:
    """(x, y, 0) of every polar pixel's node, ``(n_range * n_az, 3)`` float32 in row-major polar order.

    Computed once (float64, then rounded to float32), so a frame's points are one gather of
    the flat indices of its point pixels. Read-only: it is shared by every caller.
    """
    ranges, azimuths = polar_axes(n_range, n_az)
    r, a = np.meshgrid(ranges, azimuths, indexing="ij")
    table = np.zeros((n_range * n_az, 3), dtype=np.float32)
    table[:, 0] = (r * np.cos(a)).ravel()
    table[:, 1] = (r * np.sin(a)).ravel()
    table.setflags(write=False)
    return table


def check_polar_image(img: np.ndarray, name: str = "img", n_az: int | None = None) -> np.ndarray:
    """Validate a 2-D polar BEV (uint8 or finite float) and return it as an array."""
    arr = np.asarray(img)
    if arr.ndim != 2 or arr.shape[0] != N_RANGE:
        raise BevFormatError(f"{name}: expected a ({N_RANGE}, W) polar image, got shape {arr.shape}")
    if n_az is not None and arr.shape[1] != n_az:
        raise BevFormatError(f"{name}: expected {n_az} azimuth columns, got {arr.shape[1]}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise BevFormatError(f"{name}: contains NaN or infinite values")
    if arr.dtype.kind not in "uif":
        raise BevFormatError(f"{name}: expected a numeric image, got dtype {arr.dtype}")
    return arr


@lru_cache(maxsize=8)
def polar_to_cartesian_index(n_range: int = N_RANGE, n_az: int = LIDAR_AZ_BINS) -> np.ndarray:
    """The flat index of the evaluation raster's cell that each polar pixel lands in (row-major polar
    order), computed once and read-only: every caller shares it."""
    ranges, azimuths = polar_axes(n_range, n_az)
    r, a = np.meshgrid(ranges, azimuths, indexing="ij")
    x, y = r * np.cos(a), r * np.sin(a)
    xs, ys = cartesian_axes()
    xi = np.clip(np.searchsorted(xs, x.ravel(), side="left"), 0, CART_X_BINS - 1)
    yi = np.clip(np.searchsorted(ys, y.ravel(), side="left"), 0, CART_Y_BINS - 1)
    index = xi * CART_Y_BINS + yi
    index.setflags(write=False)
    return index


def polar_to_cartesian_image(img_polar: np.ndarray) -> np.ndarray:
    """RadarHD's evaluation raster: polar image -> cartesian 256 x 512 image.

    Every non-zero polar pixel is written to the cartesian cell found by first-index-``>=``
    binning of its (x, y), in row-major polar order; where several land in one cell the
    last write wins (numpy fancy assignment keeps the last duplicate) and zero pixels never
    erase a return. Writing the zeros too (an empty polar cell overwriting a return) scores
    RadarHD's published predictions at CD 0.488 instead of the reference 0.463; this rule
    reproduces the reference to 0.001 m (see test_metrics.py).
    """
    img = check_polar_image(img_polar, "img_polar")
    flat = polar_to_cartesian_index(img.shape[0], img.shape[1])
    values = img.ravel()
    nonzero = values > 0
    cart = np.zeros(CART_X_BINS * CART_Y_BINS, dtype=img.dtype)
    cart[flat[nonzero]] = values[nonzero]
    return cart.reshape(CART_X_BINS, CART_Y_BINS)


def cartesian_image_to_points(cart: np.ndarray, threshold: float = EVAL_PIXEL_THRESHOLD) -> np.ndarray:
    """Every cartesian pixel above ``threshold`` as an (x, y) point in metres, (N, 2) float64."""
    xs, ys = cartesian_axes()
    xi, yi = np.nonzero(cart > threshold)
    return np.stack([xs[xi], ys[yi]], axis=1)


def points_to_polar_image(
    points_xy: np.ndarray,
    n_range: int = N_RANGE,
    n_az: int = LIDAR_AZ_BINS,
    values: np.ndarray | None = None,
) -> np.ndarray:
    """Rasterise 2-D points (x forward, y left, metres) onto a polar BEV, RadarHD binning.

    Points behind the sensor (x <= 0) or beyond 10.8 m are dropped, as in the RadarHD
    lidar labels. ``values`` (uint8-convertible, one per point) default to 255.
    """
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise BevFormatError(f"points_xy: expected an (N, 2) array, got shape {pts.shape}")
    if not np.all(np.isfinite(pts[:, :2])):
        raise BevFormatError("points_xy: contains NaN or infinite coordinates")
    img = np.zeros((n_range, n_az), dtype=np.uint8)
    x, y = pts[:, 0], pts[:, 1]
    r = np.hypot(x, y)
    keep = (x > 0) & (r <= RANGE_MAX_M)
    if values is None:
        vals = np.full(int(keep.sum()), 255, dtype=np.uint8)
    else:
        vals = np.clip(np.asarray(values)[keep], 0, 255).astype(np.uint8)
    ranges, azimuths = polar_axes(n_range, n_az)
    ri = np.searchsorted(ranges, r[keep], side="left")
    ai = np.searchsorted(azimuths, np.arctan2(y[keep], x[keep]), side="left")
    img[np.clip(ri, 0, n_range - 1), np.clip(ai, 0, n_az - 1)] = vals
    return img


def polar_image_to_points(
    img_polar: np.ndarray, threshold: float, return_values: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Every polar pixel above ``threshold`` as the (x, y) of its grid node, (N, 2) float32.

    This is the point cloud we publish (one point per polar cell, no cartesian
    re-quantisation); the evaluation goes through :func:`polar_to_cartesian_image`.
    """
    img = check_polar_image(img_polar, "img_polar")
    ranges, azimuths = polar_axes(img.shape[0], img.shape[1])
    ri, ai = np.nonzero(img > threshold)
    r, a = ranges[ri], azimuths[ai]
    pts = np.stack([r * np.cos(a), r * np.sin(a)], axis=1).astype(np.float32)
    if return_values:
        return pts, img[ri, ai]
    return pts


class OccupancyGridArray(NamedTuple):
    """An occupancy grid ready for ``nav_msgs/OccupancyGrid``."""

    data: np.ndarray  # int8 [rows = y, cols = x], -1 unknown, 0..100
    resolution_m: float
    origin_xy: tuple[float, float]  # metres, the corner of cell (0, 0)


def occupancy_from_polar(
    prob_polar: np.ndarray,
    resolution_m: float = 0.05,
    extent_m: float = RANGE_MAX_M,
    field_of_view_deg: float = 2 * AZIMUTH_LIMIT_DEG,
) -> OccupancyGridArray:
    """Cartesian occupancy grid from a polar occupancy-probability image (0..1).

    The grid spans x in [0, extent] and y in [-extent, extent]. A cell's probability is
    the larger of (a) the polar pixel its centre falls in and (b) the largest polar pixel
    whose node lands inside it, so thin structures at short range, where many polar
    pixels share one cell, are not lost. Cells beyond ``extent_m`` / 10.8 m range or
    outside +-``field_of_view_deg``/2 are unknown (-1); the default field of view is the
    radar's (+-:data:`AZIMUTH_LIMIT_DEG`), so cells it cannot see never read as free.
    """
    prob = check_polar_image(prob_polar, "prob_polar")
    if prob.min(initial=0.0) < 0.0 or prob.max(initial=0.0) > 1.0:
        raise BevFormatError("prob_polar: probabilities must lie in [0, 1]")
    lookup = occupancy_lookup(prob.shape[0], prob.shape[1], resolution_m, extent_m, field_of_view_deg)
    cells = occupancy_cell_max(prob.astype(np.float32, copy=False), lookup)
    return occupancy_grid_from_cells(cells, lookup)


class OccupancyLookup(NamedTuple):
    """Index tables of one (polar shape, grid) combination, computed once per geometry.

    Every cell in range and field of view has a set of polar pixels: the one under its
    centre and every pixel whose node lands inside it. Cells are grouped by the size ``k`` of
    that set (above 8 rounded up to a power of two, a short set repeating its last member);
    group ``g`` is a ``(k, n_g)`` block of flat polar indices, its cells in polar order so the
    gather streams through memory, and the blocks lie one after the other in ``members``. A
    frame's per-cell maximum is then one gather and one column-wise max per group instead of a
    per-cell loop (``np.maximum.reduceat`` spends ~10 ms on the ~70 k small groups of the
    default grid).
    """

    shape: tuple[int, int]  # (rows = y, cols = x)
    origin_xy: tuple[float, float]
    resolution_m: float
    cells: np.ndarray  # flat grid index of every visible cell, in group order
    members: np.ndarray  # intp flat polar indices, every group's (k, n_g) block raveled, groups in ``cells`` order
    group_shapes: tuple[tuple[int, int], ...]  # (k, n_g) of every group
    n_pixels: int  # pixels of the polar image the indices point into
    free_grid: np.ndarray  # int8 flat grid: 0 on every visible cell, -1 elsewhere (read-only)
    pixel_cells: np.ndarray  # (m, n_pixels) intp: the cells (positions in ``cells``) each pixel is in, len(cells) = none


def occupancy_lookup(
    n_range: int, n_az: int, resolution_m: float, extent_m: float, field_of_view_deg: float
) -> OccupancyLookup:
    """The cached :class:`OccupancyLookup` of a polar shape and grid (BevFormatError on a bad grid)."""
    if not (resolution_m > 0 and extent_m > 0 and 0 < field_of_view_deg <= 180):
        raise BevFormatError(
            f"occupancy: need resolution_m > 0, extent_m > 0, 0 < field_of_view_deg <= 180, got "
            f"{resolution_m}, {extent_m}, {field_of_view_deg}"
        )
    return _occupancy_lookup(int(n_range), int(n_az), float(resolution_m), float(extent_m), float(field_of_view_deg))


def occupancy_cell_max(values_flat: np.ndarray, lookup: OccupancyLookup) -> np.ndarray:
    """Per visible cell (``lookup.cells`` order), the largest value of its polar pixel set.

    ``values_flat`` is a polar image (or its ravel) of the lookup's size; BevFormatError otherwise.
    """
    flat = values_flat.reshape(-1)
    if flat.size != lookup.n_pixels:
        raise BevFormatError(f"occupancy: expected a polar image of {lookup.n_pixels} pixels, got {flat.size}")
    return grouped_max(flat, lookup.members, lookup.group_shapes, len(lookup.cells))


def grouped_max(values_flat: np.ndarray, members: np.ndarray, group_shapes: tuple[tuple[int, int], ...],
                n_cells: int) -> np.ndarray:
    """Per cell, the largest of ``values_flat`` at its members: the grouped tables of :class:`OccupancyLookup`.

    ``members`` holds every group's ``(k, n_g)`` block of indices raveled, groups in cell order
    (``group_shapes``); one gather, then a column-wise maximum per group. Shared by the polar ->
    grid lookup and the grid -> fused grid tables of :mod:`radarsfd_core.radar.fusion`.
    """
    gathered = values_flat[members]  # one gather for every group (fancy indexing: faster than take here)
    out = np.empty(n_cells, dtype=values_flat.dtype)
    start = pos = 0
    for k, n in group_shapes:
        rows, dst = gathered[start:start + k * n].reshape(k, n), out[pos:pos + n]
        if k == 1:
            dst[...] = rows[0]
        elif k <= 8:  # a chain of row maxima: about twice as fast as .max(axis=0) on few rows
            np.maximum(rows[0], rows[1], out=dst)
            for j in range(2, k):
                np.maximum(dst, rows[j], out=dst)
        else:
            np.max(rows, axis=0, out=dst)
        start, pos = start + k * n, pos + n
    return out



def occupancy_cell_max_positive(values_flat: np.ndarray, positive: np.ndarray, lookup: OccupancyLookup) -> np.ndarray:
    """``max(occupancy_cell_max(values_flat, lookup), 0)``, from the positive pixels alone.

    ``positive``: the flat indices of every pixel of ``values_flat`` above 0. A cell's largest
    positive member is its maximum when that is positive, and a cell without one reads 0; so
    only the positive pixels are scattered (``np.maximum.at`` through ``lookup.pixel_cells``),
    which is cheap where few are (the shipped model's BEV is 94-96 % exact zeros).
    """
    flat = values_flat.reshape(-1)
    if flat.size != lookup.n_pixels:
        raise BevFormatError(f"occupancy: expected a polar image of {lookup.n_pixels} pixels, got {flat.size}")
    out = np.zeros(len(lookup.cells) + 1, dtype=flat.dtype)  # the last slot takes the table's padding
    values = flat[positive]
    np.maximum.at(out, lookup.pixel_cells[0][positive], values)
    if len(lookup.pixel_cells) > 1:  # the pixels in several cells (a few in ten), one call per row
        several = lookup.pixel_cells[1][positive] < len(lookup.cells)
        positive, values = positive[several], values[several]
        for cells_of_pixel in lookup.pixel_cells[1:]:
            np.maximum.at(out, cells_of_pixel[positive], values)  # numpy 2.4's ufunc.at misreads a broadcast value
    return out[:-1]

def occupancy_grid_from_cells(
    prob_cells: np.ndarray, lookup: OccupancyLookup, cell_index: np.ndarray | None = None
) -> OccupancyGridArray:
    """Occupancy probabilities of the visible cells (0..1) -> the int8 grid, -1 everywhere else.

    ``cell_index``: where ``prob_cells`` gives only some visible cells, their positions in
    ``lookup.cells`` order; every other visible cell then reads 0 (free). Scattering only the
    few cells a mostly-empty BEV touches is the cheap form of the same grid.
    """
    if cell_index is None:
        data = np.full(lookup.shape[0] * lookup.shape[1], -1, dtype=np.int8)
        cells = lookup.cells
    else:
        data = lookup.free_grid.copy()
        cells = lookup.cells.take(cell_index)
    percent = np.multiply(prob_cells, 100.0, dtype=np.float32)
    data[cells] = np.rint(percent, out=percent).astype(np.int8)  # an int8 scatter is the fast one
    return OccupancyGridArray(data=data.reshape(lookup.shape), resolution_m=lookup.resolution_m,
                              origin_xy=lookup.origin_xy)


@lru_cache(maxsize=16)
def _occupancy_lookup(n_range: int, n_az: int, resolution_m: float, extent_m: float, fov_deg: float) -> OccupancyLookup:
    n_x = int(np.ceil(extent_m / resolution_m))
    n_y = 2 * n_x
    origin = (0.0, -n_x * resolution_m)
    cx = origin[0] + (np.arange(n_x) + 0.5) * resolution_m
    cy = origin[1] + (np.arange(n_y) + 0.5) * resolution_m
    gx, gy = np.meshgrid(cx, cy)  # [rows = y, cols = x]
    r = np.hypot(gx, gy)
    az = np.arctan2(gy, gx)
    inside = ((r <= min(extent_m, RANGE_MAX_M)) & (np.abs(az) <= np.deg2rad(fov_deg) / 2)).ravel()
    ranges, azimuths = polar_axes(n_range, n_az)
    # (a) the polar pixel under each cell centre
    cell_ri = np.clip(np.searchsorted(ranges, r.ravel(), side="left"), 0, n_range - 1)
    cell_ai = np.clip(np.searchsorted(azimuths, az.ravel(), side="left"), 0, n_az - 1)
    visible = np.flatnonzero(inside)
    member_cell = [visible]
    member_pixel = [(cell_ri * n_az + cell_ai)[visible]]
    # (b) the polar nodes inside each cell
    rr, aa = np.meshgrid(ranges, azimuths, indexing="ij")
    col = np.floor((rr * np.cos(aa) - origin[0]) / resolution_m).astype(np.int64).ravel()
    row = np.floor((rr * np.sin(aa) - origin[1]) / resolution_m).astype(np.int64).ravel()
    ok = np.flatnonzero((col >= 0) & (col < n_x) & (row >= 0) & (row < n_y))
    node_cell = row[ok] * n_x + col[ok]
    seen = inside[node_cell]
    member_cell.append(node_cell[seen])
    member_pixel.append(ok[seen])
    # unique (cell, pixel) pairs sorted by cell, then the cells grouped by set size
    n_pix = n_range * n_az
    pairs = np.unique(np.concatenate(member_cell) * n_pix + np.concatenate(member_pixel))
    pair_cell, pair_pixel = pairs // n_pix, pairs % n_pix
    cells, starts, counts = np.unique(pair_cell, return_index=True, return_counts=True)
    # exact set sizes up to 8 (no padding where most cells are), powers of two above
    size_class = np.where(counts <= 8, counts, 1 << np.ceil(np.log2(counts)).astype(np.int64))
    order_cells, groups = [], []
    for k in np.unique(size_class):
        sel = np.flatnonzero(size_class == k)
        sel = sel[np.argsort(pair_pixel[starts[sel]], kind="stable")]  # polar order: the gathers stream
        slots = np.minimum(np.arange(k)[:, None], counts[sel][None, :] - 1)  # (k, n_g), repeat the last member
        groups.append(np.ascontiguousarray(pair_pixel[starts[sel][None, :] + slots], dtype=np.intp))
        order_cells.append(cells[sel])
    members = np.concatenate([g.ravel() for g in groups])
    free_grid = np.where(inside, 0, -1).astype(np.int8)
    # the inverse: every pixel's cells (a pixel is in a few at most), padded with the slot len(cells)
    cells = np.concatenate(order_cells)
    slot_of_cell = np.zeros(n_x * n_y, dtype=np.intp)
    slot_of_cell[cells] = np.arange(len(cells))
    by_pixel = np.argsort(pair_pixel, kind="stable")  # pairs come sorted by cell: cells stay ascending per pixel
    pixel_sorted = pair_pixel[by_pixel]
    rank = np.arange(len(by_pixel)) - np.searchsorted(pixel_sorted, pixel_sorted, side="left")
    pixel_cells = np.full((int(rank.max(initial=0)) + 1, n_pix), len(cells), dtype=np.intp)
    pixel_cells[rank, pixel_sorted] = slot_of_cell[pair_cell[by_pixel]]
    for table in (members, free_grid, pixel_cells):
        table.setflags(write=False)
    return OccupancyLookup((n_y, n_x), origin, resolution_m, cells, members,
                           tuple((int(g.shape[0]), int(g.shape[1])) for g in groups), n_pix, free_grid, pixel_cells)
