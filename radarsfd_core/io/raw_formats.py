"""RadarML/xwr_ros raw frames (``xwr_msgs/msg/IQ``, ``xwr_msgs/msg/ChirpInfo``): definitions and decoding.

xwr_ros (ROS 2 native, MIT) publishes one frame per ``xwr_msgs/msg/IQ`` on ``xwr/iq``:
``iq`` is a ``std_msgs/Int16MultiArray`` whose layout names four dimensions
``(chirp, tx, rx, sample)`` -- chirp = loop index, tx = the i-th TX of the TDM loop -- and whose
last dimension holds ``2 x samples`` int16 values in the DCA1000 ``IIQQ`` order: every group of
four is ``(Q0, Q1, I0, I1)`` (xwr's ``iq_from_iiqq``). ``complete`` is false when the capture
card lost packets of that frame. ``xwr/info`` carries the chirp timing as ``ChirpInfo``
(GHz, us, MHz/us, ksps), from which :func:`radar_config_from_chirp_info` builds the radar config.

The decoded cube is complex64 ``(chirp, rx, sample)`` with chirps loop-major in TDM order
(loop 0 TX0, loop 0 TX1, ..., loop 1 TX0, ...), the layout of every other raw format here.
The functions take plain arrays and numbers, so a rosbags message and an rclpy message decode
the same way. The message definitions are embedded (unchanged from xwr_msgs) so bags that carry
no definitions decode too.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import numpy as np

from radarsfd_core.errors import AdcFormatError, ConfigError
from radarsfd_core.radar.config import RadarConfig

__all__ = [
    "XWR_CHIRP_INFO_MSG",
    "XWR_CHIRP_INFO_TYPE",
    "XWR_IQ_DIMENSIONS",
    "XWR_IQ_MSG",
    "XWR_IQ_TYPE",
    "cube_from_xwr_iq",
    "cube_from_xwr_iq_msg",
    "radar_config_from_chirp_info",
    "xwr_iq_layout",
]

XWR_IQ_TYPE = "xwr_msgs/msg/IQ"
#: RadarML/xwr_ros ``xwr_msgs/msg/IQ.msg``
XWR_IQ_MSG = """\
std_msgs/Header header

std_msgs/Int16MultiArray iq # raw data contain chirp layout
bool complete
"""
XWR_CHIRP_INFO_TYPE = "xwr_msgs/msg/ChirpInfo"
#: RadarML/xwr_ros ``xwr_msgs/msg/ChirpInfo.msg``
XWR_CHIRP_INFO_MSG = """\
std_msgs/Header header

