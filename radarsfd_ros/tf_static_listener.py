"""The fixed transforms on ``/tf_static``, kept in the package's own tree (:mod:`radarsfd_core.io.transforms`).

Why not tf2_ros: the fused grid needs only the radars' fixed mounts, and tf2_ros is not on PyPI
(a pip-installed ROS runtime has no tf2). tf2's own static listener does exactly this: subscribe
``/tf_static`` reliable, transient local, depth 100 (so a late node still gets every latched
publisher's transforms) and keep the latest edge per child frame. Where even ``tf2_msgs`` cannot
be imported, :attr:`StaticTransformListener.available` is False with the reason, and radars need
a ``pose`` parameter instead.
"""

from __future__ import annotations

import math
import threading
from typing import Any, Callable

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from radarsfd_core.io.transforms import StaticTransformTree, transform_from_quaternion

__all__ = ["TF_STATIC_LISTENER_QOS", "StaticTransformListener"]

#: what tf2_ros's static listener uses
TF_STATIC_LISTENER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


class StaticTransformListener:
    """``/tf_static`` into a :class:`StaticTransformTree`; ``on_change`` runs after each message that added edges."""

    def __init__(self, node: Node, on_change: Callable[[], None] | None = None):
        self.node = node
        self.tree = StaticTransformTree()
        self.on_change = on_change
        self._lock = threading.Lock()
        self.subscription: Any = None
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.available = False
            self.reason = ("tf2_msgs cannot be imported here, so /tf_static cannot be read (install "
                           "ros-jazzy-tf2-msgs, or give the radar a pose parameter)")
            return
        self.available, self.reason = True, ""
        self.subscription = node.create_subscription(TFMessage, "/tf_static", self._on_message, TF_STATIC_LISTENER_QOS)

    def _on_message(self, msg: Any) -> None:
        added = 0
        for t in msg.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            values = (tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w)
            norm = math.sqrt(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2)
            if not all(math.isfinite(v) for v in values) or abs(norm - 1.0) > 1e-3:
                self.node.get_logger().error(
                    f"/tf_static: {t.header.frame_id} -> {t.child_frame_id} ignored: expected a finite translation "
                    f"and a unit quaternion, got {values}")
                continue
            try:
                with self._lock:
                    self.tree.add(t.header.frame_id, t.child_frame_id,
                                  transform_from_quaternion((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w)))
                added += 1
            except ValueError as exc:
                self.node.get_logger().error(f"/tf_static: {exc}")
        if added and self.on_change is not None:
            self.on_change()

    def lookup(self, target: str, source: str) -> np.ndarray:
        """``T_target_source``; TransformLookupError naming the frames the tree has when there is no chain."""
        with self._lock:
            return self.tree.lookup(target, source)

    def destroy(self) -> None:
        if self.subscription is not None:
            self.node.destroy_subscription(self.subscription)
            self.subscription = None
