"""One radar of a densify node: its inputs, its outputs, its health and the frame it has waiting.

A node densifies one radar (no ``radars`` parameter: topics ``radar/adc`` -> ``radarsfd/points``
as always) or several (``radars: [front, left]``: topics under each radar's namespace,
``front/radar/adc`` -> ``front/radarsfd/points``). Each radar is a :class:`RadarChannel`; the
node's one model and one worker thread serve them all (:class:`radarsfd_ros.densify_node.Densifier`).

A channel's subscription callbacks only decode and validate (a bad frame is rejected there and
never displaces a good one) and leave the frame in the channel's single slot: a frame arriving
while the slot is full replaces the waiting one, which counts as dropped (latest frame wins per
radar), so latency stays bounded and memory flat whatever the input rate.
"""

from __future__ import annotations

import re
import time
from collections import deque
from typing import TYPE_CHECKING, Any, Callable, NamedTuple

import numpy as np
from sensor_msgs.msg import Image, LaserScan, PointCloud2
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from radarsfd_core.errors import ConfigError
from radarsfd_core.frame_processing import FrameResult
from radarsfd_core.radar.config import RadarConfig
from radarsfd_core.radar.scan import first_kept_range_m, scan_from_polar
from radarsfd_ros.conversions import (
    bev_from_image,
    cube_from_image,
    image_from_bev,
    laser_scan_from_array,
    occupancy_grid_from_array,
    pointcloud2_from_points,
)
from radarsfd_ros.driver_inputs import stamped_header
from radarsfd_ros.frame_health import FrameHealth
from radarsfd_ros.input_qos import InputSubscription
from radarsfd_ros.radar_list import Radar

if TYPE_CHECKING:
    from radarsfd_ros.densify_node import Densifier

__all__ = ["BEV_QOS", "FALLBACK_FRAME_ID", "OCCUPANCY_QOS", "POINTS_QOS", "PendingFrame", "RadarChannel"]

#: frame used when neither the input nor a frame parameter names one
FALLBACK_FRAME_ID = "radar"
#: seconds between two error logs of the same rejection kind
ERROR_THROTTLE_S = 2.0
#: distinct throttled error kinds remembered
_MAX_THROTTLE_KEYS = 256
#: seconds of arrivals used for the input rate and the frame-loss fraction
RATE_WINDOW_S = 5.0
#: recent frames whose batch sizes /diagnostics reports (``batch_size_mean``)
BATCH_WINDOW_FRAMES = 100

POINTS_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
BEV_QOS = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
OCCUPANCY_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class PendingFrame(NamedTuple):
    """A validated frame waiting for the worker."""

    kind: str  # "adc" or "bev"
    data: np.ndarray  # cube (chirp, rx, sample) or radar BEV (256, 64)
    header: Header
    received: float  # time.monotonic() at arrival


#: ``create_publisher``-like callable: the plain node's, or the lifecycle node's lifecycle publishers
PublisherFactory = Callable[..., Any]