float32 frequency       # GHz
float32 idle_time       # us
float32 adc_start_time  # us
float32 ramp_end_time   # us
float32 tx_start_time   # us
float32 freq_slope      # MHz/us
uint16 adc_samples      # number of samples per chirp
uint16 sample_rate      # KHz
uint16 frame_length     # number of chirp loop
"""
#: the dimension labels xwr_ros writes into ``iq.layout.dim``, outermost first
XWR_IQ_DIMENSIONS = ("chirp", "tx", "rx", "sample")


def xwr_iq_layout(loops: int, n_tx: int, n_rx: int, samples: int) -> list[tuple[str, int, int]]:
    """``(label, size, stride)`` of the four dimensions, as xwr_ros fills ``MultiArrayLayout``."""
    sizes = (loops, n_tx, n_rx, 2 * samples)
    return [(label, size, int(np.prod(sizes[i:]))) for i, (label, size) in enumerate(zip(XWR_IQ_DIMENSIONS, sizes))]


def cube_from_xwr_iq(data: Any, dims: Sequence[tuple[str, int]], data_offset: int, config: RadarConfig | None) -> np.ndarray:
    """IIQQ int16 ``data`` with ``dims`` = [(label, size), ...] -> complex64 ``(chirp, rx, sample)``.

    ``config`` (when given) must agree with the layout: loops, TXs, RXs and samples per chirp.
    AdcFormatError for a layout that is not (chirp, tx, rx, 2 x samples) or data of the wrong
    size; ConfigError for a layout that contradicts the radar config.
    """
    labels = tuple(str(label) for label, _ in dims)
    sizes = tuple(int(size) for _, size in dims)
    if labels != XWR_IQ_DIMENSIONS:
        raise AdcFormatError(f"IQ.iq.layout.dim: expected labels {list(XWR_IQ_DIMENSIONS)}, got {list(labels)}")
    loops, n_tx, n_rx, values = sizes
    if min(sizes) <= 0 or values % 4:
        raise AdcFormatError(f"IQ.iq.layout.dim: sizes must be positive and 'sample' a multiple of 4 (IIQQ), got {sizes}")
    if data_offset != 0:
        raise AdcFormatError(f"IQ.iq.layout.data_offset: expected 0, got {data_offset}")
    raw = np.asarray(data, dtype=np.int16).reshape(-1)
    expected_values = loops * n_tx * n_rx * values
    if raw.size != expected_values:
        raise AdcFormatError(f"IQ.iq.data: layout {sizes} needs {expected_values} int16 values, got {raw.size}")
    samples = values // 2
    if config is not None:
        got = (n_tx, loops, n_rx, samples)
        want = (config.num_tx, config.num_loops, config.num_rx, config.samples_per_chirp)
        if got != want:
            raise ConfigError(f"IQ layout: {n_tx} tx x {loops} loops x {n_rx} rx x {samples} samples does not match the "
                              f"radar config {config.name!r} ({want[0]} tx x {want[1]} loops x {want[2]} rx x {want[3]} samples)")
    g = raw.reshape(loops, n_tx, n_rx, samples // 2, 4).astype(np.float32)  # groups (Q0, Q1, I0, I1)
    cube = np.empty((loops, n_tx, n_rx, samples), dtype=np.complex64)
    cube.real = g[..., 2:4].reshape(loops, n_tx, n_rx, samples)
    cube.imag = g[..., 0:2].reshape(loops, n_tx, n_rx, samples)
    return cube.reshape(loops * n_tx, n_rx, samples)  # [loop * tx, rx, sample]: loop-major TDM order


def cube_from_xwr_iq_msg(msg: Any, config: RadarConfig | None) -> np.ndarray:
    """:func:`cube_from_xwr_iq` of an ``xwr_msgs/msg/IQ`` (rclpy or rosbags message)."""
    layout = msg.iq.layout
    return cube_from_xwr_iq(msg.iq.data, [(d.label, d.size) for d in layout.dim], int(layout.data_offset), config)


def radar_config_from_chirp_info(info: Any, n_tx: int, n_rx: int, base: RadarConfig,
                                 frame_period_s: float | None = None) -> RadarConfig:
    """``base`` (antenna geometry) with the chirp timing of an xwr ``ChirpInfo`` and the IQ layout's counts.

    ChirpInfo carries no frame period: ``frame_period_s`` (else the base's, if it fits the
    chirps, else the chirps' own duration) fills it. TX order is ``base.tx_order[:n_tx]``.
    """
    if n_tx > len(base.tx_order) or n_rx != base.num_rx:
        raise ConfigError(f"ChirpInfo / IQ: {n_tx} tx x {n_rx} rx do not fit the radar config {base.name!r} "
                          f"({base.num_tx} tx x {base.num_rx} rx); pass a radar_config for this board")
    tx_order = tuple(base.tx_order[:n_tx])
    azimuth = tuple(t for t in base.azimuth_tx if t in tx_order) or tx_order[:1]
    fields = dict(
        name=f"{base.name}+xwr_chirp_info",
        start_freq_hz=float(info.frequency) * 1e9,
        slope_hz_per_s=float(info.freq_slope) * 1e12,
        sample_rate_hz=float(info.sample_rate) * 1e3,
        samples_per_chirp=int(info.adc_samples),
        idle_time_s=float(info.idle_time) * 1e-6,
        adc_start_time_s=float(info.adc_start_time) * 1e-6,
        ramp_end_time_s=float(info.ramp_end_time) * 1e-6,
        num_loops=int(info.frame_length),
        tx_order=tx_order,
        azimuth_tx=azimuth,
    )
    chirps = n_tx * fields["num_loops"] * (fields["idle_time_s"] + fields["ramp_end_time_s"])
    period = frame_period_s if frame_period_s else (base.frame_period_s if base.frame_period_s >= chirps else chirps)
    try:
        return dataclasses.replace(base, frame_period_s=float(period), **fields)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"ChirpInfo: not a valid radar config: {exc}") from None
