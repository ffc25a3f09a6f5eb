"""Raw ADC bytes <-> complex cube: the DCA1000 stream and the ROS frame carrier.

Conventions:

- Cube: ``complex64`` array, axes ``(chirp, rx, sample)``, chirps in TDM order loop-major
  (loop0 TX0, loop0 TX1, loop0 TX2, loop1 TX0, ...); real and imaginary parts hold exact int16
  ADC values.
- DCA1000 stream (xWR16xx/18xx/68xx, complex 16-bit, 2 LVDS lanes, non-interleaved channels):
  int16 little-endian, ordered chirp -> rx -> sample, in groups of four values per two
  samples: ``(I0, I1, Q0, Q1)`` for ``iqSwapSel`` 0 and ``(Q0, Q1, I0, I1)`` for 1. Measured on a
  real IWR6843 capture (shared ``real_adc/``): with order 0 a target's beat tone sits at the
  positive frequency the FMCW model predicts; the swapped order mirrors the spectrum.
- ROS carrier (the numpy side of a ``sensor_msgs/Image``-shaped message): ``encoding`` 16SC2,
  ``height = num_chirps * num_rx`` (row = ``chirp * num_rx + rx``), ``width = samples_per_chirp``,
  channel 0 = I, channel 1 = Q, int16 little-endian, ``step = width * 4``, ``is_bigendian = 0``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from radarsfd_core.errors import AdcFormatError
from radarsfd_core.radar.config import RadarConfig

__all__ = [
    "BYTES_PER_COMPLEX_SAMPLE",
    "CARRIER_ENCODING",
    "CarrierFields",
    "cube_from_carrier",
    "cube_from_dca1000",
    "cube_shape",
    "cube_to_carrier",
    "cube_to_dca1000",
    "expected_frame_bytes",
    "validate_cube",
]

#: int16 I plus int16 Q
BYTES_PER_COMPLEX_SAMPLE = 4
#: ``sensor_msgs/Image`` encoding of the carrier: signed 16-bit, two channels (I, Q)
CARRIER_ENCODING = "16SC2"
_INT16_MIN, _INT16_MAX = -32768, 32767
_LE_INT16 = np.dtype("<i2")
_LE_UINT64 = np.dtype("<u8")
# masks on one little-endian 64-bit group of four int16 values (value 0 in the low bits)
_KEEP_OUTER = np.uint64(0xFFFF00000000FFFF)
_SECOND = np.uint64(0x00000000FFFF0000)
_THIRD = np.uint64(0x0000FFFF00000000)
_SHIFT_16, _SHIFT_32 = np.uint64(16), np.uint64(32)


def _swap_lane_order(values: np.ndarray, iq_swap: int, encode: bool = False) -> np.ndarray:
    """Map groups (I0, I1, Q0, Q1) (or (Q0, Q1, I0, I1) with iq_swap 1) to (I0, Q0, I1, Q1), or back.

    Exchanging the middle two values of every group of four is its own inverse; with iq_swap
    the halves are also exchanged, before that when decoding and after it when encoding.
    Done with 64-bit masks because strided int16 copies are several times slower.
    """
    groups = np.ascontiguousarray(values, dtype=_LE_INT16).view(_LE_UINT64)
    if iq_swap and not encode:
        groups = (groups >> _SHIFT_32) | (groups << _SHIFT_32)
    groups = (groups & _KEEP_OUTER) | ((groups & _THIRD) >> _SHIFT_16) | ((groups & _SECOND) << _SHIFT_16)
    if iq_swap and encode:
        groups = (groups >> _SHIFT_32) | (groups << _SHIFT_32)
    return groups.view(_LE_INT16)


class CarrierFields(NamedTuple):
    """Image-message fields carrying one ADC frame (see the module docstring for the layout)."""

    data: bytes
    height: int
    width: int
    encoding: str
    step: int
    is_bigendian: int


def cube_shape(config: RadarConfig) -> tuple[int, int, int]:
    """``(num_chirps, num_rx, samples_per_chirp)`` of one frame."""
    return (config.num_chirps, config.num_rx, config.samples_per_chirp)


def expected_frame_bytes(config: RadarConfig) -> int:
    """Bytes of one raw frame: chirps x rx x samples x 4."""
    chirps, rx, samples = cube_shape(config)
    return chirps * rx * samples * BYTES_PER_COMPLEX_SAMPLE


def _describe(config: RadarConfig) -> str:
    chirps, rx, samples = cube_shape(config)
    return f"{chirps} chirps x {rx} rx x {samples} samples"


def _as_bytes_array(data: Any, name: str) -> np.ndarray:
    """View bytes-like input (bytes, bytearray, memoryview, array.array) or a uint8 array as uint8."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8:
            raise AdcFormatError(f"{name}: expected a uint8 byte array, got dtype {data.dtype}")
        return np.ascontiguousarray(data).reshape(-1)
    if isinstance(data, (list, tuple)):
        arr = np.asarray(data)
        if arr.size and (arr.dtype.kind not in "iu" or arr.min() < 0 or arr.max() > 255):
            raise AdcFormatError(f"{name}: a list must hold byte values 0..255")
        return arr.astype(np.uint8).reshape(-1)
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        raise AdcFormatError(f"{name}: expected bytes or a uint8 array, got {type(data).__name__}") from None


