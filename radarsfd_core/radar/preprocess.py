"""ADC cube -> polar radar BEV, identical to the RadarHD dataset's ``R_*.png`` images.

Stages (RadarHD ``create_dataset/create_dataset_all_radar_lidar.py``, ``fft_2d`` ->
``threshold`` -> ``create_image_polar``), each a function here:

1. :func:`select_virtual_array` one chirp per azimuth TX (TX0, TX2) of loop 0 -> 8 virtual
   elements ``[TX0 rx0..3, TX2 rx0..3]`` (RadarHD takes ``frame[0]`` and ``frame[2]`` of the
   first three chirps, i.e. loop 0).
2. :func:`range_fft` ``samples_per_chirp``-point FFT over fast time, no window.
3. :func:`angle_fft` 64-point FFT over the virtual elements, fftshift, magnitude.
4. :func:`light_threshold` drop the first 6 range bins, keep cells >= 0.05 x frame maximum.
5. :func:`bin_to_polar` 10 log10, min-max normalise over the kept cells that fall in the image
   (range <= 10.8 m, |az| <= 70 deg), bin each (range, sin az) cell onto the 256 x 64 polar grid
   with "first grid index >= value", max where several cells share a pixel, x 255, floor.

Conventions:

- Heatmaps here are ``(range, azimuth)``, columns ordered by *increasing* ``sin(az)`` (column 0
  = -1, the right), the same left-right order as the BEV; RadarHD's own array is transposed
  with ``sin(az) = -2 * linspace(-0.5, 0.5, 64)`` (decreasing). The values are RadarHD's, bit for
  bit, only reversed. With the phase model of :mod:`radarsfd_core.sim.point_targets` a target at
  +y (left) lands at BEV column > 32.
- Range axis: ``linspace(0, config.range_axis_max_m, n)`` when set (RadarHD: 21.59 m), else
  the physical bin centres ``k * range_resolution_m``.
- Polar BEV: rows ``linspace(0, 10.8, 256)`` m, columns ``linspace(-90, 90, 64)`` deg, uint8.
- The binning is a precomputed index table per config (:func:`polar_binning`, cached), so a
  frame costs two small FFTs and a gather.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np
import scipy.fft

from radarsfd_core.radar.adc import validate_cube
from radarsfd_core.errors import AdcFormatError, ConfigError
from radarsfd_core.radar.geometry import AZIMUTH_LIMIT_DEG, N_RANGE, RADAR_AZ_BINS, RANGE_MAX_M, polar_axes
from radarsfd_core.radar.config import RadarConfig

__all__ = [
    "ANGLE_FFT_SIZE",
    "AZIMUTH_LIMIT_DEG",
    "LIGHT_THRESHOLD",
    "SKIP_RANGE_BINS",
    "PolarBinning",
    "angle_fft",
    "bin_to_polar",
    "heatmap_axes",
    "light_threshold",
    "log_normalise",
    "polar_binning",
    "radar_bev",
    "radar_bev_float",
    "range_azimuth_magnitude",
    "range_fft",
    "select_virtual_array",
    "select_virtual_arrays",
]

#: angle FFT length over the 8 virtual elements (zero-padded)
ANGLE_FFT_SIZE = 64
#: range bins next to DC dropped before thresholding (TX-RX leakage)
SKIP_RANGE_BINS = 6
#: default light threshold: keep cells >= this fraction of the frame maximum
LIGHT_THRESHOLD = 0.05
#: element spacing the angle FFT assumes, wavelengths
_ELEMENT_SPACING_WL = 0.5
#: smallest magnitude fed to log10 (threshold 0 keeps exact zeros)
_MAGNITUDE_FLOOR = float(np.finfo(np.float32).tiny)


def heatmap_axes(config: RadarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Range (m) of each heatmap row and sin(azimuth) of each column (increasing)."""
    n = config.samples_per_chirp
    if config.range_axis_max_m is not None:
        ranges = np.linspace(0.0, config.range_axis_max_m, n)
    else:
        ranges = np.arange(n) * config.range_resolution_m
    sin_az = (-2.0 * np.linspace(-0.5, 0.5, ANGLE_FFT_SIZE))[::-1]  # RadarHD's values, reversed
    return ranges, sin_az


