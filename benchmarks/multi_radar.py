"""What several radars in one densify_node cost: the batched model call, and the node's CPU share.

``model``: ``FrameProcessor.process_batch`` on 1, 2 and 4 simulated AWR1843 ADC frames (one room,
four mounting poses), the shipped model, ONNX Runtime with 1 and 2 intra-op threads; per frame:
model (inference) milliseconds and whole-frame (preprocess + model + post-process) milliseconds,
wall and CPU, medians of ``--repeats`` batches after a warm-up.

``node``: the real node with 1, 2 and 4 radars (a ``radars`` list), one publisher process sending
every radar's 1.5 MB raw frames at ``--rate`` Hz for ``--seconds`` (with the package's Fast DDS
profile on the publisher, so delivery is not what is measured), radars triggered together
(``--phase same``) or spread evenly over the frame period (``spread``); the node's CPU seconds per
wall second from ``/proc/<pid>/stat`` over the sending window, and its /diagnostics counters.

    .venv/bin/python benchmarks/multi_radar.py model --out docs/results/multi_radar.json
    .venv/bin/python benchmarks/multi_radar.py node --out docs/results/multi_radar.json

Each sub-command updates its own part of the JSON. Run with nothing else heavy on the machine
(``uptime``): the figures are CPU time on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "config" / "fastdds_large_frames.xml"
#: (x, y, yaw) of up to four radars on one robot in base_link
POSES = [(0.2, 0.3, 0.15), (0.2, -0.3, -0.15), (0.0, 0.4, 1.5708), (0.0, -0.4, -1.5708)]
BASE_XY = np.array([1.0, 0.0])


def simulated_cubes(n: int) -> list[np.ndarray]:
    """One frame of each of ``n`` radars at :data:`POSES` in the simulator's test room."""
    from radarsfd_core.radar.config import default_radar_config
    from radarsfd_core.sim.radar import RadarSimulator
    from radarsfd_core.sim.scenes import room_scene

    sim = RadarSimulator(room_scene(8.0, 6.0), default_radar_config(), seed=0)
    return [sim.frame(BASE_XY + np.array(POSES[i][:2]), POSES[i][2], 0) for i in range(n)]


def machine() -> dict:
    model = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    flags = Path("/proc/cpuinfo").read_text()
    return {"cpu": model, "cores": os.cpu_count(), "avx512_bf16": "avx512_bf16" in flags, "amx": "amx_tile" in flags,
            "load_1min_at_start": round(os.getloadavg()[0], 2), "python": platform.python_version()}


# -- model ------------------------------------------------------------------------------------
def bench_model(repeats: int) -> dict:
    from tqdm import tqdm

    from radarsfd_core.frame_processing import BatchFrame, FrameProcessor

    cubes = simulated_cubes(4)
    rows = []
    for threads in (1, 2):
        processor = FrameProcessor(None, torch_threads=threads)
        for batch in (1, 2, 4):
            frames = [BatchFrame("adc", c) for c in cubes[:batch]]
            for _ in range(5):
                processor.process_batch(frames)
            inference, total, wall, cpu = [], [], [], []
            for _ in tqdm(range(repeats), desc=f"{threads} thread(s), batch {batch}", leave=False):
                w0, c0 = time.perf_counter(), time.process_time()
                results = processor.process_batch(frames)
                wall.append((time.perf_counter() - w0) * 1e3 / batch)
                cpu.append((time.process_time() - c0) * 1e3 / batch)
                inference.append(np.mean([r.timings.inference_ms for r in results]))
                total.append(np.mean([r.timings.total_ms for r in results]))
            rows.append({"threads": threads, "radars": batch, "batched": processor.can_batch(),
                         "model_ms_per_frame": float(np.median(inference)),
                         "frame_ms_per_frame": float(np.median(total)),
                         "wall_ms_per_frame": float(np.median(wall)), "cpu_ms_per_frame": float(np.median(cpu))})
            print(json.dumps(rows[-1]))
    for row in rows:
        single = next(r for r in rows if r["threads"] == row["threads"] and r["radars"] == 1)
        row["model_cost_vs_one_radar"] = row["model_ms_per_frame"] / single["model_ms_per_frame"]
        row["cpu_cost_vs_one_radar"] = row["cpu_ms_per_frame"] / single["cpu_ms_per_frame"]
    return {"backend": processor.backend.name, "precision": processor.precision, "repeats": repeats, "rows": rows}


