"""How many full-size raw ADC frames reach densify_node over Fast DDS, per publisher QoS / profile.

The node is started as a new user would: ``python -m radarsfd_ros.densify_node`` with **no
parameters** (so ``input_reliability`` auto: the input follows the publishers' reliability) and no
Fast DDS profile; a fresh node process per set-up, the publisher process started after it (a
driver started after the node). The publisher sends the 1.57 MB AWR1843 16SC2 frame (RadarHD
config: 192 chirps x 4 rx x 512 samples) at ``--rate`` Hz for ``--seconds``; the node's own
``/diagnostics`` counters (``frames_received``, and ``frames_lost`` from header-stamp gaps) say how
many arrived, and the statuses it published meanwhile say what it reported. Loopback only, a
private ROS_DOMAIN_ID. Set-ups:

* ``reliable``: rclpy's default publisher QoS (reliable, keep last 10), Fast DDS defaults;
* ``reliable+profile``: the same publisher with FASTRTPS_DEFAULT_PROFILES_FILE =
  config/fastdds_large_frames.xml (16 MB shared-memory segment);
* ``best_effort``: a SensorDataQoS publisher (best effort, keep last 5), Fast DDS defaults;
* ``best_effort+profile``: the same with the profile;
* ``forced_best_effort``: the before: node started with ``input_reliability:=best_effort`` (what
  its input was before auto: SensorDataQoS), the reliable publisher without profile.

The publisher starts sending once the node's subscription is matched with the reliability the node
should pick (auto: the publisher's; forced: best effort), plus 1 s, so the counts are the steady
state, not the second the node takes to follow a new publisher.

    .venv/bin/python benchmarks/frame_delivery.py --seconds 30 --out docs/results/frame_delivery.json

The node runs the shipped model by default (``--model-dir`` passes ``model_dir``, the one parameter
then set). The figures depend on the machine's load (the development machine is shared: say so
with them; each row records the 1-minute load average).
"""

from __future__ import annotations

