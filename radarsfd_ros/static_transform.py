"""``static_transform``: publish one fixed transform parent -> child on ``/tf_static`` and keep it latched.

The bringup launch uses ``tf2_ros static_transform_publisher`` where tf2_ros is installed (every
desktop Jazzy) and this node where it is not but ``tf2_msgs`` is (a pip-installed ROS runtime):
the same message, QoS (reliable, transient local, depth 1) and arguments::

    ros2 run radarsfd_ros static_transform --x 0.1 --z 0.2 --yaw 0 --frame-id base_link --child-frame-id radar

Angles are radians, fixed-axis roll about x, then pitch about y, then yaw about z (tf2's
``setRPY``, REP-103).
"""

from __future__ import annotations

import argparse
import math
import sys

import rclpy
from geometry_msgs.msg import TransformStamped
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["TF_STATIC_QOS", "build_parser", "main", "quaternion_from_rpy"]

#: what tf2_ros's StaticTransformBroadcaster uses
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll), as tf2's ``Quaternion::setRPY``."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="static_transform", description=__doc__.split("\n\n")[0])
    for axis in ("x", "y", "z"):
        p.add_argument(f"--{axis}", type=float, default=0.0, help=f"translation along {axis}, metres")
    for angle in ("roll", "pitch", "yaw"):
        p.add_argument(f"--{angle}", type=float, default=0.0, help=f"{angle}, radians")
    p.add_argument("--frame-id", required=True, help="parent frame, e.g. base_link")
    p.add_argument("--child-frame-id", required=True, help="child frame, e.g. radar")
    return p


def _finite(args: argparse.Namespace) -> None:
    for name in ("x", "y", "z", "roll", "pitch", "yaw"):
        if not math.isfinite(getattr(args, name)):
            raise ValueError(f"--{name}: expected a finite number, got {getattr(args, name)}")
    if not args.frame_id or not args.child_frame_id or args.frame_id == args.child_frame_id:
        raise ValueError(f"--frame-id / --child-frame-id: expected two different non-empty frames, "
                         f"got {args.frame_id!r} -> {args.child_frame_id!r}")


def main(argv: list[str] | None = None) -> int:
    """Entry point; ``--ros-args ...`` go to rclpy, the rest to argparse. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = build_parser().parse_args(argv[: len(argv) - len(ros_args)])
    try:
        _finite(args)
    except ValueError as exc:
        print(f"static_transform: error: {exc}", file=sys.stderr)
        return 2
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        print("static_transform: error: tf2_msgs is not installed here; install ros-jazzy-tf2-msgs, or use "
              "`ros2 run tf2_ros static_transform_publisher` where tf2_ros exists", file=sys.stderr)
        return 1
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = None
    try:
        node = rclpy.create_node("static_transform")
        msg = TransformStamped()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id, msg.child_frame_id = args.frame_id, args.child_frame_id
        t, q = msg.transform.translation, msg.transform.rotation
        t.x, t.y, t.z = args.x, args.y, args.z
        q.x, q.y, q.z, q.w = quaternion_from_rpy(args.roll, args.pitch, args.yaw)
        node.create_publisher(TFMessage, "/tf_static", TF_STATIC_QOS).publish(TFMessage(transforms=[msg]))
        node.get_logger().info(f"/tf_static: {args.frame_id} -> {args.child_frame_id} xyz ({args.x}, {args.y}, "
                               f"{args.z}) rpy ({args.roll}, {args.pitch}, {args.yaw})")
        rclpy.spin(node)  # transient local: late subscribers get it while this process lives
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
