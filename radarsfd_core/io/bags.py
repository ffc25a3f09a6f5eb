"""ROS bags of raw radar ADC frames and lidar scans: a ROS 2 Jazzy writer and a ROS 1 / ROS 2 reader.

Topics the writer produces (names are options of both sides):

============== ============================ =====================================================
/radar/adc     sensor_msgs/msg/Image        one ADC frame: the 16SC2 carrier of
                                            :mod:`radarsfd_core.radar.adc` (height = chirps x rx,
                                            width = samples, step = width x 4, frame ``radar``)
/lidar/points  sensor_msgs/msg/PointCloud2  x, y, z, intensity float32, frame ``lidar``
/tf_static     tf2_msgs/msg/TFMessage       base_link -> radar, base_link -> lidar (transient local)
/tf            tf2_msgs/msg/TFMessage       odom -> base_link, one per frame
/odom          nav_msgs/msg/Odometry        the same pose and its velocity
/radar/config  std_msgs/msg/String          the :class:`RadarConfig` as YAML (transient local)
============== ============================ =====================================================

Header stamps are the simulated capture times; the bag's log time equals the stamp. The
radar config is also written as ``radar_config.yaml`` inside the bag directory, beside the
storage file.

The reader, :func:`iter_radar_lidar_pairs`, pairs every radar frame with the lidar scan
nearest in header stamp (within a tolerance) from any bag ``rosbags.highlevel.AnyReader``
opens, and understands three raw-ADC message types:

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
  i-th TX of the TDM loop.

Both foreign definitions are registered with the typestore (``get_types_from_msg``), so
bags that carry no definitions still decode. Every problem with a bag (missing file or
topic, truncated storage, undecodable message, wrong encoding, config mismatch) raises one
:class:`~radarsfd_core.errors.BagError` naming the bag and what is wrong.
"""

from __future__ import annotations

import bisect
import sqlite3
import struct
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterator, Literal, NamedTuple, Sequence

import numpy as np

from radarsfd_core.radar.adc import cube_from_carrier, cube_to_carrier
from radarsfd_core.errors import AdcFormatError, BagError, ConfigError
from radarsfd_core.radar.config import RadarConfig, load_radar_config, radar_config_from_yaml, radar_config_to_yaml

__all__ = [
    "COLORADAR_CUBE_MSG",
    "COLORADAR_CUBE_TYPE",
    "CONFIG_FILENAME",
    "XWR_RADAR_FRAME_FULL_MSG",
    "XWR_RADAR_FRAME_FULL_TYPE",
    "BagPair",
    "BagTopics",
    "Mount",
    "SimBagWriter",
    "bag_typestore",
    "cube_from_radar_message",
    "default_mounts",
    "image_message",
    "iter_radar_lidar_pairs",
    "pointcloud2_message",
    "points_from_pointcloud2",
]

Storage = Literal["mcap", "sqlite3"]
CONFIG_FILENAME = "radar_config.yaml"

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
_RADAR_TYPES = (_IMAGE, XWR_RADAR_FRAME_FULL_TYPE, COLORADAR_CUBE_TYPE)
_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32
_POINT_DTYPE = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 8: "<f8"}


class BagTopics(NamedTuple):
    """Topic names of a simulated bag."""

    radar: str = "/radar/adc"
    lidar: str = "/lidar/points"
    config: str = "/radar/config"
    odom: str = "/odom"
    tf: str = "/tf"
    tf_static: str = "/tf_static"


class Mount(NamedTuple):
    """A sensor's pose on the platform: ``base_link -> frame_id``, metres and radians (yaw only)."""

    frame_id: str
    xyz: tuple[float, float, float]
    yaw: float = 0.0


def default_mounts() -> tuple[Mount, Mount]:
    """Radar and lidar share x, y and yaw (so the lidar ring is the radar's ground truth), lidar 10 cm higher."""
    return Mount("radar", (0.10, 0.0, 0.20)), Mount("lidar", (0.10, 0.0, 0.30))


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
    store.register(types)
    return store


# -- message construction ---------------------------------------------------------------------
def _header(store, stamp_ns: int, frame_id: str):
    t = store.types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)


def _quaternion(store, yaw: float):
    return store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def _transform(store, stamp_ns: int, parent: str, child: str, xyz, yaw: float):
    t = store.types
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(store, stamp_ns, parent),
        child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=_quaternion(store, yaw),
        ),
    )