import argparse
import collections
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
TOPIC = "/radar/adc"
#: name: (publisher reliability, profile on the publisher, node parameters)
SETUPS: dict[str, tuple[str, bool, tuple[str, ...]]] = {
    "reliable": ("reliable", False, ()),
    "reliable+profile": ("reliable", True, ()),
    "best_effort": ("best_effort", False, ()),
    "best_effort+profile": ("best_effort", True, ()),
    "forced_best_effort": ("reliable", False, ("input_reliability:=best_effort",)),
}
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def publish(rate: float, seconds: float, reliability: str, expect: str) -> int:
    """The publisher process: frames with contiguous stamps (one radar period apart) at ``rate`` Hz.

    Waits until the node's subscription is matched and the graph shows it with reliability ``expect``."""
    import rclpy
    from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from radarsfd_core.radar.config import default_radar_config
    from radarsfd_core.sim.point_targets import point_target_cube
    from radarsfd_ros.conversions import image_from_cube

    config = default_radar_config()
    cube = point_target_cube(config, [(3.0, 0.3, 800.0), (6.0, -0.4, 500.0)], noise_std=4.0, seed=0)
    rclpy.init()
    node = rclpy.create_node("frame_delivery_publisher")
    # rclpy's default publisher QoS (reliable, keep last 10), or SensorDataQoS (best effort, keep last 5)
    pub = node.create_publisher(Image, TOPIC, 10 if reliability == "reliable" else qos_profile_sensor_data)
    want = ReliabilityPolicy.RELIABLE if expect == "reliable" else ReliabilityPolicy.BEST_EFFORT
    t_wait = time.monotonic()
    end = t_wait + 60
    while time.monotonic() < end:
        subs = node.get_subscriptions_info_by_topic(TOPIC)
        if pub.get_subscription_count() > 0 and any(s.qos_profile.reliability == want for s in subs):
            break
        rclpy.spin_once(node, timeout_sec=0.05)
    matched = pub.get_subscription_count() > 0
    waited = time.monotonic() - t_wait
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
    send_s = time.monotonic() - t0
    time.sleep(1.0)
    print(json.dumps({"published": n, "seconds": send_s, "matched": matched, "waited_for_match_s": round(waited, 2)}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


class NodeUnderTest:
    """densify_node in its own process, and this process's view of its /diagnostics."""

    def __init__(self, node_params: tuple[str, ...], model_dir: str, log: Path, tag: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        from radarsfd_ros.densify_node import DIAGNOSTICS_QOS

        self.params = list(node_params) + ([f"model_dir:={model_dir}"] if model_dir else [])
        args = [a for p in self.params for a in ("-p", p)]
        env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}  # node at Fast DDS defaults
        self.log = open(log, "wb")
        argv = [sys.executable, "-m", "radarsfd_ros.densify_node"] + (["--ros-args", *args] if args else [])
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
        self.rclpy = rclpy
        self.probe = rclpy.create_node(f"frame_delivery_probe_{tag}")
        self.latest: dict[str, str] = {}
        self.statuses: list[tuple[float, int, str, dict[str, str]]] = []  # (time, level, message, values)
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
                level = status.level if isinstance(status.level, int) else ord(status.level)
                self.statuses.append((time.monotonic(), level, status.message, self.latest))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.probe, timeout_sec=0.1)

    def counters(self, settle_s: float = 1.5) -> dict[str, int]:
        self.spin(settle_s)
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


def diagnostics_summary(statuses: list, since: float, until: float) -> dict:
    """What the node published in [since, until]: statuses per level, the last message of the most frequent
    non-OK level, and its input QoS and matched publishers half-way."""
    seen = [(lv, msg, v) for t, lv, msg, v in statuses if since <= t <= until]
    levels = collections.Counter(LEVELS.get(lv, str(lv)) for lv, _, _ in seen)
    problems = collections.Counter(lv for lv, _, _ in seen if lv != 0)
    message = ""
    if problems:
        level = problems.most_common(1)[0][0]
        message = next(msg for lv, msg, _ in reversed(seen) if lv == level)
    mid = seen[len(seen) // 2][2] if seen else {}
    return {"statuses_per_level": dict(levels), "most_frequent_problem": message,
            "input_qos": mid.get("input_qos", "(not reported)"),
            "matched_publishers": mid.get("matched_publishers", "(not reported)")}


def measure(setups: list[str], rate: float, seconds: float, model_dir: str, logs: Path) -> list[dict]:
    import rclpy

    rclpy.init()
    rows = []
    try:
        for name in setups:
            reliability, profile, node_params = SETUPS[name]
            expect = "best_effort" if "input_reliability:=best_effort" in node_params else reliability
            node = NodeUnderTest(node_params, model_dir, logs / f"node_{name}.log", name.replace("+", "_"))
            try:
                env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}
                if profile:
                    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
                before = node.counters(0.5)
                load_start = os.getloadavg()[0]
                pub = subprocess.Popen([sys.executable, __file__, "--publish", "--rate", str(rate), "--seconds",
                                        str(seconds), "--reliability", reliability, "--expect", expect],
                                       env=env, cwd=REPO, stdout=subprocess.PIPE, text=True)
                t_pub = time.monotonic()
                while pub.poll() is None:
                    rclpy.spin_once(node.probe, timeout_sec=0.1)
                sent = json.loads(pub.stdout.read().strip().splitlines()[-1])
                t_end = time.monotonic()
                after = node.counters(2.0)
            finally:
                node.close()
            delta = {k: after[k] - before[k] for k in after}
            t_first = t_pub + sent["waited_for_match_s"] + 1.0  # the first frame, in this process's clock
            row = {"setup": name, "publisher_reliability": reliability,
                   "publisher_qos": "rclpy default (reliable, keep last 10)" if reliability == "reliable"
                   else "SensorDataQoS (best effort, keep last 5)",
                   "profile_on_publisher": profile, "node_parameters": node.params or "none",
                   "matched_before_sending": sent["matched"], "waited_for_match_s": sent["waited_for_match_s"],
                   "published": sent["published"], "received": delta["frames_received"],
                   "lost_by_stamp_gaps": delta["frames_lost"], "processed": delta["frames_processed"],
                   "dropped_latest_wins": delta["frames_dropped"],
                   "received_fraction": round(delta["frames_received"] / sent["published"], 4),
                   # from 2 s into the stream (the loss window filled) to its last frame
                   "diagnostics": diagnostics_summary(node.statuses, t_first + 2.0, t_first + sent["seconds"]),
                   "load_average_1min": round(load_start, 2), "load_average_1min_end": round(os.getloadavg()[0], 2)}
            print(json.dumps(row), flush=True)
            rows.append(row)
    finally:
        rclpy.try_shutdown()
    return rows


def machine() -> str:
    """CPU model, cores and the SIMD flags that matter for inference (from /proc/cpuinfo)."""
    model, family, flags = platform.processor() or platform.machine(), "?", set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu family"):
                family = line.split(":", 1)[1].strip()
            elif line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
            elif line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    simd = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16") if f in flags]
    return (f"{model} (cpu family {family}), {os.cpu_count()} cores, {platform.machine()}, "
            f"flags {' '.join(simd) or 'none of avx2/avx512'}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rate", type=float, default=20.0, help="frames per second (default 20, the radar's)")
    p.add_argument("--seconds", type=float, default=30.0, help="seconds per set-up (default 30)")
    p.add_argument("--setups", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    p.add_argument("--model-dir", default="", help="node model (default: the shipped one, no parameter)")
    p.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    p.add_argument("--publish", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--reliability", default="best_effort", help=argparse.SUPPRESS)
    p.add_argument("--expect", default="best_effort", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.publish:
        return publish(args.rate, args.seconds, args.reliability, args.expect)
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 80))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    logs = Path(os.environ.get("TMPDIR", "/tmp")) / f"frame_delivery_{os.getpid()}"
    logs.mkdir(parents=True, exist_ok=True)
    rows = measure(args.setups, args.rate, args.seconds, args.model_dir, logs)
    result = {"rate_hz": args.rate, "seconds": args.seconds, "frame_bytes": 192 * 4 * 512 * 4,
              "model": args.model_dir or "shipped", "machine": machine(),
              "note": "shared development machine; 1-minute load average per row", "rows": rows}
    if args.out:
        args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"machine: {result['machine']}; logs in {logs}")
    print("| set-up | node input | received | lost (stamp gaps) | diagnostics | load |\n|---|---|---|---|---|---|")
    for r in rows:
        d = r["diagnostics"]
        print(f"| {r['setup']} | {d['input_qos']} | {r['received']} of {r['published']} "
              f"({100 * r['received_fraction']:.0f} %) | {r['lost_by_stamp_gaps']} | {d['statuses_per_level']} "
              f"{d['most_frequent_problem'][:80]} | {r['load_average_1min']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
