"""``radarsfd/fused_occupancy``: every radar's occupancy grid placed in ``fused_frame`` and combined in log-odds.

The combination is :class:`radarsfd_core.radar.fusion.OccupancyFusion` (a cell one radar sees free
and another occupied is weighed, not overwritten; unknown where no radar sees). Each radar's
transform ``fused_frame <- radar frame`` comes from its ``<name>.pose`` parameter when given, else
from ``/tf_static`` (:mod:`.tf_static_listener`), looked up for the frame its outputs carry. The
grid is published at the slowest radar's frame rate (or ``fused_rate_hz``), stamped with the newest
frame it holds; a radar without a frame for its ``input_timeout_s`` leaves the grid until it is
back. What the grid lacks (a radar without a transform, a stale radar, a transform that changed
while running) is said in its own /diagnostics status; the radars' own outputs never wait on it.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any, Callable, NamedTuple

import numpy as np
from nav_msgs.msg import OccupancyGrid
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Header

from radarsfd_core.io.transforms import TransformLookupError, rpy_from_matrix, transform_from_xyz_rpy
from radarsfd_core.radar.fusion import FusedGridSpec, OccupancyFusion
from radarsfd_core.radar.geometry import OccupancyGridArray
from radarsfd_ros.conversions import occupancy_grid_from_array
from radarsfd_ros.radar_channel import OCCUPANCY_QOS
from radarsfd_ros.tf_static_listener import StaticTransformListener

if TYPE_CHECKING:
    from radarsfd_ros.densify_node import Densifier
    from radarsfd_ros.radar_channel import RadarChannel

__all__ = ["FUSED_TOPIC", "FusedGrid"]

FUSED_TOPIC = "radarsfd/fused_occupancy"


class _Latest(NamedTuple):
    grid: OccupancyGridArray
    header: Header
    received: float  # time.monotonic()


def _pose_text(transform: np.ndarray) -> str:
    x, y, z = transform[:3, 3]
    roll, pitch, yaw = rpy_from_matrix(transform)
    return f"xyz ({x:.3f}, {y:.3f}, {z:.3f}) rpy ({roll:.3f}, {pitch:.3f}, {yaw:.3f})"


class FusedGrid:
    """The fused grid of a Densifier with a ``radars`` list (module docstring)."""

    def __init__(self, densifier: "Densifier"):
        self.node = densifier.node
        self.channels = densifier.channels
        param = lambda name: self.node.get_parameter(name).value  # noqa: E731
        self.frame = str(param("fused_frame")) or "base_link"
        size = float(param("fused_size_m"))
        self.fusion = OccupancyFusion(FusedGridSpec(float(param("fused_resolution_m")), size, size))
        rate = float(param("fused_rate_hz"))
        self.period_s = 1.0 / rate if rate > 0 else max(c.radar_config.frame_period_s for c in self.channels)
        self._lock = threading.Lock()
        self._latest: dict[str, _Latest] = {}
        #: what the grid lacked at the last tick, one line per radar left out (before the first: every radar)
        self._lacking = [f"{c.label}: no frame yet" for c in self.channels]
        self._changes: list[str] = []  # transform changes not yet reported in a status
        self._transforms: dict[str, np.ndarray] = {}  # the transform each radar was last placed with
        self.published = 0
        self._last_contributors: list[str] = []
        #: T_fused_radar of the radars with a pose parameter (fixed: computed once)
        self._fixed = {c.label: transform_from_xyz_rpy(c.spec.pose[:3], c.spec.pose[3:])
                       for c in self.channels if c.spec.pose is not None}
        self.listener: StaticTransformListener | None = None
        if len(self._fixed) < len(self.channels):
            self.listener = StaticTransformListener(self.node)
        self.pub = None
        self.timer = None

    # ------------------------------------------------------------------ topics
    def open(self, create_publisher: Callable[..., Any]) -> None:
        self.pub = create_publisher(OccupancyGrid, FUSED_TOPIC, OCCUPANCY_QOS)
        self.timer = self.node.create_timer(self.period_s, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def close(self, destroy_publisher: Callable[[Any], Any]) -> None:
        if self.timer is not None:
            self.node.destroy_timer(self.timer)
            self.timer = None
        if self.pub is not None:
            destroy_publisher(self.pub)
            self.pub = None

    def release(self) -> None:
        """Stop listening to /tf_static (the model is unloaded; a new load makes a new fused grid)."""
        if self.listener is not None:
            self.listener.destroy()
            self.listener = None

    def offer(self, channel: "RadarChannel", grid: OccupancyGridArray, header: Header) -> None:
        """A radar's newest grid (worker thread); the next tick places it."""
        with self._lock:
            self._latest[channel.label] = _Latest(grid, header, time.monotonic())

    # ------------------------------------------------------------------ fusing
    def _transform(self, channel: "RadarChannel", frame_id: str) -> tuple[np.ndarray | None, str]:
        """``(T_fused_radar, "")``, or ``(None, why not)``."""
        name = channel.label
        if name in self._fixed:
            return self._fixed[name], ""
        if not self.listener.available:
            return None, f"{name}: {self.listener.reason}"
        try:
            return self.listener.lookup(self.frame, frame_id), ""
        except TransformLookupError as exc:
            return None, (f"{name}: no transform {self.frame} <- {frame_id} on /tf_static ({exc}); publish "
                          f"it (static_transform_publisher) or give {name}.pose")

    def _place(self, name: str, latest: _Latest, transform: np.ndarray) -> None:
        """Give the fusion this radar's transform (warning when it changed while running) and grid."""
        previous = self._transforms.get(name)
        if self.fusion.set_transform(name, transform) and previous is not None:
            text = (f"transform {self.frame} <- {latest.header.frame_id} of radar {name} changed while running: "
                    f"now {_pose_text(transform)}, was {_pose_text(previous)}; the fused grid uses the new one")
            self.node.get_logger().warning(text)
            self._changes.append(text)
        self._transforms[name] = transform
        self.fusion.update(name, latest.grid)

    def publish(self) -> None:
        """One tick: place every fresh radar grid, fuse, publish (nothing until a radar contributes).

        The one place that decides which radars are in the grid; :meth:`status` reports its reasons.
        """
        if self.pub is None:
            return
        now = time.monotonic()
        with self._lock:
            latest = dict(self._latest)
        contributors, lacking, newest = [], [], None
        for channel in self.channels:
            name = channel.label
            entry = latest.get(name)
            if entry is None:
                why = f"{name}: no frame yet"
            elif now - entry.received > channel.health.input_timeout_s:
                why = f"{name}: no frame for {now - entry.received:.1f} s"
            else:
                transform, why = self._transform(channel, entry.header.frame_id)
            if why:
                lacking.append(why)
                if name in self._transforms:  # known to the fusion: its old grid leaves the map
                    self.fusion.forget(name)
                continue
            self._place(name, entry, transform)
            contributors.append(name)
            stamp = entry.header.stamp
            if newest is None or (stamp.sec, stamp.nanosec) > (newest.sec, newest.nanosec):
                newest = stamp
        self._last_contributors, self._lacking = contributors, lacking
        if not contributors:
            return
        msg = occupancy_grid_from_array(self.fusion.fused(), Header(stamp=newest, frame_id=self.frame))
        self.pub.publish(msg)
        self.published += 1

    # ------------------------------------------------------------------ diagnostics
    def status(self) -> tuple[str, str, str, str, dict[str, Any]]:
        """The fused grid's /diagnostics status: what it held and lacked at the last tick, and transform changes."""
        names = [c.label for c in self.channels]
        changes, self._changes = self._changes, []
        values: dict[str, Any] = {
            "frame_id": self.frame, "radars": ", ".join(names),
            "fusing": ", ".join(self._last_contributors) or "none", "grids_published": self.published,
            "period_s": self.period_s, "resolution_m": self.fusion.spec.resolution_m,
        }
        values.update({f"cells_covered.{k}": v for k, v in self.fusion.coverage().items()})
        problems = self._lacking + changes
        level = "warn" if problems else "ok"
        message = "; ".join(problems) if problems else f"fusing {', '.join(self._last_contributors)} in {self.frame}"
        return level, f"{self.node.get_name()}: fused occupancy", self.frame, message, values
