"""Reading ROS bags of raw radar ADC frames and lidar scans (ROS 1 and ROS 2), and the shared typestore.

Bags are written by :mod:`radarsfd_core.io.bag_writer` (simulated recordings, the node's outputs);
message payload layouts live in :mod:`radarsfd_core.io.messages`.

The reader, :func:`iter_radar_lidar_pairs`, pairs every radar frame with the lidar scan
nearest in header stamp (within a tolerance) from any bag ``rosbags.highlevel.AnyReader``
opens, and understands four raw-ADC message types:

- ``sensor_msgs/msg/Image`` with the 16SC2 carrier (ours);
- ``xwr_raw_ros/msg/RadarFrameFull`` (ConnectedSystemsLab/xwr_raw_ros): ``data`` is the raw
  DCA1000 int16 stream, ``shape = (n_chirps, n_rx, n_samples)`` in chirp -> rx -> sample
  order, decoded as that package's ``dsp.reshape_frame`` does: for complex output
  (``adc_output_fmt > 0``) groups of four values are (Q0, Q1, I0, I1), the order its
  shipped configurations (``adcbufCfg`` sample swap 1) produce; chirps follow the config's
  TDM order;
- ``dca1000_device/msg/RadarCubeMsg`` (ColoRadar): ``samples`` holds interleaved (I, Q) int16
  pairs ordered TX -> RX -> chirp -> sample with ``num_chirps_per_frame`` chirps (loops) per
  TX, as ColoRadar's ``dataset_loaders.get_adc_frame`` reads its ADC files; TX index i is the
  i-th TX of the TDM loop;
- ``xwr_msgs/msg/IQ`` (RadarML/xwr_ros): an ``Int16MultiArray`` laid out (chirp, tx, rx, sample),
  IIQQ, decoded by :mod:`radarsfd_core.io.raw_formats`.

Frames are stamped by the policy of :mod:`radarsfd_core.io.stamps` (``stamp_source``): the header
stamp, else the bag's log time (drivers such as xwr_raw_ros leave the header stamp 0).

The foreign definitions are registered with the typestore (``get_types_from_msg``), so
bags that carry no definitions still decode. Every problem with a bag (missing file or
topic, truncated storage, undecodable message, wrong encoding, config mismatch) raises one
:class:`~radarsfd_core.errors.BagError` naming the bag and what is wrong.
"""

from __future__ import annotations

import bisect
import logging
import sqlite3
import struct
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Iterator, NamedTuple, Sequence

import numpy as np

from radarsfd_core.errors import AdcFormatError, BagError, ConfigError, MessageFormatError
from radarsfd_core.io.messages import cube_from_adc_image_msg, lidar_xyz_from_cloud_msg
from radarsfd_core.io.raw_formats import XWR_CHIRP_INFO_MSG, XWR_CHIRP_INFO_TYPE, XWR_IQ_MSG, XWR_IQ_TYPE, cube_from_xwr_iq_msg
from radarsfd_core.io.stamps import StampError, check_stamp_policy, choose_stamp_ns
from radarsfd_core.radar.config import RadarConfig, default_radar_config, load_radar_config, radar_config_from_yaml

__all__ = [
    "COLORADAR_CUBE_MSG",
    "COLORADAR_CUBE_TYPE",
    "CONFIG_FILENAME",
    "CONFIG_TOPIC",
    "RADAR_ADC_TYPES",
    "XWR_RADAR_FRAME_FULL_MSG",
    "XWR_RADAR_FRAME_FULL_TYPE",
    "BagPair",
    "ResolvedRadarConfig",
    "bag_read_errors",
    "bag_typestore",
    "cube_from_radar_message",
    "header_stamp_ns",
    "iter_radar_lidar_pairs",
    "message_stamp_ns",
    "open_bag_reader",
    "resolve_radar_config",
]

CONFIG_FILENAME = "radar_config.yaml"
#: the topic a recording carries its radar config on (``std_msgs/msg/String`` YAML)
CONFIG_TOPIC = "/radar/config"