def _int16_stream(data: bytes | np.ndarray, config: RadarConfig) -> np.ndarray:
    """Validate the raw frame and return it as a flat native-order int16 array."""
    expected = expected_frame_bytes(config)
    if isinstance(data, np.ndarray) and data.dtype.kind == "i" and data.dtype.itemsize == 2:
        stream = np.ascontiguousarray(data, dtype=_LE_INT16).reshape(-1)
        if stream.size * 2 != expected:
            raise AdcFormatError(
                f"data: expected {expected // 2} int16 values for {_describe(config)}, got {stream.size}"
            )
        return stream
    if isinstance(data, np.ndarray) and data.dtype != np.uint8:
        raise AdcFormatError(f"data: expected bytes, a uint8 or an int16 array, got dtype {data.dtype}")
    raw = _as_bytes_array(data, "data")
    if raw.size % 2:
        raise AdcFormatError(f"data: odd byte count {raw.size}; a DCA1000 stream holds whole int16 values")
    if raw.size != expected:
        raise AdcFormatError(f"data: expected {expected} bytes for {_describe(config)}, got {raw.size}")
    return raw.view(_LE_INT16)


def cube_from_dca1000(data: bytes | np.ndarray, config: RadarConfig, iq_swap: int | None = None) -> np.ndarray:
    """Decode one DCA1000 frame (bytes, uint8 or int16 array) into a ``(chirp, rx, sample)`` cube.

    ``iq_swap`` overrides ``config.iq_swap`` (0: I0 I1 Q0 Q1, 1: Q0 Q1 I0 I1).
    """
    swap = config.iq_swap if iq_swap is None else iq_swap
    if swap not in (0, 1) or isinstance(swap, bool):
        raise AdcFormatError(f"iq_swap: expected 0 or 1, got {swap!r}")
    stream = _int16_stream(data, config)
    interleaved = _swap_lane_order(stream, swap)  # I0 Q0 I1 Q1 ...
    cube = interleaved.astype(np.float32).view(np.complex64)
    return cube.reshape(cube_shape(config))


def _interleaved_int16(cube: Any, name: str) -> np.ndarray:
    """Round a complex cube to int16 ``(..., 2)`` (re, im), rejecting non-finite or out-of-range values."""
    if not isinstance(cube, np.ndarray) or cube.dtype.kind != "c":
        kind = cube.dtype if isinstance(cube, np.ndarray) else type(cube).__name__
        raise AdcFormatError(f"{name}: expected a complex64 cube, got {kind}")
    if cube.ndim != 3:
        raise AdcFormatError(f"{name}: expected axes (chirp, rx, sample), got shape {cube.shape}")
    parts = np.ascontiguousarray(cube).view(cube.real.dtype).reshape(*cube.shape, 2)
    if not np.all(np.isfinite(parts)):
        raise AdcFormatError(f"{name}: contains NaN or infinite values")
    rounded = np.rint(parts)
    lo, hi = rounded.min(initial=0), rounded.max(initial=0)
    if lo < _INT16_MIN or hi > _INT16_MAX:
        raise AdcFormatError(f"{name}: values {lo:g}..{hi:g} do not fit int16 ({_INT16_MIN}..{_INT16_MAX})")
    return rounded.astype(_LE_INT16)