def image_message(store, cube: np.ndarray, stamp_ns: int, frame_id: str):
    """``sensor_msgs/msg/Image`` carrying ``cube`` (16SC2 layout of :func:`radarsfd_core.radar.adc.cube_to_carrier`)."""
    c = cube_to_carrier(cube)
    return store.types[_IMAGE](
        header=_header(store, stamp_ns, frame_id),
        height=c.height,
        width=c.width,
        encoding=c.encoding,
        is_bigendian=c.is_bigendian,
        step=c.step,
        data=np.frombuffer(c.data, dtype=np.uint8),
    )


def pointcloud2_message(store, points: np.ndarray, intensity: np.ndarray | None, stamp_ns: int, frame_id: str):
    """Unorganised ``PointCloud2`` with float32 x, y, z, intensity (16-byte points)."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    inten = np.zeros(len(pts), np.float32) if intensity is None else np.asarray(intensity, np.float32).reshape(-1)
    if inten.shape[0] != pts.shape[0]:
        raise BagError(f"intensity: expected {pts.shape[0]} values (one per point), got {inten.shape[0]}")
    rec = np.empty((len(pts), 4), dtype="<f4")
    rec[:, :3], rec[:, 3] = pts, inten
    t = store.types
    fields = [t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=_FLOAT32, count=1)
              for i, n in enumerate(("x", "y", "z", "intensity"))]
    return t[_CLOUD](
        header=_header(store, stamp_ns, frame_id),
        height=1,
        width=len(pts),
        fields=fields,
        is_bigendian=False,
        point_step=16,
        row_step=16 * len(pts),
        data=rec.reshape(-1).view(np.uint8),
        is_dense=True,
    )


def _odometry(store, stamp_ns: int, xy, yaw: float, velocity_xy, yaw_rate: float, z: float = 0.0):
    t = store.types
    c, s = np.cos(yaw), np.sin(yaw)
    vx, vy = float(velocity_xy[0]), float(velocity_xy[1])
    return t["nav_msgs/msg/Odometry"](
        header=_header(store, stamp_ns, "odom"),
        child_frame_id="base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=float(xy[0]), y=float(xy[1]), z=float(z)),
                orientation=_quaternion(store, yaw),
            ),
            covariance=np.zeros(36),
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](  # body frame (child_frame_id), REP-105
                linear=t["geometry_msgs/msg/Vector3"](x=c * vx + s * vy, y=-s * vx + c * vy, z=0.0),
                angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(yaw_rate)),
            ),
            covariance=np.zeros(36),
        ),
    )


def _latched_qos():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(sec=0, nsec=0)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
                QosLiveliness.AUTOMATIC, zero, False)]


class SimBagWriter:
    """Writes a simulated recording as a ROS 2 Jazzy bag; a context manager, refusing existing paths.

    ``write_frame`` takes one frame's data; static transforms and the config are written
    with the first frame's stamp.
    """

    def __init__(
        self,
        path: str | Path,
        config: RadarConfig,
        storage: Storage = "mcap",
        topics: BagTopics = BagTopics(),
        mounts: tuple[Mount, Mount] | None = None,
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"out: {self.path} exists already; refusing to overwrite")
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f"storage: expected 'mcap' or 'sqlite3', got {storage!r}")
        self.config = config
        self.topics = topics
        self.mounts = default_mounts() if mounts is None else mounts
        self.store = bag_typestore()
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=plugins[storage])
        self._conn: dict[str, Any] = {}
        self._static_done = False
        self.frames_written = 0
        self.bytes_written = 0

    def __enter__(self) -> "SimBagWriter":
        try:
            self._writer.open()
        except Exception as exc:  # rosbags WriterError, OSError
            raise BagError(f"out: cannot create bag {self.path}: {exc}") from None
        w, st, tp = self._writer, self.store, self.topics
        latched = _latched_qos()
        self._conn = {
            "radar": w.add_connection(tp.radar, _IMAGE, typestore=st),
            "lidar": w.add_connection(tp.lidar, _CLOUD, typestore=st),
            "tf_static": w.add_connection(tp.tf_static, "tf2_msgs/msg/TFMessage", typestore=st, offered_qos_profiles=latched),
            "tf": w.add_connection(tp.tf, "tf2_msgs/msg/TFMessage", typestore=st),
            "odom": w.add_connection(tp.odom, "nav_msgs/msg/Odometry", typestore=st),
            "config": w.add_connection(tp.config, "std_msgs/msg/String", typestore=st, offered_qos_profiles=latched),
        }
        return self

    def _write(self, key: str, msg, msgtype: str, stamp_ns: int) -> None:
        raw = self.store.serialize_cdr(msg, msgtype)
        self._writer.write(self._conn[key], int(stamp_ns), raw)
        self.bytes_written += len(raw)

    def write_frame(
        self,
        stamp_ns: int,
        cube: np.ndarray,
        lidar_points: np.ndarray,
        lidar_intensity: np.ndarray | None,
        base_xy,
        base_yaw: float,
        velocity_xy=(0.0, 0.0),
        yaw_rate: float = 0.0,
    ) -> None:
        """Write one frame: radar carrier, lidar cloud, odometry and the odom -> base_link transform."""
        st = self.store
        radar_mount, lidar_mount = self.mounts
        if not self._static_done:
            tfs = [_transform(st, stamp_ns, "base_link", m.frame_id, m.xyz, m.yaw) for m in self.mounts]
            self._write("tf_static", st.types["tf2_msgs/msg/TFMessage"](transforms=tfs), "tf2_msgs/msg/TFMessage", stamp_ns)
            text = radar_config_to_yaml(self.config)
            self._write("config", st.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String", stamp_ns)
            self._static_done = True
        self._write("radar", image_message(st, cube, stamp_ns, radar_mount.frame_id), _IMAGE, stamp_ns)
        self._write("lidar", pointcloud2_message(st, lidar_points, lidar_intensity, stamp_ns, lidar_mount.frame_id), _CLOUD, stamp_ns)
        self._write("odom", _odometry(st, stamp_ns, base_xy, base_yaw, velocity_xy, yaw_rate), "nav_msgs/msg/Odometry", stamp_ns)
        tf = _transform(st, stamp_ns, "odom", "base_link", (base_xy[0], base_xy[1], 0.0), base_yaw)
        self._write("tf", st.types["tf2_msgs/msg/TFMessage"](transforms=[tf]), "tf2_msgs/msg/TFMessage", stamp_ns)
        self.frames_written += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:  # keep what was written; metadata makes the partial bag readable
            if self._writer.storage:
                self._writer.close()
            return
        self._writer.close()
        (self.path / CONFIG_FILENAME).write_text(radar_config_to_yaml(self.config), encoding="utf-8")


# -- decoding ---------------------------------------------------------------------------------
def _stamp_ns(msg) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def points_from_pointcloud2(msg) -> np.ndarray:
    """``(N, 3)`` float32 x, y, z of a ``PointCloud2`` (any point layout; NaN points dropped)."""
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise BagError(f"PointCloud2: missing field(s) {missing}; has {sorted(fields)}")
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size < n * step or (msg.height > 1 and msg.row_step * msg.height > data.size):
        raise BagError(f"PointCloud2: {data.size} data bytes cannot hold {n} points of {step} bytes")
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in "xyz":
        f = fields[name]
        if f.datatype not in _POINT_DTYPE:
            raise BagError(f"PointCloud2: field {name!r} has unknown datatype {f.datatype}")
        names.append(name)
        formats.append(order + _POINT_DTYPE[f.datatype].lstrip("<"))
        offsets.append(int(f.offset))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    if msg.height > 1:
        rows = data[: msg.row_step * msg.height].reshape(msg.height, msg.row_step)[:, : msg.width * step]
        data = np.ascontiguousarray(rows).reshape(-1)
    rec = data[: n * step].view(dtype)
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float32)
    return pts[np.all(np.isfinite(pts), axis=1)]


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
        return cube_from_carrier(msg.data, int(msg.height), int(msg.width), str(msg.encoding), int(msg.step),
                                 int(msg.is_bigendian), config)
    if msgtype == XWR_RADAR_FRAME_FULL_TYPE:
        return _cube_from_xwr(msg, config)
    if msgtype == COLORADAR_CUBE_TYPE:
        return _cube_from_coloradar(msg, config)
    raise AdcFormatError(f"msgtype: {msgtype!r} is not a supported radar type {list(_RADAR_TYPES)}")


# -- reading ----------------------------------------------------------------------------------
def _bag_errors() -> tuple[type[BaseException], ...]:
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError

    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, sqlite3.Error, struct.error, EOFError,
            OSError, KeyError, IndexError, ValueError, AssertionError)


def _resolve_config(bag: Path, reader, config: RadarConfig | str | Path | None, config_conn) -> RadarConfig:
    """Explicit config, else the bag's config topic, else ``radar_config.yaml`` in / next to the bag."""
    if isinstance(config, RadarConfig):
        return config
    if config is not None:
        return load_radar_config(config)
    if config_conn is not None:
        for conn, _, raw in reader.messages(connections=[config_conn]):
            return radar_config_from_yaml(reader.deserialize(raw, conn.msgtype).data)
    for candidate in (bag / CONFIG_FILENAME, bag.parent / CONFIG_FILENAME):
        if candidate.is_file():
            return load_radar_config(candidate)
    raise BagError(
        f"bag {bag}: no radar config: pass config=..., or record a std_msgs/String YAML topic, "
        f"or put {CONFIG_FILENAME} beside the bag"
    )


