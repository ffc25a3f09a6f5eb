"""The radar BEV the model takes, checked in one place for every entry (node, pipeline, message decoding).

A radar BEV is a polar ``(range, azimuth)`` image, ``(256, 64)`` by default: uint8 0..255 (RadarHD's
``R_*.png``, the preprocessing output) or float 0..1 (a ``32FC1`` heatmap). Anything else - another
shape, another dtype, NaN / inf, floats outside [0, 1] - is a :class:`BevFormatError` naming it,
because the model would otherwise silently densify garbage.
"""

from __future__ import annotations

import numpy as np

from radarsfd_core.errors import BevFormatError
from radarsfd_core.radar.geometry import N_RANGE, RADAR_AZ_BINS

__all__ = ["RADAR_BEV_SHAPE", "check_radar_bev"]

#: (range rows, azimuth columns) of the radar BEV the model takes
RADAR_BEV_SHAPE = (N_RANGE, RADAR_AZ_BINS)


def check_radar_bev(
    bev: np.ndarray,
    name: str = "radar_bev",
    shape: tuple[int, int] = RADAR_BEV_SHAPE,
    batch: bool = False,
) -> np.ndarray:
    """Return ``bev`` as uint8 (unchanged) or float32, after checking shape, dtype and values.

    ``batch`` also accepts a non-empty ``(B, *shape)`` stack.
    """
    arr = np.asarray(bev)
    if arr.shape != tuple(shape) and not (batch and arr.ndim == 3 and arr.shape[1:] == tuple(shape)):
        wanted = f"{tuple(shape)} or (B, {shape[0]}, {shape[1]})" if batch else f"{tuple(shape)}"
        raise BevFormatError(f"{name}: expected shape {wanted}, got {arr.shape}")
    if arr.size == 0:
        raise BevFormatError(f"{name}: empty batch")
    if arr.dtype == np.uint8:
        return arr
    if arr.dtype.kind != "f":
        raise BevFormatError(f"{name}: expected uint8 or float dtype, got {arr.dtype}")
    arr = arr.astype(np.float32, copy=False)
    bad = ~np.isfinite(arr)
    if bad.any():
        raise BevFormatError(f"{name}: {int(bad.sum())} non-finite values (NaN or infinite)")
    low, high = float(arr.min()), float(arr.max())
    if low < 0.0 or high > 1.0:
        raise BevFormatError(f"{name}: float values must lie in [0, 1], got [{low:.3g}, {high:.3g}]")
    return arr
