"""Writing ROS 2 Jazzy bags with rosbags: one writer, used by the simulator and by the bag replay.

:class:`BagWriter` owns what every bag we write shares: refusing an existing path, the storage
choice (``mcap`` or ``sqlite3``), the typestore of :func:`radarsfd_core.io.bags.bag_typestore`,
latched (transient-local) topics, headers, and one :class:`~radarsfd_core.errors.BagError` for
every problem. The message payloads come from :mod:`radarsfd_core.io.messages`, the same
layouts the rclpy node publishes. On top of it:

- :class:`SimBagWriter`, a simulated recording (topics in :class:`BagTopics`):

  ============== ============================ =====================================================
  /radar/adc     sensor_msgs/msg/Image        one ADC frame: the 16SC2 carrier of
                                              :mod:`radarsfd_core.radar.adc` (frame ``radar``)
  /lidar/points  sensor_msgs/msg/PointCloud2  x, y, z, intensity float32, frame ``lidar``
  /tf_static     tf2_msgs/msg/TFMessage       base_link -> radar, base_link -> lidar (transient local)
  /tf            tf2_msgs/msg/TFMessage       odom -> base_link, one per frame
  /odom          nav_msgs/msg/Odometry        the same pose and its velocity
  /radar/config  std_msgs/msg/String          the :class:`RadarConfig` as YAML (transient local)
  ============== ============================ =====================================================

  Header stamps are the simulated capture times; the bag's log time equals the stamp. The radar
  config is also written as ``radar_config.yaml`` inside the bag directory.
- :class:`NodeOutputBagWriter`, the node's output topics (:data:`NODE_OUTPUT_TOPICS`) stamped
  with the input stamps: points (PointCloud2), occupancy (OccupancyGrid, transient local),
  the planar scan (LaserScan, what the node publishes on ``radarsfd/scan``, the input of 2-D SLAM
  such as slam_toolbox), the densified BEV (Image ``32FC1``). No transforms: those are the input
  recording's.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from radarsfd_core.errors import BagError
from radarsfd_core.io.bags import CONFIG_FILENAME, bag_typestore
from radarsfd_core.io.messages import (
    CloudPayload,
    GridPayload,
    ImagePayload,
    ScanPayload,
    adc_image_payload,
    bev_image_payload,
    laser_scan_payload,
    occupancy_grid_payload,
    xyzi_cloud_payload,
)
from radarsfd_core.radar.config import RadarConfig, radar_config_to_yaml
from radarsfd_core.radar.geometry import OccupancyGridArray

if TYPE_CHECKING:
    from radarsfd_core.radar.scan import ScanArray

__all__ = [
    "NODE_OUTPUT_TOPICS",
    "BagTopics",
    "BagWriter",
    "Mount",
    "NodeOutputBagWriter",
    "SimBagWriter",
    "Storage",
    "default_mounts",
]

Storage = Literal["mcap", "sqlite3"]
#: the node's output topics as an output bag records them (absolute names)
NODE_OUTPUT_TOPICS = {"points": "/radarsfd/points", "occupancy": "/radarsfd/occupancy", "scan": "/radarsfd/scan",
                      "bev": "/radarsfd/bev"}
_IMAGE = "sensor_msgs/msg/Image"
_CLOUD = "sensor_msgs/msg/PointCloud2"
_GRID = "nav_msgs/msg/OccupancyGrid"
_SCAN = "sensor_msgs/msg/LaserScan"
_TF = "tf2_msgs/msg/TFMessage"
_ODOM = "nav_msgs/msg/Odometry"
_STRING = "std_msgs/msg/String"


class BagWriter:
    """A ROS 2 Jazzy bag being written: a context manager, refusing existing paths.

    ``add_topic`` (inside the ``with``) declares a topic under a key; ``write(key, msg, stamp_ns)``
    serialises a message of the typestore (:attr:`types`) with log time ``stamp_ns``.
    """

    def __init__(self, path: str | Path, storage: Storage = "mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"bag {self.path}: exists already; refusing to overwrite")
        plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise BagError(f"storage: expected 'mcap' or 'sqlite3', got {storage!r}")
        self.store = bag_typestore()
        self.types = self.store.types
        self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=plugins[storage])
        self._topics: dict[str, tuple[Any, str]] = {}
        self.bytes_written = 0

    def __enter__(self) -> "BagWriter":
        try:
            self._writer.open()
        except Exception as exc:  # rosbags WriterError, OSError
            raise BagError(f"bag {self.path}: cannot create: {exc}") from None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # also after an error: closing writes the metadata that makes a partial bag readable
        if exc_type is None or self._writer.storage:
            self._writer.close()

    def add_topic(self, key: str, topic: str, msgtype: str, latched: bool = False) -> None:
        """Declare ``topic`` of ``msgtype``; ``latched`` offers transient-local QoS (late joiners get the last)."""
        qos = _latched_qos() if latched else None
        extra = {"offered_qos_profiles": qos} if qos else {}
        self._topics[key] = (self._writer.add_connection(topic, msgtype, typestore=self.store, **extra), msgtype)

    def write(self, key: str, msg: Any, stamp_ns: int) -> None:
        """Serialise ``msg`` on the topic declared as ``key``, at log time ``stamp_ns``."""
        connection, msgtype = self._topics[key]
        raw = self.store.serialize_cdr(msg, msgtype)
        self._writer.write(connection, int(stamp_ns), raw)
        self.bytes_written += len(raw)

    # -- message construction from payloads ------------------------------------------------------
    def header(self, stamp_ns: int, frame_id: str):
        """``std_msgs/Header`` for a stamp in nanoseconds."""
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self.types["std_msgs/msg/Header"](stamp=self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                                 frame_id=frame_id)

    def cloud(self, payload: CloudPayload, header):
        """``PointCloud2`` from a :class:`CloudPayload`."""
        t = self.types
        fields = [t["sensor_msgs/msg/PointField"](**f._asdict()) for f in payload.fields]
        values = payload._asdict()
        values.update(fields=fields, data=np.frombuffer(payload.data, dtype=np.uint8))
        return t[_CLOUD](header=header, **values)

    def image(self, payload: ImagePayload, header):
        """``Image`` from an :class:`ImagePayload`."""
        values = payload._asdict()
        values["data"] = np.frombuffer(payload.data, dtype=np.uint8)
        return self.types[_IMAGE](header=header, **values)

    def grid(self, payload: GridPayload, header):
        """``OccupancyGrid`` from a :class:`GridPayload` (identity origin orientation, load time = stamp)."""
        t = self.types
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=payload.origin_x, y=payload.origin_y, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        info = t["nav_msgs/msg/MapMetaData"](map_load_time=header.stamp, resolution=payload.resolution,
                                             width=payload.width, height=payload.height, origin=pose)
        return t[_GRID](header=header, info=info, data=np.frombuffer(payload.data, dtype=np.int8))

    def laser_scan(self, payload: ScanPayload, header):
        """``LaserScan`` from a :class:`ScanPayload`."""
        return self.types[_SCAN](header=header, **payload._asdict())


def _latched_qos():
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(sec=0, nsec=0)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, zero, zero,
                QosLiveliness.AUTOMATIC, zero, False)]


# -- simulated recordings ---------------------------------------------------------------------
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


class SimBagWriter:
    """Writes a simulated recording (module docstring); a context manager, refusing existing paths.

    ``write_frame`` takes one frame's data; static transforms and the config are written with the
    first frame's stamp.
    """

    def __init__(
        self,
        path: str | Path,
        config: RadarConfig,
        storage: Storage = "mcap",
        topics: BagTopics = BagTopics(),
        mounts: tuple[Mount, Mount] | None = None,
    ):
        self.bag = BagWriter(path, storage)
        self.path = self.bag.path
        self.config = config
        self.topics = topics
        self.mounts = default_mounts() if mounts is None else mounts
        self._static_done = False
        self.frames_written = 0

    @property
    def bytes_written(self) -> int:
        """Serialised message bytes so far."""
        return self.bag.bytes_written

    def __enter__(self) -> "SimBagWriter":
        bag, tp = self.bag.__enter__(), self.topics
        bag.add_topic("radar", tp.radar, _IMAGE)
        bag.add_topic("lidar", tp.lidar, _CLOUD)
        bag.add_topic("tf_static", tp.tf_static, _TF, latched=True)
        bag.add_topic("tf", tp.tf, _TF)
        bag.add_topic("odom", tp.odom, _ODOM)
        bag.add_topic("config", tp.config, _STRING, latched=True)
        return self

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
        bag, t = self.bag, self.bag.types
        radar_mount, lidar_mount = self.mounts
        if not self._static_done:
            transforms = [self._transform(stamp_ns, "base_link", m.frame_id, m.xyz, m.yaw) for m in self.mounts]
            bag.write("tf_static", t[_TF](transforms=transforms), stamp_ns)
            bag.write("config", t[_STRING](data=radar_config_to_yaml(self.config)), stamp_ns)
            self._static_done = True
        bag.write("radar", bag.image(adc_image_payload(cube), bag.header(stamp_ns, radar_mount.frame_id)), stamp_ns)
        try:
            cloud = xyzi_cloud_payload(np.asarray(lidar_points, dtype=np.float32).reshape(-1, 3), lidar_intensity)
        except ValueError as exc:
            raise BagError(f"lidar scan at {stamp_ns} ns: {exc}") from None
        bag.write("lidar", bag.cloud(cloud, bag.header(stamp_ns, lidar_mount.frame_id)), stamp_ns)
        bag.write("odom", self._odometry(stamp_ns, base_xy, base_yaw, velocity_xy, yaw_rate), stamp_ns)
        tf = self._transform(stamp_ns, "odom", "base_link", (base_xy[0], base_xy[1], 0.0), base_yaw)
        bag.write("tf", t[_TF](transforms=[tf]), stamp_ns)
        self.frames_written += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        self.bag.__exit__(exc_type, exc, tb)
        if exc_type is None:
            (self.path / CONFIG_FILENAME).write_text(radar_config_to_yaml(self.config), encoding="utf-8")

    def _quaternion(self, yaw: float):
        return self.bag.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))

    def _transform(self, stamp_ns: int, parent: str, child: str, xyz, yaw: float):
        t = self.bag.types
        return t["geometry_msgs/msg/TransformStamped"](
            header=self.bag.header(stamp_ns, parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
                rotation=self._quaternion(yaw),
            ),
        )

    def _odometry(self, stamp_ns: int, xy, yaw: float, velocity_xy, yaw_rate: float):
        t = self.bag.types
        c, s = np.cos(yaw), np.sin(yaw)
        vx, vy = float(velocity_xy[0]), float(velocity_xy[1])
        return t[_ODOM](
            header=self.bag.header(stamp_ns, "odom"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=float(xy[0]), y=float(xy[1]), z=0.0),
                    orientation=self._quaternion(yaw),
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


# -- the node's outputs -----------------------------------------------------------------------
class NodeOutputBagWriter:
    """Writes the node's output topics (:data:`NODE_OUTPUT_TOPICS`), one set per frame; a context manager."""

    def __init__(self, path: str | Path, storage: Storage = "mcap"):
        self.bag = BagWriter(path, storage)
        self.path = self.bag.path

    def __enter__(self) -> "NodeOutputBagWriter":
        bag = self.bag.__enter__()
        bag.add_topic("points", NODE_OUTPUT_TOPICS["points"], _CLOUD)
        bag.add_topic("occupancy", NODE_OUTPUT_TOPICS["occupancy"], _GRID, latched=True)
        bag.add_topic("scan", NODE_OUTPUT_TOPICS["scan"], _SCAN)
        bag.add_topic("bev", NODE_OUTPUT_TOPICS["bev"], _IMAGE)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.bag.__exit__(exc_type, exc, tb)

    def write_frame(self, stamp_ns: int, frame_id: str, points: np.ndarray, intensity: np.ndarray,
                    occupancy: OccupancyGridArray, bev: np.ndarray, *, scan: ScanArray | None = None,
                    scan_time_s: float = 0.0) -> None:
        """One frame's points + confidence, occupancy grid, scan and float BEV, all stamped ``stamp_ns``.

        ``scan``: the frame's :func:`~radarsfd_core.radar.scan.scan_from_polar`, ``scan_time_s`` the
        radar's frame period (as the node publishes them); ``None`` writes no scan for this frame.
        """
        bag = self.bag
        header = bag.header(stamp_ns, frame_id)
        bag.write("points", bag.cloud(xyzi_cloud_payload(points, intensity), header), stamp_ns)
        bag.write("occupancy", bag.grid(occupancy_grid_payload(occupancy), header), stamp_ns)
        if scan is not None:
            bag.write("scan", bag.laser_scan(laser_scan_payload(scan, scan_time_s), header), stamp_ns)
        bag.write("bev", bag.image(bev_image_payload(np.asarray(bev, dtype=np.float32)), header), stamp_ns)
