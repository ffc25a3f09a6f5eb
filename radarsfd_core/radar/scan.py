"""Densified polar image -> a planar laser scan: the nearest return of each bearing.

Why: 2-D SLAM and localisation (slam_toolbox, cartographer 2-D, AMCL) take a
``sensor_msgs/LaserScan``, one range per bearing, not a point cloud. The densified polar BEV
already is one column per bearing, so a scan is the first point pixel of each column, outward.

Conventions (``sensor_msgs/LaserScan`` and REP-117):

- Bearings are the polar grid's columns (``geometry.polar_axes``: ``linspace(-90, 90, 512)``
  deg, column 0 on the right, counter-clockwise as REP-103), limited to the columns with
  ``|azimuth| <= field_of_view_deg / 2``: outside the radar's field of view nothing is measured,
  and a bearing there would read "no return" (free) where the radar never looked.
- Ranges: the row of the nearest point pixel (rows ``linspace(0, 10.8, 256)`` m) with a range in
  ``[range_min, range_max]``. ``range_min`` is the first range the radar keeps
  (:func:`first_kept_range_m`: preprocessing drops the bins next to DC, TX-RX leakage), so pixels
  nearer than it are not returns; ``range_max`` is the image's reach, 10.8 m.
- A bearing without a return is ``+inf`` ("nothing within range_max", REP-117), intensity 0.
- Intensity: the return's published confidence, the ``intensity`` of the same pixel's point in
  ``radarsfd/points`` (points come in polar row-major order, ``np.flatnonzero(polar_uint8)``).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import BevFormatError, ConfigError
from radarsfd_core.radar.config import RadarConfig
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE, RANGE_MAX_M, polar_axes
from radarsfd_core.radar.preprocess import SKIP_RANGE_BINS, heatmap_axes

__all__ = ["ScanArray", "first_kept_range_m", "scan_from_polar"]

_POLAR_SHAPE = (N_RANGE, LIDAR_AZ_BINS)
#: slack on the field-of-view edge, degrees: a column exactly on +-fov/2 (float rounding) stays in
_FOV_EPS_DEG = 1e-6
#: slack on the range interval, metres: a row exactly on range_min / range_max stays in
_RANGE_EPS_M = 1e-9


class ScanArray(NamedTuple):
    """One planar scan, ready for ``sensor_msgs/LaserScan`` (radians, metres)."""

    angle_min: float  # bearing of ranges[0], rad (REP-103: 0 ahead, counter-clockwise positive)
    angle_max: float  # bearing of ranges[-1], rad
    angle_increment: float  # rad between consecutive bearings
    range_min: float  # m: nearer pixels are not returns
    range_max: float  # m: the image's reach
    ranges: np.ndarray  # float32 (n,): nearest return per bearing, +inf where none
    intensities: np.ndarray  # float32 (n,): that return's confidence, 0 where none


def first_kept_range_m(config: RadarConfig) -> float:
    """The range of the first heatmap bin preprocessing keeps: the scan's ``range_min``.

    Bin ``SKIP_RANGE_BINS`` on the preprocessing's own range axis (``preprocess.heatmap_axes``:
    ``k * range_resolution_m``, or ``linspace(0, range_axis_max_m, n)`` where the config sets that
    axis, as RadarHD's does), so the scan starts where the radar's input to the model starts.
    """
    ranges, _ = heatmap_axes(config)
    if len(ranges) <= SKIP_RANGE_BINS:
        raise ConfigError(
            f"samples_per_chirp: {config.samples_per_chirp} range bins leave none after the first "
            f"{SKIP_RANGE_BINS} preprocessing drops"
        )
    return float(ranges[SKIP_RANGE_BINS])


class _ScanGeometry(NamedTuple):
    """Per (field of view, range interval) tables, shared read-only by every frame."""

    col_lo: int  # first kept column
    n_beams: int  # kept columns
    row_lo: int  # first row in [range_min, range_max]
    row_hi: int  # last row in it
    row_range_m: np.ndarray  # float32 (256,): range of each row
    beam_index: np.ndarray  # intp arange(n_beams)
    angle_min: float
    angle_max: float
    angle_increment: float


@lru_cache(maxsize=16)
def _scan_geometry(field_of_view_deg: float, range_min_m: float, range_max_m: float) -> _ScanGeometry:
    """The kept columns and rows and the angles of one setting, computed once (settings change rarely)."""
    ranges, azimuths = polar_axes(N_RANGE, LIDAR_AZ_BINS)
    kept = np.flatnonzero(np.abs(np.rad2deg(azimuths)) <= field_of_view_deg / 2.0 + _FOV_EPS_DEG)
    if kept.size == 0:
        raise ConfigError(
            f"field_of_view_deg: {field_of_view_deg} keeps no bearing of the polar grid "
            f"(columns {180.0 / (LIDAR_AZ_BINS - 1):.3f} deg apart, none at 0 deg)"
        )
    rows = np.flatnonzero((ranges >= range_min_m - _RANGE_EPS_M) & (ranges <= range_max_m + _RANGE_EPS_M))
    if rows.size == 0:
        raise ConfigError(f"range_min_m / range_max_m: [{range_min_m}, {range_max_m}] m holds no row of the polar grid")
    row_range = ranges.astype(np.float32)
    beam_index = np.arange(kept.size, dtype=np.intp)
    for table in (row_range, beam_index):
        table.setflags(write=False)
    return _ScanGeometry(
        col_lo=int(kept[0]), n_beams=int(kept.size), row_lo=int(rows[0]), row_hi=int(rows[-1]),
        row_range_m=row_range, beam_index=beam_index,
        angle_min=float(azimuths[kept[0]]), angle_max=float(azimuths[kept[-1]]),
        angle_increment=float((azimuths[-1] - azimuths[0]) / (LIDAR_AZ_BINS - 1)),
    )


def _checked_settings(field_of_view_deg: float, range_min_m: float, range_max_m: float) -> tuple[float, float, float]:
    """The settings as floats, or ConfigError naming the one that is wrong."""
    def number(name: str, value: object) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{name}: expected a finite number, got {value}")
        return float(value)

    fov = number("field_of_view_deg", field_of_view_deg)
    lo = number("range_min_m", range_min_m)
    hi = number("range_max_m", range_max_m)
    if not 0.0 < fov <= 180.0:
        raise ConfigError(f"field_of_view_deg: expected a number in (0, 180], got {fov}")
    if lo < 0.0:
        raise ConfigError(f"range_min_m: expected a range >= 0 m, got {lo}")
    if hi > RANGE_MAX_M + _RANGE_EPS_M:
        raise ConfigError(f"range_max_m: the polar image reaches {RANGE_MAX_M} m, got {hi}")
    if lo >= hi:
        raise ConfigError(f"range_min_m / range_max_m: need range_min_m < range_max_m, got {lo} >= {hi}")
    return fov, lo, hi


def scan_from_polar(
    polar_uint8: np.ndarray,
    intensity: np.ndarray,
    field_of_view_deg: float,
    range_min_m: float,
    range_max_m: float = RANGE_MAX_M,
) -> ScanArray:
    """The nearest return of each bearing of a thresholded polar image ``(256, 512)``, nonzero = point.

    ``intensity``: one value per point pixel in polar row-major order (``FrameResult.intensity``),
    so a return carries its point's published confidence. Bearings within +-``field_of_view_deg``/2;
    returns within [``range_min_m``, ``range_max_m``]; the module docstring says why.

    Raises BevFormatError on a wrong image shape or dtype or an intensity array that does not
    match the point pixels, ConfigError on a field of view outside (0, 180] or a bad range interval.
    """
    fov, lo, hi = _checked_settings(field_of_view_deg, range_min_m, range_max_m)
    polar = np.asarray(polar_uint8)
    if polar.shape != _POLAR_SHAPE:
        raise BevFormatError(f"polar_uint8: expected shape {_POLAR_SHAPE}, got {polar.shape}")
    if polar.dtype.kind not in "biu":
        raise BevFormatError(f"polar_uint8: expected a uint8 (or bool) point image, got dtype {polar.dtype}")
    values = np.asarray(intensity)
    flat = np.flatnonzero(polar)  # every point pixel, in the order of the points and their intensities
    if values.ndim != 1 or values.shape[0] != flat.size:
        raise BevFormatError(
            f"intensity: expected one value per point pixel ({flat.size}, polar row-major), got shape {values.shape}"
        )
    geo = _scan_geometry(fov, lo, hi)
    # rows run outward, so a column's first point pixel in the row interval is its nearest return;
    # argmax of the bool block finds it for every bearing at once (a flat cost, however dense the image)
    block = polar[geo.row_lo:geo.row_hi + 1, geo.col_lo:geo.col_lo + geo.n_beams] != 0
    first_row = block.argmax(axis=0)
    beams = np.flatnonzero(block[first_row, geo.beam_index])  # argmax is 0 on an empty column too
    rows = geo.row_lo + first_row[beams]
    point = np.searchsorted(flat, rows * LIDAR_AZ_BINS + geo.col_lo + beams)  # its rank among the points
    ranges = np.full(geo.n_beams, np.inf, dtype=np.float32)
    intensities = np.zeros(geo.n_beams, dtype=np.float32)
    ranges[beams] = geo.row_range_m[rows]
    intensities[beams] = values[point]
    return ScanArray(geo.angle_min, geo.angle_max, geo.angle_increment, lo, hi, ranges, intensities)
