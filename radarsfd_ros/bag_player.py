"""``bag_player BAG``: publish a recorded bag with ``/clock``, a small stand-in for ``ros2 bag play --clock``.

Reads ROS 1 or ROS 2 bags with rosbags, and publishes every topic whose message type this ROS
installation knows (``sensor_msgs/msg/Image`` radar frames, ``PointCloud2`` lidar, ``/tf`` ...;
others are skipped with a note) at the recorded pace scaled by ``--rate``, re-serialised as CDR.
``/clock`` follows the bag's log time, so a node started with ``use_sim_time:=true`` sees the
recording's time::

    ros2 run radarsfd_ros densify_node --ros-args -p use_sim_time:=true &
    ros2 run radarsfd_ros bag_player /tmp/corridor_bag --rate 0.5

Topics keep their recorded names (``/radar/adc`` is what the node's relative ``radar/adc``
resolves to in the root namespace); ``--topics`` limits the set. ``/tf_static`` and
``/radar/config`` are published transient-local, everything else reliable, keep last 10.

Large raw frames: unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` is already set, the player takes up
the shipped ``config/fastdds_large_frames.xml`` (16 MB shared-memory segment, see
:mod:`radarsfd_ros.fastdds`), without which Fast DDS delivers only part of the 1.5 MB frames;
``--fastdds-profile ''`` turns that off. Playback starts once a subscriber has matched (up to
``--wait-subscribers`` seconds), and the player exits only after reliable subscribers have
acknowledged the last message (up to 10 s), so a slow subscriber still gets the end of the bag.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from radarsfd_core.errors import BagError, ConfigError
from radarsfd_ros.fastdds import large_frames_profile, use_profile

__all__ = ["BagPlayer", "build_parser", "main", "ros_message_class"]

LATCHED_TOPICS = ("/tf_static", "/radar/config")
#: /clock messages per second while waiting for the next recorded message
CLOCK_RATE_HZ = 100.0
#: seconds the player waits, after its last message, for reliable subscribers to acknowledge it
ACK_TIMEOUT_S = 10.0
#: seconds between finding a subscriber and the first message: the subscriber's side of the match
#: can lag behind the publisher's, and a volatile reader ignores what was sent before it matched
DISCOVERY_SETTLE_S = 0.5


def ros_message_class(msgtype: str):
    """``pkg/msg/Name`` -> the rclpy message class, or None when the package is not installed."""
    pkg, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        return None


class BagPlayer(Node):
    """Publishes one bag's messages and /clock (see the module docstring)."""

    def __init__(self, bag: Path, rate: float = 1.0, topics: list[str] | None = None, loop: bool = False,
                 clock: bool = True):
        super().__init__("bag_player")
        from rosbags.highlevel import AnyReader

        from radarsfd_core.io.bags import bag_typestore

        if not rate > 0:
            raise BagError(f"rate: expected > 0, got {rate}")
        self.bag, self.rate, self.loop = bag, rate, loop
        self.store = bag_typestore()
        try:
            self.reader = AnyReader([bag], default_typestore=self.store)
            self.reader.open()
        except Exception as exc:  # rosbags raises several types; one message for all
            raise BagError(f"bag {bag}: cannot open: {exc}") from None
        self.connections = []
        self.publishers_by_topic = {}
        for conn in self.reader.connections:
            if topics and conn.topic not in topics:
                continue
            cls = ros_message_class(conn.msgtype)
            if cls is None:
                self.get_logger().warn(f"skipping {conn.topic}: message type {conn.msgtype} is not installed")
                continue
            if conn.topic not in self.publishers_by_topic:
                qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
                if conn.topic in LATCHED_TOPICS:
                    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
                self.publishers_by_topic[conn.topic] = self.create_publisher(cls, conn.topic, qos)
            self.connections.append(conn)
        if not self.connections:
            raise BagError(f"bag {bag}: none of its topics can be published here")
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if clock else None
        self.published = 0

    def _publish_clock(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
            self.clock_pub.publish(msg)

    def play(self) -> int:
        """Publish the bag (again and again with ``loop``); returns the number of messages published."""
        while True:
            start_wall, start_bag = None, None
            for conn, t_ns, raw in self.reader.messages(connections=self.connections):
                if start_wall is None:
                    start_wall, start_bag = time.monotonic(), t_ns
                due = start_wall + (t_ns - start_bag) / 1e9 / self.rate
                while (wait := due - time.monotonic()) > 0:  # keep /clock moving between messages
                    self._publish_clock(start_bag + (time.monotonic() - start_wall) * self.rate * 1e9)
                    time.sleep(min(wait, 1.0 / CLOCK_RATE_HZ))
                self._publish_clock(t_ns)
                msg = self.reader.deserialize(raw, conn.msgtype)
                self.publishers_by_topic[conn.topic].publish(self.store.serialize_cdr(msg, conn.msgtype).tobytes())
                self.published += 1
            if not self.loop or not rclpy.ok():
                self.wait_for_acks()
                return self.published

    def wait_for_acks(self, timeout_s: float = ACK_TIMEOUT_S) -> bool:
        """Wait until reliable subscribers acknowledged every message: exiting earlier drops what they lack."""
        end = time.monotonic() + timeout_s
        return all(pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic())))
                   for pub in self.publishers_by_topic.values())

    def destroy_node(self) -> None:
        self.reader.close()
        super().destroy_node()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bag_player", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, help="rosbag2 directory or ROS 1 .bag file")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1.0)")
    p.add_argument("--topics", nargs="+", default=None, help="only these topics (default: all publishable)")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    p.add_argument("--wait-subscribers", type=float, default=2.0,
                   help="seconds to wait for any subscriber before playing (default 2)")
    default_profile = large_frames_profile()
    p.add_argument("--fastdds-profile", default=str(default_profile or ""),
                   help="Fast DDS profile for large frames when FASTRTPS_DEFAULT_PROFILES_FILE is unset "
                        f"(default: the shipped {default_profile or 'profile, not found here'}; '' = none)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; ``--ros-args ...`` go to rclpy, the rest to argparse."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = build_parser().parse_args(argv[: len(argv) - len(ros_args)])
    try:
        use_profile(args.fastdds_profile)  # before rclpy.init: Fast DDS reads it with the first participant
    except ConfigError as exc:
        print(f"bag_player: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = None
    try:
        node = BagPlayer(args.bag, rate=args.rate, topics=args.topics, loop=args.loop, clock=not args.no_clock)
        end = time.monotonic() + args.wait_subscribers
        while time.monotonic() < end and not any(p.get_subscription_count() for p in node.publishers_by_topic.values()):
            time.sleep(0.05)
        if any(p.get_subscription_count() for p in node.publishers_by_topic.values()):
            time.sleep(DISCOVERY_SETTLE_S)
        n = node.play()
        node.get_logger().info(f"published {n} messages from {args.bag}")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BagError as exc:
        print(f"bag_player: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
