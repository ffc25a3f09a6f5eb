"""How many full-size raw ADC frames reach densify_node over Fast DDS, per transport / QoS set-up.

A publisher process sends the 1.57 MB AWR1843 16SC2 frame (RadarHD config: 192 chirps x 4 rx x
512 samples) at ``--rate`` Hz for ``--seconds``; the node's own ``/diagnostics`` counters
(``frames_received``, and ``frames_lost`` from header-stamp gaps) say how many arrived. Loopback
only, a private ROS_DOMAIN_ID. Set-ups:

* ``defaults``: best-effort publisher (what radar drivers use), Fast DDS defaults everywhere;
* ``profile``: the same publisher started with FASTRTPS_DEFAULT_PROFILES_FILE =
  config/fastdds_large_frames.xml (16 MB shared-memory segment), node at its defaults;
* ``reliable``: a reliable publisher, node input made reliable with
  ``qos_overrides./radar/adc.subscription.reliability:=reliable``, no profile;
* ``reliable+profile``: both.

    .venv/bin/python benchmarks/frame_delivery.py --seconds 30 --out docs/results/frame_delivery.json

The node runs the shipped model by default (``--model-dir`` for another), as a user would start it.
The figures depend on the machine's load (the development machine is shared: say so with them).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "config" / "fastdds_large_frames.xml"
SETUPS = {  # name: (publisher reliability, profile on the publisher, node input reliable)
    "defaults": ("best_effort", False, False),
    "profile": ("best_effort", True, False),
    "reliable": ("reliable", False, True),
    "reliable+profile": ("reliable", True, True),
}


def publish(rate: float, seconds: float, reliability: str) -> int:
    """The publisher process: frames with contiguous stamps (one radar period apart) at ``rate`` Hz."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from radarsfd_core.radar.config import default_radar_config
    from radarsfd_core.sim.point_targets import point_target_cube
    from radarsfd_ros.conversions import image_from_cube

    config = default_radar_config()
    cube = point_target_cube(config, [(3.0, 0.3, 800.0), (6.0, -0.4, 500.0)], noise_std=4.0, seed=0)
    rclpy.init()
    node = rclpy.create_node("frame_delivery_publisher")
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT)
    pub = node.create_publisher(Image, "/radar/adc", qos)
    end = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(1.0)  # let the match settle on both sides
    msg = image_from_cube(cube, Header(frame_id="radar"))
    n = int(round(rate * seconds))
    stamp_ns = time.time_ns()
    t0 = time.monotonic()
    for i in range(n):
        ns = stamp_ns + int(i * config.frame_period_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        pub.publish(msg)
        time.sleep(max(0.0, t0 + (i + 1) / rate - time.monotonic()))
    time.sleep(1.0)
    print(json.dumps({"published": n, "seconds": time.monotonic() - t0}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


class NodeUnderTest:
    """densify_node in its own process, and this process's view of its /diagnostics."""

    def __init__(self, reliable_input: bool, model_dir: str, log: Path):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        from radarsfd_ros.densify_node import DIAGNOSTICS_QOS

        args = ["-p", "diagnostics_period_s:=0.5", "-p", "input_timeout_s:=60.0"]
        if model_dir:
            args += ["-p", f"model_dir:={model_dir}"]
        if reliable_input:
            args += ["-p", "qos_overrides./radar/adc.subscription.reliability:=reliable"]
        env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}  # node at Fast DDS defaults
        self.log = open(log, "wb")
        self.proc = subprocess.Popen([sys.executable, "-m", "radarsfd_ros.densify_node", "--ros-args", *args],
                                     stdout=self.log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
        self.rclpy = rclpy
        self.probe = rclpy.create_node(f"frame_delivery_probe_{int(reliable_input)}")
        self.latest: dict[str, str] = {}
        self.probe.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, DIAGNOSTICS_QOS)
        end = time.monotonic() + 600
        while not self.latest:
            if time.monotonic() > end or self.proc.poll() is not None:
                raise RuntimeError(f"densify_node did not come up; see {log}")
            rclpy.spin_once(self.probe, timeout_sec=0.1)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith("densify_node"):
                self.latest = {kv.key: kv.value for kv in status.values}

    def counters(self, settle_s: float = 1.5) -> dict[str, int]:
        end = time.monotonic() + settle_s
        while time.monotonic() < end:
            self.rclpy.spin_once(self.probe, timeout_sec=0.1)
        keys = ("frames_received", "frames_processed", "frames_dropped", "frames_lost")
        return {k: int(self.latest[k]) for k in keys}

    def close(self) -> None:
        self.probe.destroy_node()
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


def measure(setups: list[str], rate: float, seconds: float, model_dir: str, logs: Path) -> list[dict]:
    import rclpy

    rclpy.init()
    rows, node, node_reliable = [], None, None
    try:
        for name in setups:
            reliability, profile, reliable_input = SETUPS[name]
            if node is None or node_reliable != reliable_input:
                if node is not None:
                    node.close()
                node, node_reliable = NodeUnderTest(reliable_input, model_dir, logs / f"node_{name}.log"), reliable_input
            env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}
            if profile:
                env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
            before = node.counters(0.5)
            pub = subprocess.Popen([sys.executable, __file__, "--publish", "--rate", str(rate), "--seconds",
                                    str(seconds), "--reliability", reliability], env=env, cwd=REPO,
                                   stdout=subprocess.PIPE, text=True)
            while pub.poll() is None:
                rclpy.spin_once(node.probe, timeout_sec=0.1)
            sent = json.loads(pub.stdout.read().strip().splitlines()[-1])
            after = node.counters(2.0)
            delta = {k: after[k] - before[k] for k in after}
            row = {"setup": name, "publisher_reliability": reliability, "profile_on_publisher": profile,
                   "node_input_reliable": reliable_input, "published": sent["published"],
                   "received": delta["frames_received"], "lost_by_stamp_gaps": delta["frames_lost"],
                   "processed": delta["frames_processed"], "dropped_latest_wins": delta["frames_dropped"],
                   "received_fraction": delta["frames_received"] / sent["published"],
                   "load_average_1min": round(os.getloadavg()[0], 1)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    finally:
        if node is not None:
            node.close()
        rclpy.try_shutdown()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=float, default=20.0, help="frames per second (default 20, the radar's)")
    p.add_argument("--seconds", type=float, default=30.0, help="seconds per set-up (default 30)")
    p.add_argument("--setups", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    p.add_argument("--model-dir", default="", help="node model (default: the shipped one)")
    p.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    p.add_argument("--publish", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--reliability", default="best_effort", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.publish:
        return publish(args.rate, args.seconds, args.reliability)
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 80))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    logs = Path(os.environ.get("TMPDIR", "/tmp")) / f"frame_delivery_{os.getpid()}"
    logs.mkdir(parents=True, exist_ok=True)
    rows = measure(args.setups, args.rate, args.seconds, args.model_dir, logs)
    result = {"rate_hz": args.rate, "seconds": args.seconds, "frame_bytes": 192 * 4 * 512 * 4,
              "model": args.model_dir or "shipped", "machine": f"{platform.machine()}, {os.cpu_count()} cores "
              "(shared with other jobs while measured)", "rows": rows}
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    print("| set-up | received | lost (stamp gaps) | load average |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['setup']} | {r['received']} of {r['published']} ({100 * r['received_fraction']:.0f} %) "
              f"| {r['lost_by_stamp_gaps']} | {r.get('load_average_1min', '')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