XWR_RADAR_FRAME_FULL_TYPE = "xwr_raw_ros/msg/RadarFrameFull"
#: ConnectedSystemsLab/xwr_raw_ros ``msg/RadarFrameFull.msg``
XWR_RADAR_FRAME_FULL_MSG = """\
Header header
string platform
uint8 adc_output_fmt
float32 range_bias
float32[] rx_phase_bias
float32 chirp_time
float32 chirp_slope
float32 frame_time
float32 velocity_max
float32 velocity_res
float32 sample_rate
float32 range_max
float32 range_res
uint8[] rx
uint8[] tx
uint32[] shape
int16[] data
"""
COLORADAR_CUBE_TYPE = "dca1000_device/msg/RadarCubeMsg"
#: ColoRadar's ``dca1000_device/RadarCubeMsg`` (as quoted by ColoRadar extraction tooling)
COLORADAR_CUBE_MSG = """\
Header header
uint8 num_rx
uint8 num_tx
int8[] tx_order
uint32 num_adc_samples_per_chirp
uint32 num_chirps_per_frame
uint32 adc_sample_frequency
float32 start_frequency
float32 idle_time
float32 adc_start_time
float32 ramp_end_time
float32 frequency_slope
int16[] samples
"""
_IMAGE = "sensor_msgs/msg/Image"
_CLOUD = "sensor_msgs/msg/PointCloud2"
_log = logging.getLogger(__name__)
#: the raw-ADC message types :func:`cube_from_radar_message` decodes (``Image``: the 16SC2 carrier)
RADAR_ADC_TYPES = (_IMAGE, XWR_RADAR_FRAME_FULL_TYPE, COLORADAR_CUBE_TYPE, XWR_IQ_TYPE)


class BagPair(NamedTuple):
    """One radar frame and the lidar scan paired with it."""

    stamp_ns: int  # radar header stamp
    cube: np.ndarray  # complex64 (chirp, rx, sample)
    lidar_points: np.ndarray  # float32 [point, xyz] in lidar_frame_id
    radar_config: RadarConfig
    lidar_stamp_ns: int
    radar_frame_id: str
    lidar_frame_id: str


@lru_cache(maxsize=1)
def bag_typestore():
    """ROS 2 Jazzy typestore plus the xwr_raw_ros and ColoRadar raw-ADC message types."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    types.update(get_types_from_msg(XWR_RADAR_FRAME_FULL_MSG, XWR_RADAR_FRAME_FULL_TYPE))
    types.update(get_types_from_msg(COLORADAR_CUBE_MSG, COLORADAR_CUBE_TYPE))
    types.update(get_types_from_msg(XWR_IQ_MSG, XWR_IQ_TYPE))
    types.update(get_types_from_msg(XWR_CHIRP_INFO_MSG, XWR_CHIRP_INFO_TYPE))
    store.register(types)
    return store


# -- decoding ---------------------------------------------------------------------------------
def header_stamp_ns(msg) -> int:
    """A message's header stamp in nanoseconds (ROS 2 ``nanosec`` or ROS 1 ``nsec``); 0 when unset."""
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def _cube_from_xwr(msg, config: RadarConfig) -> np.ndarray:
    shape = tuple(int(s) for s in msg.shape)
    if len(shape) != 3:
        raise AdcFormatError(f"RadarFrameFull.shape: expected (n_chirps, n_rx, n_samples), got {shape}")
    expected = (config.num_chirps, config.num_rx, config.samples_per_chirp)
    if shape != expected:
        raise ConfigError(f"RadarFrameFull.shape {shape} does not match the radar config {expected}")
    data = np.asarray(msg.data, dtype=np.int16).reshape(-1)
    n = shape[0] * shape[1] * shape[2]
    cube = np.zeros(n, dtype=np.complex64)
    if msg.adc_output_fmt > 0:
        if data.size != 2 * n:
            raise AdcFormatError(f"RadarFrameFull.data: expected {2 * n} int16 values for complex {shape}, got {data.size}")
        g = data.reshape(-1, 4)  # (Q0, Q1, I0, I1), xwr_raw_ros dsp.reshape_frame
        cube.real = g[:, 2:4].reshape(-1)
        cube.imag = g[:, 0:2].reshape(-1)
    else:
        if data.size != n:
            raise AdcFormatError(f"RadarFrameFull.data: expected {n} int16 values for real {shape}, got {data.size}")
        cube.real = data
    return cube.reshape(shape)


def _cube_from_coloradar(msg, config: RadarConfig) -> np.ndarray:
    n_tx, n_rx = int(msg.num_tx), int(msg.num_rx)
    loops, n_s = int(msg.num_chirps_per_frame), int(msg.num_adc_samples_per_chirp)
    got = (n_tx * loops, n_rx, n_s)
    expected = (config.num_chirps, config.num_rx, config.samples_per_chirp)
    if got != expected or loops != config.num_loops:
        raise ConfigError(
            f"RadarCubeMsg: {n_tx} tx x {loops} chirps x {n_rx} rx x {n_s} samples does not match the radar "
            f"config ({config.num_tx} tx x {config.num_loops} loops x {config.num_rx} rx x {config.samples_per_chirp})"
        )
    data = np.asarray(msg.samples, dtype=np.int16).reshape(-1)
    if data.size != 2 * n_tx * n_rx * loops * n_s:
        raise AdcFormatError(f"RadarCubeMsg.samples: expected {2 * n_tx * n_rx * loops * n_s} int16 values, got {data.size}")
    iq = data.reshape(n_tx, n_rx, loops, n_s, 2)
    frame = (iq[..., 0] + 1j * iq[..., 1].astype(np.float32)).astype(np.complex64)  # [tx, rx, loop, sample]
    return np.ascontiguousarray(frame.transpose(2, 0, 1, 3)).reshape(expected)  # [loop*tx, rx, sample]