def iter_radar_lidar_pairs(
    bag_path: str | Path | Sequence[str | Path],
    radar_topic: str = "/radar/adc",
    lidar_topic: str = "/lidar/points",
    tolerance_s: float = 0.05,
    config: RadarConfig | str | Path | None = None,
    config_topic: str = "/radar/config",
) -> Iterator[BagPair]:
    """Yield every radar frame of a ROS 1 or ROS 2 bag with the lidar scan nearest in header stamp.

    ``bag_path`` is a rosbag2 directory, a ROS 1 ``.bag`` file, or a list of ROS 1 files.
    Frames without a lidar scan within ``tolerance_s`` are skipped. ``config`` (a
    :class:`RadarConfig` or a config file path) overrides the config recorded in the bag.
    Raises :class:`BagError` for every problem with the bag.
    """
    from rosbags.highlevel import AnyReader

    paths = [Path(p) for p in ([bag_path] if isinstance(bag_path, (str, Path)) else bag_path)]
    name = ", ".join(str(p) for p in paths)
    if not tolerance_s >= 0:
        raise BagError(f"tolerance_s: expected >= 0, got {tolerance_s!r}")
    for p in paths:
        if not p.exists():
            raise BagError(f"bag {p}: no such file or directory")
    errors = _bag_errors()
    try:
        reader = AnyReader(paths, default_typestore=bag_typestore())
        reader.open()
    except errors as exc:
        raise BagError(f"bag {name}: cannot open: {exc}") from None
    try:
        yield from _pairs(reader, paths[0], name, radar_topic, lidar_topic, tolerance_s, config, config_topic)
    except errors as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(f"bag {name}: cannot read: {type(exc).__name__}: {exc}") from None
    finally:
        try:
            reader.close()
        except errors:
            pass


