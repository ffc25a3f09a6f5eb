"""What the densify node costs a robot computer with the ONNX Runtime backend: memory, start-up, disk.

Why: the node on the graphs needs only numpy, scipy and onnxruntime; torch (754 MB installed, ~200
MB resident once libtorch is mapped) should cost nothing there. This measures, for one interpreter
(a venv's ``python``), the live node on real DDS:

- ``rss_mb_at_s``: resident memory ``--rss-at-s`` seconds after the process started;
- ``startup_s``: process start -> the first ``radarsfd/points`` for a real RadarHD sample frame
  (the frame is re-sent every 0.2 s until answered, as a robot's radar would keep sending);
- ``rss_mb_after_frames`` / ``peak_rss_mb``: after ``--frames`` more frames (VmRSS / VmHWM);
- ``maps_libtorch``: whether libtorch is mapped into the node (``/proc/PID/maps``);
- ``site_packages_mb``: ``du`` of that interpreter's site-packages.

Run (the numbers in docs/install.md; ``--slim`` builds ``.venv-slim`` with ``make install-slim`` first
when it is missing)::

    .venv/bin/python benchmarks/inference_footprint.py --venv .venv --venv .venv-slim \\
        --out docs/results/inference_footprint.json

``--pythonpath DIR`` runs a venv's interpreter on another checkout (e.g. ``git worktree add
/tmp/before HEAD`` for the figures before a change); ``--label`` names that run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _proc_status_kb(pid: int, key: str) -> int:
    """One ``kB`` field of /proc/PID/status (VmRSS, VmHWM)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise RuntimeError(f"no {key} for pid {pid}")


def _maps_libtorch(pid: int) -> bool:
    return "libtorch" in Path(f"/proc/{pid}/maps").read_text()


def site_packages_mb(python: Path) -> float:
    """Installed size of an interpreter's site-packages (du, MiB; symlinks are not followed)."""
    sp = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        check=True, capture_output=True, text=True).stdout.strip()
    out = subprocess.run(["du", "-sk", sp], check=True, capture_output=True, text=True).stdout.split()[0]
    return int(out) / 1024.0


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def _frames() -> list[np.ndarray]:
    """The shipped RadarHD sample's radar images (real frames, uint8 256x64)."""
    from radarsfd_core.eval.real_sample import sample_pairs
    from radarsfd_core.io.datasets.radarhd import load_png

    return [load_png(p.radar_path) for p in sample_pairs()]


def measure_node(python: Path, frames: int, rss_at_s: float, pythonpath: str | None, timeout_s: float) -> dict[str, Any]:
    """Start the node under ``python``, feed it real frames over DDS, read its /proc figures."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, PointCloud2
    from std_msgs.msg import Header

    from radarsfd_ros.densify_node import POINTS_QOS

    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    ns = f"/footprint_{os.getpid()}_{time.monotonic_ns() % 10**6}"  # no other node on the domain answers our frames
    argv = [str(python), "-m", "radarsfd_ros.densify_node", "--ros-args", "-r", f"__ns:={ns}", "-p", "backend:=onnxruntime",
            "-p", "torch_threads:=1", "-p", f"qos_overrides.{ns}/radar/heatmap.subscription.reliability:=reliable"]
    log = open(REPO / "out" / "inference_footprint_node.log", "wb") if (REPO / "out").is_dir() else subprocess.DEVNULL
    node = rclpy.create_node(f"footprint_probe_{os.getpid()}")
    got: list[Any] = []
    node.create_subscription(PointCloud2, f"{ns}/radarsfd/points", got.append, POINTS_QOS)
    pub = node.create_publisher(Image, f"{ns}/radar/heatmap", QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
    images = _frames()

    def msg(i: int) -> Image:
        radar = images[i % len(images)]
        header = Header(frame_id="radar")
        header.stamp.sec = 1000 + i
        return Image(header=header, height=radar.shape[0], width=radar.shape[1], encoding="mono8",
                     is_bigendian=0, step=radar.shape[1], data=radar.tobytes())

    t0 = time.monotonic()
    # cwd: `python -m` puts it first on sys.path, so another checkout runs from its own directory
    proc = subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=pythonpath or REPO)
    out: dict[str, Any] = {}
    try:
        next_send = 0.0
        while not got:
            now = time.monotonic() - t0
            if proc.poll() is not None:
                raise RuntimeError(f"node exited with {proc.returncode} before its first output")
            if now > timeout_s:
                raise RuntimeError(f"no output within {timeout_s} s")
            if "rss_mb_at_s" not in out and now >= rss_at_s:
                out["rss_mb_at_s"] = _proc_status_kb(proc.pid, "VmRSS") / 1024.0
            if now >= next_send and pub.get_subscription_count():
                pub.publish(msg(0))
                next_send = now + 0.2
            rclpy.spin_once(node, timeout_sec=0.02)
        out["startup_s"] = time.monotonic() - t0
        while time.monotonic() - t0 < rss_at_s:  # start-up faster than rss_at_s: sample at rss_at_s anyway
            rclpy.spin_once(node, timeout_sec=0.02)
        out.setdefault("rss_mb_at_s", _proc_status_kb(proc.pid, "VmRSS") / 1024.0)
        for i in range(1, frames + 1):  # one frame at a time: each answered before the next
            n = len(got)
            pub.publish(msg(i))
            end = time.monotonic() + 30
            while len(got) == n and time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.02)
        out["frames_answered"] = len(got) - 1
        out["rss_mb_after_frames"] = _proc_status_kb(proc.pid, "VmRSS") / 1024.0
        out["peak_rss_mb"] = _proc_status_kb(proc.pid, "VmHWM") / 1024.0
        out["maps_libtorch"] = _maps_libtorch(proc.pid)
        out["torch_importable"] = subprocess.run([str(python), "-c", "import torch"], env=env,
                                                 capture_output=True).returncode == 0
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
        node.destroy_node()
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--venv", action="append", type=Path, required=True, help="venv to measure (repeatable)")
    ap.add_argument("--label", action="append", help="name of each --venv run (default: the venv's name)")
    ap.add_argument("--pythonpath", action="append", help="PYTHONPATH of each --venv run ('' = none)")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rss-at-s", type=float, default=5.0)
    ap.add_argument("--timeout-s", type=float, default=240.0)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    labels = args.label or [v.name for v in args.venv]
    paths = args.pythonpath or [""] * len(args.venv)
    if not (len(labels) == len(paths) == len(args.venv)):
        ap.error("--label / --pythonpath: one per --venv")
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    import rclpy

    rclpy.init()
    runs = {}
    try:
        for venv, label, pp in zip(args.venv, labels, paths):
            python = venv.resolve() / "bin" / "python"  # absolute: the node may run from another checkout
            run = measure_node(python, args.frames, args.rss_at_s, pp or None, args.timeout_s)
            run["site_packages_mb"] = site_packages_mb(python)
            run["venv"] = str(venv)
            runs[label] = run
            print(label, json.dumps(run), flush=True)
    finally:
        rclpy.try_shutdown()
    result = {
        "what": "densify_node, backend onnxruntime, torch_threads 1, real RadarHD sample frames on radar/heatmap",
        "command": "python benchmarks/inference_footprint.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "date": dt.date.today().isoformat(),
        "frames": args.frames,
        "rss_at_s": args.rss_at_s,
        "runs": runs,
    }
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        prior = json.loads(args.out.read_text()) if args.out.is_file() else {}
        result["runs"] = {**prior.get("runs", {}), **runs}  # keep the other labels' runs (e.g. "before")
        args.out.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