def cube_from_radar_message(msg, msgtype: str, config: RadarConfig) -> np.ndarray:
    """Decode a radar message of any supported type into a complex64 ``(chirp, rx, sample)`` cube.

    Raises ``AdcFormatError`` / ``ConfigError`` (the reader turns them into ``BagError``).
    """
    if msgtype == _IMAGE:
        return cube_from_adc_image_msg(msg, config)
    if msgtype == XWR_RADAR_FRAME_FULL_TYPE:
        return _cube_from_xwr(msg, config)
    if msgtype == COLORADAR_CUBE_TYPE:
        return _cube_from_coloradar(msg, config)
    if msgtype == XWR_IQ_TYPE:
        return cube_from_xwr_iq_msg(msg, config)
    raise AdcFormatError(f"msgtype: {msgtype!r} is not a supported radar type {list(RADAR_ADC_TYPES)}")


# -- reading ----------------------------------------------------------------------------------
def message_stamp_ns(msg, log_ns: int, policy: str, name: str, topic: str) -> int:
    """Header stamp or log time of one message (:mod:`radarsfd_core.io.stamps`); BagError naming bag ``name``
    and ``topic`` when neither fits."""
    try:
        return choose_stamp_ns(header_stamp_ns(msg), log_ns, policy).ns
    except StampError as exc:
        raise BagError(f"bag {name}: message on {topic!r} logged at {log_ns} ns: {exc}") from None