def cube_to_dca1000(cube: np.ndarray, iq_swap: int = 0) -> bytes:
    """Encode a ``(chirp, rx, sample)`` cube as a DCA1000 frame; exact inverse of :func:`cube_from_dca1000`.

    Components are rounded to the nearest integer (a synthetic cube is quantised like the ADC).
    """
    if iq_swap not in (0, 1) or isinstance(iq_swap, bool):
        raise AdcFormatError(f"iq_swap: expected 0 or 1, got {iq_swap!r}")
    pairs = _interleaved_int16(cube, "cube")
    if pairs.size % 4:
        raise AdcFormatError(f"cube: {pairs.size // 2} samples; the 2-lane stream needs an even count")
    return _swap_lane_order(pairs.reshape(-1), iq_swap, encode=True).tobytes()


def cube_to_carrier(cube: np.ndarray) -> CarrierFields:
    """Pack a ``(chirp, rx, sample)`` cube into 16SC2 image fields (rows = chirp * num_rx + rx)."""
    pixels = _interleaved_int16(cube, "cube")  # [chirp, rx, sample, (I, Q)]
    chirps, rx, samples = cube.shape
    return CarrierFields(
        data=pixels.tobytes(),
        height=chirps * rx,
        width=samples,
        encoding=CARRIER_ENCODING,
        step=samples * BYTES_PER_COMPLEX_SAMPLE,
        is_bigendian=0,
    )


def cube_from_carrier(
    data: bytes | np.ndarray,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: int | bool,
    config: RadarConfig,
) -> np.ndarray:
    """Unpack 16SC2 image fields into a ``(chirp, rx, sample)`` cube, checking them against ``config``."""
    chirps, rx, samples = cube_shape(config)
    if encoding != CARRIER_ENCODING:
        raise AdcFormatError(f"encoding: expected {CARRIER_ENCODING!r}, got {encoding!r}")
    if is_bigendian:
        raise AdcFormatError(f"is_bigendian: expected 0 (little-endian int16), got {is_bigendian!r}")
    if height != chirps * rx or width != samples:
        raise AdcFormatError(
            f"height x width: expected {chirps * rx} x {samples} ({_describe(config)}), got {height} x {width}"
        )
    if step != width * BYTES_PER_COMPLEX_SAMPLE:
        raise AdcFormatError(f"step: expected {width * BYTES_PER_COMPLEX_SAMPLE} bytes per row (width x 4), got {step}")
    raw = _as_bytes_array(data, "data")
    if raw.size % 2:
        raise AdcFormatError(f"data: odd byte count {raw.size}; a 16SC2 image holds whole int16 values")
    if raw.size != height * step:
        raise AdcFormatError(f"data: expected {height * step} bytes for {_describe(config)}, got {raw.size}")
    return raw.view(_LE_INT16).astype(np.float32).view(np.complex64).reshape(chirps, rx, samples)


def validate_cube(cube: Any, config: RadarConfig, check_finite: bool = True) -> np.ndarray:
    """Check dtype, shape and (unless ``check_finite`` is off) finiteness; return the cube as complex64.

    Callers that read only a few chirps turn ``check_finite`` off and check those themselves.
    """
    if not isinstance(cube, np.ndarray):
        raise AdcFormatError(f"cube: expected a numpy array, got {type(cube).__name__}")
    if cube.dtype.kind != "c":
        raise AdcFormatError(f"cube: expected a complex64 array, got dtype {cube.dtype}")
    expected = cube_shape(config)
    if cube.shape != expected:
        raise AdcFormatError(f"cube: expected shape {expected} ({_describe(config)}), got {cube.shape}")
    if check_finite and not np.all(np.isfinite(cube)):
        raise AdcFormatError("cube: contains NaN or infinite values")
    return cube.astype(np.complex64, copy=False)