def _check_azimuth_line(config: RadarConfig) -> None:
    """The angle FFT needs the virtual elements on one lambda/2 line, in increasing order."""
    positions = np.asarray(config.virtual_azimuth_positions_wl)
    steps = np.diff(positions)
    elevations = {config.tx_positions_wl[t][1] for t in config.azimuth_tx} | {p[1] for p in config.rx_positions_wl}
    if len(positions) > 1 and not np.allclose(steps, _ELEMENT_SPACING_WL) or len(elevations) != 1:
        raise ConfigError(
            f"azimuth_tx: virtual elements at {positions.tolist()} wl (elevations {sorted(elevations)}) "
            f"do not form one uniform {_ELEMENT_SPACING_WL} wl line"
        )


def select_virtual_arrays(cube: np.ndarray, config: RadarConfig, loops: Sequence[int]) -> np.ndarray:
    """``(len(loops), num_virtual_azimuth, samples)``: each loop's chirp of each azimuth TX, TX-major."""
    _check_azimuth_line(config)
    chirps = [[config.chirp_index(tx, loop) for tx in config.azimuth_tx] for loop in loops]
    return cube[np.asarray(chirps, dtype=np.intp)].reshape(len(chirps), config.num_virtual_azimuth, cube.shape[-1])


def select_virtual_array(cube: np.ndarray, config: RadarConfig, loop: int = 0) -> np.ndarray:
    """``(num_virtual_azimuth, samples)`` of one loop (RadarHD: loop 0), on top of :func:`select_virtual_arrays`."""
    return select_virtual_arrays(cube, config, [loop])[0]  # [8, S]


def range_fft(virtual: np.ndarray) -> np.ndarray:
    """Range spectrum of each element: un-windowed FFT over fast time (last axis)."""
    return scipy.fft.fft(virtual, axis=-1, workers=1)


def angle_fft(range_profiles: np.ndarray) -> np.ndarray:
    """Complex ``(..., range, 64)`` range-azimuth map from ``(..., elements, range)``, columns by increasing sin(az).

    The zero-padded FFT over elements with fftshift gives RadarHD's decreasing-sin order;
    reversing it puts the right (sin = -1) at column 0.
    """
    spectrum = scipy.fft.fft(range_profiles, n=ANGLE_FFT_SIZE, axis=-2, workers=1)  # [..., 64, R]
    spectrum = np.fft.fftshift(spectrum, axes=-2)[..., ::-1, :]
    return np.swapaxes(spectrum, -1, -2)  # [..., R, 64]


def _magnitude64(cube: np.ndarray, config: RadarConfig) -> np.ndarray:
    """Stages 1-3 in double precision, as RadarHD ran them (complex64 frames, float64 FFTs)."""
    cube = validate_cube(cube, config, check_finite=False)
    virtual = select_virtual_array(cube, config)  # [8, S]
    if not np.all(np.isfinite(virtual)):
        raise AdcFormatError("cube: the azimuth chirps contain NaN or infinite values")
    return np.abs(angle_fft(range_fft(virtual.astype(np.complex128))))  # [S, 64]


def range_azimuth_magnitude(cube: np.ndarray, config: RadarConfig) -> np.ndarray:
    """Un-thresholded float32 ``(range_bins, 64)`` magnitude heatmap; axes from :func:`heatmap_axes`."""
    return _magnitude64(cube, config).astype(np.float32)


def light_threshold(magnitude: np.ndarray, threshold: float = LIGHT_THRESHOLD) -> np.ndarray:
    """Boolean mask of kept cells: range bin >= 6 and magnitude >= threshold x max (over bins >= 6)."""
    if not (np.isfinite(threshold) and 0.0 <= threshold <= 1.0):
        raise ConfigError(f"threshold: expected a fraction in [0, 1], got {threshold!r}")
    keep = np.zeros(magnitude.shape, dtype=bool)
    body = magnitude[SKIP_RANGE_BINS:]
    if body.size:
        keep[SKIP_RANGE_BINS:] = body >= threshold * body.max()
    return keep


class PolarBinning(NamedTuple):
    """Precomputed heatmap-cell -> BEV-pixel map, sorted by pixel for a grouped max.

    ``source``: flat heatmap index of each in-image cell; ``target``: flat BEV index;
    ``starts``: first position of each distinct ``target``; ``pixels``: those targets.
    """

    source: np.ndarray
    target: np.ndarray
    starts: np.ndarray
    pixels: np.ndarray