def bag_read_errors() -> tuple[type[BaseException], ...]:
    """What rosbags and the storage raise on a broken bag: readers catch these and raise one BagError."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, sqlite3.Error, struct.error, EOFError,
            OSError, KeyError, IndexError, ValueError, AssertionError)


class ResolvedRadarConfig(NamedTuple):
    """The radar config a bag is decoded with, and where it came from (for manifests and reports)."""

    config: RadarConfig
    source: str  # "argument" | "topic <name>" | "file <path>" | "default"


def resolve_radar_config(bag: Path, reader, config: RadarConfig | str | Path | None,
                         config_topic: str = CONFIG_TOPIC) -> ResolvedRadarConfig:
    """Explicit config, else the bag's ``config_topic`` (std_msgs/String YAML), else ``radar_config.yaml`` in /
    next to the bag, else the default config (:func:`~radarsfd_core.radar.config.default_radar_config`, the
    node's default), with a warning. Raises ConfigError for a config that does not parse."""
    if isinstance(config, RadarConfig):
        return ResolvedRadarConfig(config, "argument")
    if config is not None:
        return ResolvedRadarConfig(load_radar_config(config), "argument")
    config_conn = next((c for c in reader.connections if c.topic == config_topic and c.msgtype == "std_msgs/msg/String"),
                       None)
    if config_conn is not None:
        for conn, _, raw in reader.messages(connections=[config_conn]):
            return ResolvedRadarConfig(radar_config_from_yaml(reader.deserialize(raw, conn.msgtype).data),
                                       f"topic {config_topic}")
    for candidate in (bag / CONFIG_FILENAME, bag.parent / CONFIG_FILENAME):
        if candidate.is_file():
            return ResolvedRadarConfig(load_radar_config(candidate), f"file {candidate}")
    default = default_radar_config()
    _log.warning(
        "bag %s: no radar config recorded; using the default %s (the densify node's default too). "
        "Pass config=... (--radar-config), record a std_msgs/String YAML topic, or put %s beside the bag",
        bag, default.name, CONFIG_FILENAME,
    )
    return ResolvedRadarConfig(default, "default")


@contextmanager
def open_bag_reader(paths: Sequence[Path], name: str | None = None):
    """An open rosbags ``AnyReader`` (with :func:`bag_typestore`) over ``paths``; every failure to open, read or
    close becomes one BagError naming the bag (``name``, default the paths)."""
    from rosbags.highlevel import AnyReader

    paths = [Path(p) for p in paths]
    name = name or ", ".join(str(p) for p in paths)
    for p in paths:
        if not p.exists():
            raise BagError(f"bag {p}: no such file or directory")
    errors = bag_read_errors()
    try:
        reader = AnyReader(paths, default_typestore=bag_typestore())
        reader.open()
    except errors as exc:
        raise BagError(f"bag {name}: cannot open: {exc}") from None
    try:
        yield reader
    except errors as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(f"bag {name}: cannot read: {type(exc).__name__}: {exc}") from None
    finally:
        try:
            reader.close()
        except errors:
            pass


def iter_radar_lidar_pairs(
    bag_path: str | Path | Sequence[str | Path],
    radar_topic: str = "/radar/adc",
    lidar_topic: str = "/lidar/points",
    tolerance_s: float = 0.05,
    config: RadarConfig | str | Path | None = None,
    config_topic: str = "/radar/config",
    stamp_source: str = "auto",
) -> Iterator[BagPair]:
    """Yield every radar frame of a ROS 1 or ROS 2 bag with the lidar scan nearest in header stamp.

    ``bag_path`` is a rosbag2 directory, a ROS 1 ``.bag`` file, or a list of ROS 1 files.
    Frames without a lidar scan within ``tolerance_s`` are skipped. ``config`` (a
    :class:`RadarConfig` or a config file path) overrides the config recorded in the bag.
    ``stamp_source`` (:mod:`radarsfd_core.io.stamps`) picks header stamp or log time per message.
    Raises :class:`BagError` for every problem with the bag.
    """
    paths = [Path(p) for p in ([bag_path] if isinstance(bag_path, (str, Path)) else bag_path)]
    name = ", ".join(str(p) for p in paths)
    if not tolerance_s >= 0:
        raise BagError(f"tolerance_s: expected >= 0, got {tolerance_s!r}")
    try:
        check_stamp_policy(stamp_source)
    except ConfigError as exc:
        raise BagError(str(exc)) from None
    with open_bag_reader(paths, name) as reader:
        yield from _pairs(reader, paths[0], name, radar_topic, lidar_topic, tolerance_s, config, config_topic,
                          stamp_source)


def _pairs(reader, bag: Path, name: str, radar_topic: str, lidar_topic: str, tolerance_s: float, config, config_topic,
           stamp_source: str = "auto") -> Iterator[BagPair]:
    by_topic: dict[str, list] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    for topic, what in ((radar_topic, "radar"), (lidar_topic, "lidar")):
        if topic not in by_topic:
            raise BagError(f"bag {name}: no {what} topic {topic!r}; topics: {sorted(by_topic)}")
    radar_conns = by_topic[radar_topic]
    for conn in radar_conns:
        if conn.msgtype not in RADAR_ADC_TYPES:
            raise BagError(f"bag {name}: radar topic {radar_topic!r} has type {conn.msgtype!r}; supported: {list(RADAR_ADC_TYPES)}")
    for conn in by_topic[lidar_topic]:
        if conn.msgtype != _CLOUD:
            raise BagError(f"bag {name}: lidar topic {lidar_topic!r} has type {conn.msgtype!r}; expected {_CLOUD}")
    try:
        cfg = resolve_radar_config(bag, reader, config, config_topic).config
    except ConfigError as exc:
        raise BagError(f"bag {name}: radar config: {exc}") from None

    # Pass 1: all lidar scans (small), sorted by header stamp.
    scans: list[tuple[int, np.ndarray, str]] = []
    for conn, log_ns, raw in reader.messages(connections=by_topic[lidar_topic]):
        msg = reader.deserialize(raw, conn.msgtype)
        try:
            points = lidar_xyz_from_cloud_msg(msg)
        except MessageFormatError as exc:
            raise BagError(f"bag {name}: lidar message on {lidar_topic!r}: {exc}") from None
        scans.append((message_stamp_ns(msg, log_ns, stamp_source, name, lidar_topic), points, str(msg.header.frame_id)))
    scans.sort(key=lambda s: s[0])
    stamps = [s[0] for s in scans]
    tol_ns = int(round(tolerance_s * 1e9))

    # Pass 2: stream radar frames.
    for conn, log_ns, raw in reader.messages(connections=radar_conns):
        msg = reader.deserialize(raw, conn.msgtype)
        stamp = message_stamp_ns(msg, log_ns, stamp_source, name, radar_topic)
        try:
            cube = cube_from_radar_message(msg, conn.msgtype, cfg)
        except (AdcFormatError, ConfigError) as exc:
            raise BagError(f"bag {name}: radar message at {stamp} ns on {radar_topic!r}: {exc}") from None
        i = bisect.bisect_left(stamps, stamp)
        best = min((j for j in (i - 1, i) if 0 <= j < len(stamps)), key=lambda j: abs(stamps[j] - stamp), default=None)
        if best is None or abs(stamps[best] - stamp) > tol_ns:
            continue
        yield BagPair(
            stamp_ns=stamp,
            cube=cube,
            lidar_points=scans[best][1],
            radar_config=cfg,
            lidar_stamp_ns=stamps[best],
            radar_frame_id=str(msg.header.frame_id),
            lidar_frame_id=scans[best][2],
        )