class RadarChannel:
    """One radar's subscriptions, publishers, :class:`FrameHealth` and waiting frame (module docstring)."""

    def __init__(self, densifier: "Densifier", spec: Radar, radar_config: RadarConfig):
        self.densifier = densifier
        self.node = densifier.node
        self.spec = spec
        self.radar_config = radar_config  # replaced by a driver's chirp info (driver_inputs) when not fixed
        self.frame_id = spec.frame_id  # the single radar's follows the runtime ``frame_id`` parameter
        self.health = FrameHealth(radar_config.frame_period_s, time.monotonic(), rate_window_s=RATE_WINDOW_S,
                                  input_timeout_s=float(self.node.get_parameter("input_timeout_s").value),
                                  topics=self.input_topics)
        self.pending: PendingFrame | None = None  # guarded by densifier.cv
        self.inputs: list[Any] = []
        self.points_pub = self.occupancy_pub = self.bev_pub = self.scan_pub = None
        self.last_timings: dict[str, float] = {}
        #: radars' frames that went through the model with this one's, of its recent frames
        self.batch_sizes: deque[int] = deque(maxlen=BATCH_WINDOW_FRAMES)
        self.last_frame_id = ""  # frame of the latest output, for the diagnostics
        self._last_logged: dict[str, float] = {}

    # ------------------------------------------------------------------ names
    @property
    def label(self) -> str:
        """How logs and diagnostics name this radar ("" for a node's only radar)."""
        return self.spec.name

    def topic(self, relative: str) -> str:
        """A radar-relative topic name under this radar's namespace."""
        if relative.startswith("/") or not self.spec.namespace:
            return relative
        return f"{self.spec.namespace.strip('/')}/{relative}"

    @property
    def input_topics(self) -> tuple[str, str]:
        return self.spec.adc_topic, self.spec.heatmap_topic

    def input_topic(self, kind: str) -> str:
        """The input a frame of ``kind`` (``adc`` or ``bev``, :class:`PendingFrame`) came on, for messages."""
        return self.spec.adc_topic if kind == "adc" else self.spec.heatmap_topic

    def _say(self, text: str) -> str:
        return f"{self.label}: {text}" if self.label else text

    # ------------------------------------------------------------------ topics
    def open_outputs(self, create_publisher: PublisherFactory) -> None:
        self.points_pub = create_publisher(PointCloud2, self.topic("radarsfd/points"), POINTS_QOS)
        self.occupancy_pub = create_publisher(OccupancyGrid, self.topic("radarsfd/occupancy"), OCCUPANCY_QOS)
        self.bev_pub = create_publisher(Image, self.topic("radarsfd/bev"), BEV_QOS)
        self.scan_pub = create_publisher(LaserScan, self.topic("radarsfd/scan"), POINTS_QOS)

    def close_outputs(self, destroy_publisher: Callable[[Any], Any]) -> None:
        for pub in (self.points_pub, self.occupancy_pub, self.bev_pub, self.scan_pub):
            if pub is not None:
                destroy_publisher(pub)
        self.points_pub = self.occupancy_pub = self.bev_pub = self.scan_pub = None

    def open_inputs(self, reliability: str) -> None:
        """Every input subscription of this radar (the one place they are made), QoS matched to the publishers."""
        from radarsfd_ros.driver_inputs import open_driver_inputs

        adc, heatmap = self.input_topics
        self.inputs = [
            InputSubscription(self.node, Image, adc, self._on_adc, reliability),
            InputSubscription(self.node, Image, heatmap, self._on_heatmap, reliability),
            *open_driver_inputs(self),  # a driver's own message types (radarsfd_ros.driver_inputs)
        ]

    def close_inputs(self) -> None:
        for sub in self.inputs:
            if isinstance(sub, InputSubscription):
                sub.destroy()
            else:
                self.node.destroy_subscription(sub)
        self.inputs = []
        self.health.reset_stream()

    def matched_publishers(self) -> tuple[int, str]:
        """(publishers matched on the frame inputs, their QoS in words) for the diagnostics."""
        subs = [s for s in self.inputs if isinstance(s, InputSubscription)]
        count = sum(s.publisher_count for s in subs)
        return count, "; ".join(s.describe() for s in subs if s.publisher_count)

    # ------------------------------------------------------------------ input
    def reject(self, topic: str, exc: Exception) -> None:
        """Count and log (throttled per problem) a frame that cannot be used; it displaces nothing."""
        text = self._say(f"{topic}: frame rejected: {exc}")
        self.health.rejected_frame(topic, text)
        # throttled per topic and problem (the message without its numbers), so each kind shows up
        self.log_throttled(f"{topic}/{re.sub(r'[-+.0-9e]+', '#', str(exc))[:80]}", text)

    def log_throttled(self, key: str, text: str) -> None:
        now = time.monotonic()
        if len(self._last_logged) > _MAX_THROTTLE_KEYS:  # keys hold sender-chosen text: keep the dict bounded
            self._last_logged.clear()
        if now - self._last_logged.get(key, -np.inf) >= ERROR_THROTTLE_S:
            self._last_logged[key] = now
            self.node.get_logger().error(text)

    def submit(self, kind: str, data: np.ndarray, header: Header, received: float) -> None:
        """Leave a validated frame (``kind`` ``adc`` or ``bev``) for the worker (latest frame wins: a waiting
        one counts as dropped)."""
        try:  # the stamp policy: an output is never stamped 0
            header = stamped_header(self.node, header, str(self.node.get_parameter("stamp_source").value))
        except ConfigError as exc:
            self.reject(self.input_topic(kind), exc)
            return
        self.densifier.offer(self, PendingFrame(kind, data, header, received))

    def _on_adc(self, msg: Image) -> None:
        received = time.monotonic()
        self.health.arrived(received, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        try:
            cube = cube_from_image(msg, self.radar_config)
        except ValueError as exc:
            self.reject(self.input_topics[0], exc)
            return
        self.submit("adc", cube, msg.header, received)

    def _on_heatmap(self, msg: Image) -> None:
        received = time.monotonic()
        self.health.arrived(received)
        try:
            bev = bev_from_image(msg)
        except ValueError as exc:
            self.reject(self.input_topics[1], exc)
            return
        self.submit("bev", bev, msg.header, received)

    # ------------------------------------------------------------------ output
    def publish(self, result: FrameResult, frame: PendingFrame, publish_bev: bool, publish_scan: bool) -> Header | None:
        """Publish one densified frame; returns the outputs' header (None when the outputs are closed)."""
        frame_id = self.frame_id or frame.header.frame_id or FALLBACK_FRAME_ID
        header = Header(stamp=frame.header.stamp, frame_id=frame_id)
        if self.points_pub is None:  # outputs closed while the frame was in hand
            return None
        self.points_pub.publish(pointcloud2_from_points(result.points, result.intensity, header))
        self.occupancy_pub.publish(occupancy_grid_from_array(result.occupancy, header))
        if publish_scan:
            scan = scan_from_polar(result.polar_uint8, result.intensity, result.settings.field_of_view_deg,
                                   first_kept_range_m(self.radar_config))
            self.scan_pub.publish(laser_scan_from_array(scan, header, self.radar_config.frame_period_s))
        if publish_bev:
            self.bev_pub.publish(image_from_bev(result.bev, header))
        self.health.processed_frame((time.monotonic() - frame.received) * 1e3)
        self.last_timings = dict(result.timings._asdict(), points=len(result.points))
        self.last_frame_id = frame_id
        return header

    def failed(self, topic: str, exc: Exception) -> None:
        """A frame the worker could not densify: /diagnostics says ERROR until the next good one."""
        text = self._say(f"{topic}: processing failed: {type(exc).__name__}: {exc}")
        self.health.failed_frame(text)
        self.log_throttled(f"worker/{type(exc).__name__}", text)

    # ------------------------------------------------------------------ diagnostics
    def status(self, now: float) -> tuple[str, str, dict[str, Any]]:
        """(level, message, values) of this radar's /diagnostics status."""
        matched, qos = self.matched_publishers()
        status = self.health.status(now, inputs=" or ".join(self.input_topics), matched_publishers=matched,
                                    input_qos=qos)
        values = dict(status.values)
        values.update({f"last_{key}": value for key, value in self.last_timings.items()})
        sizes = list(self.batch_sizes)
        values.update(batch_size_last=sizes[-1] if sizes else 0,
                      batch_size_mean=float(np.mean(sizes)) if sizes else 0.0,
                      frames_batched=sum(1 for n in sizes if n > 1))  # of the last BATCH_WINDOW_FRAMES
        if self.label:
            values.update(radar=self.label, frame_id=self.last_frame_id or self.frame_id or "(input's)")
        return status.level, status.message, values