# -- node -------------------------------------------------------------------------------------
def publish(n_radars: int, rate: float, seconds: float, phase: str) -> int:
    """The publisher process: every radar's frames at ``rate`` Hz, stamps one radar period apart."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from radarsfd_core.radar.config import default_radar_config
    from radarsfd_ros.conversions import image_from_cube

    period = default_radar_config().frame_period_s
    rclpy.init()
    node = rclpy.create_node("multi_radar_publisher")
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(Image, f"/r{i}/radar/adc", qos) for i in range(n_radars)]
    msgs = [image_from_cube(c, Header(frame_id=f"r{i}_radar")) for i, c in enumerate(simulated_cubes(n_radars))]
    end = time.monotonic() + 60
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(2.5)  # the node's input QoS follows the publishers within its re-check period
    offsets = [0.0 if phase == "same" else i / (rate * n_radars) for i in range(n_radars)]
    events = sorted((k / rate + offsets[i], i, k) for k in range(int(round(rate * seconds))) for i in range(n_radars))
    stamp0 = time.time_ns()
    t0 = time.monotonic()
    print(json.dumps({"start": t0}), flush=True)
    for t, i, k in events:
        time.sleep(max(0.0, t0 + t - time.monotonic()))
        ns = stamp0 + int(k * period * 1e9)
        msgs[i].header.stamp.sec, msgs[i].header.stamp.nanosec = divmod(ns, 1_000_000_000)
        pubs[i].publish(msgs[i])
    print(json.dumps({"published": len(events), "seconds": time.monotonic() - t0}), flush=True)
    time.sleep(1.0)
    node.destroy_node()
    rclpy.shutdown()
    return 0


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def run_node(n_radars: int, rate: float, seconds: float, phase: str, threads: int, logs: Path) -> dict:
    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray

    from radarsfd_ros.densify_node import DIAGNOSTICS_QOS

    params = {"torch_threads": threads, "radars": [f"r{i}" for i in range(n_radars)]}
    params.update({f"r{i}": {"frame_id": f"r{i}_radar", "pose": [POSES[i][0], POSES[i][1], 0.1, 0.0, 0.0, POSES[i][2]]}
                   for i in range(n_radars)})
    params_file = logs / f"radars_{n_radars}.yaml"
    params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}))
    env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}
    log = open(logs / f"node_{n_radars}_{phase}.log", "wb")
    node = subprocess.Popen([sys.executable, "-m", "radarsfd_ros.densify_node", "--ros-args", "--params-file",
                             str(params_file)], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
    probe = rclpy.create_node(f"multi_radar_probe_{n_radars}_{phase}")
    latest: dict[str, dict[str, str]] = {}
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: latest.update(
        {s.name: {kv.key: kv.value for kv in s.values} for s in m.status}), DIAGNOSTICS_QOS)
    try:
        end = time.monotonic() + 120
        while not any("densification" in k for k in latest):
            if time.monotonic() > end or node.poll() is not None:
                raise RuntimeError(f"densify_node did not come up; see {log.name}")
            rclpy.spin_once(probe, timeout_sec=0.1)
        pub_env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE))
        pub = subprocess.Popen([sys.executable, __file__, "publish", "--radars", str(n_radars), "--rate", str(rate),
                                "--seconds", str(seconds), "--phase", phase], env=pub_env, cwd=REPO,
                               stdout=subprocess.PIPE, text=True)
        json.loads(pub.stdout.readline())  # sending starts
        c0, w0 = cpu_seconds(node.pid), time.monotonic()
        while pub.poll() is None and time.monotonic() - w0 <= seconds:  # the node's diagnostics keep coming
            rclpy.spin_once(probe, timeout_sec=0.1)
        line = pub.stdout.readline()  # sending ends
        c1, w1 = cpu_seconds(node.pid), time.monotonic()
        sent = json.loads(line)
        pub.wait(30)
        t_end = time.monotonic() + 2.5
        while time.monotonic() < t_end:
            rclpy.spin_once(probe, timeout_sec=0.1)
        radars = {k: v for k, v in latest.items() if "densification" in k}
        processed = sum(int(v["frames_processed"]) for v in radars.values())
        return {"radars": n_radars, "rate_hz": rate, "phase": phase, "torch_threads": threads,
                "published": sent["published"], "received": sum(int(v["frames_received"]) for v in radars.values()),
                "processed": processed, "dropped": sum(int(v["frames_dropped"]) for v in radars.values()),
                "node_cpu_share": (c1 - c0) / (w1 - w0), "window_s": w1 - w0,
                "latency_ms_p50": float(np.median([float(v["latency_ms_p50"]) for v in radars.values()])),
                "batch_size_mean": float(np.mean([float(v["batch_size_mean"]) for v in radars.values()]))}
    finally:
        probe.destroy_node()
        node.send_signal(signal.SIGINT)
        try:
            node.wait(30)
        except subprocess.TimeoutExpired:
            node.kill()
        log.close()


DEFAULT_SETUPS = "1:same,2:same,4:same,2:spread,4:spread"


def bench_node(rate: float, seconds: float, threads: int, setups: str = DEFAULT_SETUPS) -> dict:
    import rclpy

    rclpy.init()
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix="multi_radar_") as tmp:
            for setup in setups.split(","):
                n, phase = setup.split(":")
                rows.append(run_node(int(n), rate, seconds, phase, threads, Path(tmp)))
                print(json.dumps(rows[-1]))
    finally:
        rclpy.try_shutdown()
    return {"seconds": seconds, "rate_hz": rate, "publisher_profile": PROFILE.name, "rows": rows}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("model", help="batched model cost per frame")
    m.add_argument("--repeats", type=int, default=60)
    n = sub.add_parser("node", help="the node's CPU share with 1, 2, 4 radars")
    n.add_argument("--rate", type=float, default=20.0)
    n.add_argument("--seconds", type=float, default=30.0)
    n.add_argument("--threads", type=int, default=1, help="the node's torch_threads (ONNX Runtime intra-op; 0 = "
                   "its default, one per core)")
    n.add_argument("--setups", default=DEFAULT_SETUPS, help="radars:phase list (phase same or spread)")
    for q in (m, n):
        q.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "multi_radar.json")
    pub = sub.add_parser("publish", help=argparse.SUPPRESS)
    pub.add_argument("--radars", type=int, required=True)
    pub.add_argument("--rate", type=float, required=True)
    pub.add_argument("--seconds", type=float, required=True)
    pub.add_argument("--phase", choices=("same", "spread"), required=True)
    args = p.parse_args(argv)
    if args.command == "publish":
        return publish(args.radars, args.rate, args.seconds, args.phase)
    if args.command == "model":
        result, key = bench_model(args.repeats), "model"
    else:
        result = bench_node(args.rate, args.seconds, args.threads, args.setups)
        key = f"node_threads_{args.threads}"
    out = json.loads(args.out.read_text()) if args.out.exists() else {}
    if "node" in out:  # the first layout's name of the torch_threads 1 run
        out["node_threads_1"] = out.pop("node")
    out[key] = dict(result, machine=machine(), command=f"benchmarks/multi_radar.py {' '.join(argv or sys.argv[1:])}")
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
