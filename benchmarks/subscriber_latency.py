"""Latency an external subscriber sees: raw ADC frame stamp -> arrival of the node's point cloud.

    .venv/bin/python benchmarks/subscriber_latency.py --frames 60 --out docs/results/subscriber_latency.json

``densify_node`` is started exactly as a user would, with NO parameters (so the default backend
and precision run); this process publishes the 1.57 MB AWR1843 16SC2 frame on ``/radar/adc`` with
a best-effort publisher under the shipped large-frame Fast DDS profile (the publisher-side fix of
docs/ros.md), stamped with the wall clock, at ``--rate`` Hz and measures ``arrival - header.stamp``
of every ``/radarsfd/points`` message. One frame is in flight at a time (the next waits for the
answer), so the figure is latency, not queueing.

The default rate is the radar's own: 1 / ``frame_period_s`` of the default radar config (20 Hz for
the RadarHD AWR1843 set-up), what a driver publishes. A sparser stream is slower per frame on an
otherwise idle CPU (the cores and ONNX Runtime's parked threads wake from idle for every frame;
docs/inference.md, "Subscriber latency"), so ``--rate 4`` gives a higher figure than the sensor's rate.

Compare the median with ``benchmarks/bench_end_to_end.py``'s on the
same machine. Loopback only, a private ROS_DOMAIN_ID.

The node's own view comes from its last ``/diagnostics`` status: ``latency_ms_p50`` (frame received
-> outputs published) and the stage medians of its last frame, so the report separates DDS transport
and message conversion (subscriber latency minus the node's) from the node's processing.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60, help="timed frames (after 5 warm-up)")
    parser.add_argument("--rate", type=float, default=None,
                        help="frames per second (default: the default radar config's frame rate, 20 Hz)")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    from radarsfd_core.radar.config import default_radar_config

    rate_hz = args.rate if args.rate is not None else 1.0 / default_radar_config().frame_period_s
    if not rate_hz > 0:
        parser.error(f"--rate: expected frames per second > 0, got {args.rate}")
    os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(REPO / "config" / "fastdds_large_frames.xml")

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import Image, PointCloud2
    from std_msgs.msg import Header

    from radarsfd_core.sim.point_targets import point_target_cube
    from radarsfd_ros.conversions import image_from_cube

    node_env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}  # the node at its defaults
    log = open("/tmp/subscriber_latency_node.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "radarsfd_ros.densify_node"], env=node_env, cwd=REPO,
                            stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("subscriber_latency_probe")
    pub = node.create_publisher(Image, "/radar/adc", QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    latencies_ms: list[float] = []
    node.create_subscription(PointCloud2, "/radarsfd/points", lambda m: latencies_ms.append(
        (time.time_ns() - (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)) / 1e6), 10)
    node_view: dict[str, str] = {}
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: node_view.update(
        {kv.key: kv.value for status in m.status for kv in status.values}), 10)
    cube = point_target_cube(default_radar_config(), [(3.0, 0.3, 800.0), (6.0, -0.4, 500.0)], noise_std=4.0, seed=0)
    msg = image_from_cube(cube, Header(frame_id="radar"))
    try:
        end = time.monotonic() + 600
        while (pub.get_subscription_count() == 0 or node.count_publishers("/radarsfd/points") == 0) and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
        warmup, total = 5, 5 + args.frames
        sent = 0
        while len(latencies_ms) < total and time.monotonic() < end:
            answered = len(latencies_ms)
            slot_end = time.monotonic() + 1.0 / rate_hz
            ns = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            pub.publish(msg)  # one frame in flight at a time: latency, not queueing
            sent += 1
            wait_until = time.monotonic() + 3.0  # an unanswered frame (lost in transport) is given up
            # block in the wait set as a subscriber's rclpy.spin does (it wakes on arrival): a short
            # timeout polled here would keep this process busy on the cores the node needs
            while len(latencies_ms) == answered and time.monotonic() < wait_until:
                rclpy.spin_once(node, timeout_sec=max(wait_until - time.monotonic(), 0.0))
            while time.monotonic() < slot_end:
                rclpy.spin_once(node, timeout_sec=max(slot_end - time.monotonic(), 0.0))
        timed = np.array(latencies_ms[warmup:total])
        result = {"frames": int(timed.size), "sent": sent, "median_ms": float(np.median(timed)),
                  "p95_ms": float(np.percentile(timed, 95)), "max_ms": float(timed.max()),
                  "rate_hz": rate_hz, "load_average_before_after": os.getloadavg(),
                  "node": "densify_node, no parameters"}
        for _ in range(300):  # the node's next /diagnostics (1 Hz) covers the timed frames
            rclpy.spin_once(node, timeout_sec=0.01)
        node_keys = ("latency_ms_p50", "latency_ms_p95", "last_preprocess_ms", "last_inference_ms",
                     "last_postprocess_ms", "last_total_ms", "last_points")
        result["node_diagnostics"] = {k: float(node_view[k]) for k in node_keys if k in node_view}
        if "latency_ms_p50" in node_view:
            result["transport_and_conversion_ms_median_estimate"] = result["median_ms"] - float(node_view["latency_ms_p50"])
        print(json.dumps(result, indent=2))
        if args.out:
            args.out.write_text(json.dumps(result, indent=2) + "\n")
    finally:
        node.destroy_node()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