def _pairs(reader, bag: Path, name: str, radar_topic: str, lidar_topic: str, tolerance_s: float, config, config_topic) -> Iterator[BagPair]:
    by_topic: dict[str, list] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, []).append(conn)
    for topic, what in ((radar_topic, "radar"), (lidar_topic, "lidar")):
        if topic not in by_topic:
            raise BagError(f"bag {name}: no {what} topic {topic!r}; topics: {sorted(by_topic)}")
    radar_conns = by_topic[radar_topic]
    for conn in radar_conns:
        if conn.msgtype not in _RADAR_TYPES:
            raise BagError(f"bag {name}: radar topic {radar_topic!r} has type {conn.msgtype!r}; supported: {list(_RADAR_TYPES)}")
    for conn in by_topic[lidar_topic]:
        if conn.msgtype != _CLOUD:
            raise BagError(f"bag {name}: lidar topic {lidar_topic!r} has type {conn.msgtype!r}; expected {_CLOUD}")
    config_conn = next((c for c in by_topic.get(config_topic, []) if c.msgtype == "std_msgs/msg/String"), None)
    try:
        cfg = _resolve_config(bag, reader, config, config_conn)
    except ConfigError as exc:
        raise BagError(f"bag {name}: radar config: {exc}") from None

    # Pass 1: all lidar scans (small), sorted by header stamp.
    scans: list[tuple[int, np.ndarray, str]] = []
    for conn, _, raw in reader.messages(connections=by_topic[lidar_topic]):
        msg = reader.deserialize(raw, conn.msgtype)
        scans.append((_stamp_ns(msg), points_from_pointcloud2(msg), str(msg.header.frame_id)))
    scans.sort(key=lambda s: s[0])
    stamps = [s[0] for s in scans]
    tol_ns = int(round(tolerance_s * 1e9))

    # Pass 2: stream radar frames.
    for conn, _, raw in reader.messages(connections=radar_conns):
        msg = reader.deserialize(raw, conn.msgtype)
        stamp = _stamp_ns(msg)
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