@lru_cache(maxsize=16)
def _polar_binning(n_range: int, range_axis_max_m: float | None, range_resolution_m: float) -> PolarBinning:
    """Build the table the way RadarHD computes each cell's polar coordinates (float64)."""
    if range_axis_max_m is not None:
        range_d = np.linspace(0.0, range_axis_max_m, n_range)
    else:
        range_d = np.arange(n_range) * range_resolution_m
    sin_az = (-2.0 * np.linspace(-0.5, 0.5, ANGLE_FFT_SIZE))[::-1]  # heatmap column order
    cos_az = np.sqrt(1.0 - sin_az**2)
    x = range_d[:, None] * cos_az[None, :]  # [R, 64]
    y = range_d[:, None] * sin_az[None, :]
    r = np.sqrt(x**2 + y**2)
    az_deg = np.rad2deg(np.arctan2(y, x))
    inside = (r > 0) & (r <= RANGE_MAX_M) & (np.abs(az_deg) <= AZIMUTH_LIMIT_DEG)
    r_grid, az_grid = polar_axes(N_RANGE, RADAR_AZ_BINS)
    rows = np.searchsorted(r_grid, r[inside], side="left")
    cols = np.searchsorted(np.rad2deg(az_grid), az_deg[inside], side="left")
    source = np.flatnonzero(inside)
    target = rows * RADAR_AZ_BINS + cols
    order = np.argsort(target, kind="stable")
    source, target = source[order], target[order]
    pixels, starts = np.unique(target, return_index=True)
    for arr in (source, target, starts, pixels):
        arr.setflags(write=False)
    return PolarBinning(source, target, starts, pixels)


def polar_binning(config: RadarConfig) -> PolarBinning:
    """Cached binning table for ``config``'s heatmap (depends only on its range axis)."""
    return _polar_binning(config.samples_per_chirp, config.range_axis_max_m, config.range_resolution_m)


def log_normalise(magnitude: np.ndarray) -> np.ndarray:
    """10 log10, then min-max to 0..1 over the given cells (all equal -> 1, so a lone cell shows)."""
    db = 10.0 * np.log10(np.maximum(magnitude.astype(np.float64), _MAGNITUDE_FLOOR))
    if db.size == 0:
        return db
    lo, hi = db.min(), db.max()
    if hi <= lo:
        return np.ones_like(db)
    return (db - lo) / (hi - lo)


def bin_to_polar(values: np.ndarray, config: RadarConfig, mask: np.ndarray | None = None) -> np.ndarray:
    """Max-bin heatmap ``values`` (``(range, 64)``, >= 0) of cells in ``mask`` onto the float64 256 x 64 BEV."""
    table = polar_binning(config)
    flat = np.zeros(values.size, dtype=np.float64)
    if mask is None:
        flat[:] = values.reshape(-1)
    else:
        flat[mask.reshape(-1)] = values.reshape(-1)[mask.reshape(-1)]
    bev = np.zeros(N_RANGE * RADAR_AZ_BINS, dtype=np.float64)
    if table.source.size:
        bev[table.pixels] = np.maximum.reduceat(flat[table.source], table.starts)
    return bev.reshape(N_RANGE, RADAR_AZ_BINS)


def _bev_values(cube: np.ndarray, config: RadarConfig, threshold: float) -> np.ndarray:
    """Stages 1-5 without quantisation: float64 BEV in 0..1."""
    magnitude = _magnitude64(cube, config)  # [R, 64]
    keep = light_threshold(magnitude, threshold)
    table = polar_binning(config)
    kept_in_image = np.zeros(magnitude.size, dtype=bool)
    kept_in_image[table.source] = True
    kept_in_image &= keep.reshape(-1)
    if not kept_in_image.any() or magnitude[SKIP_RANGE_BINS:].max() <= 0:
        return np.zeros((N_RANGE, RADAR_AZ_BINS))  # nothing kept, or an all-zero frame
    normalised = np.zeros(magnitude.size)
    normalised[kept_in_image] = log_normalise(magnitude.reshape(-1)[kept_in_image])
    return bin_to_polar(normalised.reshape(magnitude.shape), config, kept_in_image.reshape(magnitude.shape))


def radar_bev(cube: np.ndarray, config: RadarConfig, threshold: float = LIGHT_THRESHOLD) -> np.ndarray:
    """uint8 ``(256, 64)`` polar radar BEV of one frame, as RadarHD wrote its ``R_*.png``.

    ``threshold`` is the light threshold as a fraction of the frame maximum (0 keeps all cells).
    """
    return (_bev_values(cube, config, threshold) * 255.0).astype(np.uint8)


def radar_bev_float(cube: np.ndarray, config: RadarConfig, threshold: float = LIGHT_THRESHOLD) -> np.ndarray:
    """float32 0..1 BEV for the model: :func:`radar_bev` / 255, because training read quantised PNGs."""
    return radar_bev(cube, config, threshold).astype(np.float32) / np.float32(255.0)
