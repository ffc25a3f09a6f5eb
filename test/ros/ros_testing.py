"""Helpers of the ROS tests: node processes, a test-side probe node, an independent cloud reader."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def _packaging_module():
    """test/packaging/test_colcon_build.py (the colcon build fixture and the installed environment), loaded once."""
    import importlib.util

    name = "radarsfd_packaging_helpers"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "test" / "packaging" / "test_colcon_build.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


def installed_env(install: Path) -> dict[str, str]:
    """The environment `source install/setup.bash` gives for the colcon-built package."""
    return _packaging_module().installed_env(install)
#: seconds a node process may take to import torch and load the tiny model on the busy 2-core CPU
NODE_START_TIMEOUT_S = 180.0
#: how long the ROS graph (node, topic, publisher lists) may lag behind discovery: a node's messages
#: can arrive before ``get_node_names_and_namespaces`` lists it, so graph checks poll up to this long
GRAPH_TIMEOUT_S = 20.0


# -- processes --------------------------------------------------------------------------------
class NodeProcess:
    """A ROS executable in a subprocess, its output in a log file."""

    def __init__(self, argv: list[str], log_path: Path, env: dict[str, str] | None = None):
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT, env=env or dict(os.environ),
                                     cwd=REPO)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def rss_mb(self) -> float:
        """Resident memory of the process, MiB (from /proc)."""
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
        raise RuntimeError("no VmRSS")

    def stop(self, timeout: float = 20.0) -> int:
        """SIGINT (what Ctrl-C sends: the node shuts down cleanly), then SIGKILL if it hangs."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


def node_argv(*ros_args: str, module: str = "radarsfd_ros.densify_node") -> list[str]:
    """``python -m MODULE --ros-args ARGS`` with this interpreter."""
    return [sys.executable, "-m", module, "--ros-args", *ros_args]


def params(**values: Any) -> list[str]:
    """``-p name:=value`` pairs."""
    out: list[str] = []
    for k, v in values.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        out += ["-p", f"{k}:={v}"]
    return out


# -- test-side node ---------------------------------------------------------------------------
class Probe:
    """A test-side node: publishers, recording subscriptions and spin-until helpers."""

    def __init__(self, name: str):
        from rclpy.node import Node

        self.node = Node(name)
        self.received: dict[str, list[tuple[float, Any]]] = {}

    def subscribe(self, msg_type, topic: str, qos) -> None:
        self.received[topic] = []
        self.node.create_subscription(msg_type, topic, lambda m, t=topic: self.received[t].append((time.monotonic(), m)), qos)

    def messages(self, topic: str) -> list[Any]:
        return [m for _, m in self.received[topic]]

    def spin_for(self, seconds: float) -> None:
        import rclpy

        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str = "condition",
                   process: NodeProcess | None = None) -> None:
        import rclpy

        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                tail = f"\nnode log:\n{process.log()[-3000:]}" if process else ""
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}{tail}")
            if process is not None and not process.alive():
                raise AssertionError(f"node exited with {process.proc.returncode} waiting for {what}\n{process.log()[-3000:]}")
            rclpy.spin_once(self.node, timeout_sec=0.05)

    def destroy(self) -> None:
        self.node.destroy_node()


def far_end_that_drops_some(bev: "np.ndarray", near: float, drop: float = 0.1) -> float:
    """A ramp's far end (its threshold at 10.8 m) that drops about ``drop`` of ``bev``'s points above ``near``.

    Why not a fixed number: the tiny model's values above the threshold lie within bfloat16's step
    (~0.0005 at 0.1) of it, so a far end that drops some in float32 can drop none in bfloat16. A
    point of polar row r (range fraction f = r / 255) survives the ramp when
    (value - near) / f > far - near; that ratio's ``drop`` quantile drops about that share, keeps the rest.
    """
    import numpy as np

    frac = np.linspace(0.0, 1.0, bev.shape[0])[:, None]
    rows = np.broadcast_to(frac, bev.shape)
    above = (bev > near) & (rows > 0)
    ratio = (bev[above].astype(np.float64) - near) / rows[above]
    assert ratio.size > 10 and np.unique(ratio).size > 1, "the frame has too few points to ramp"
    return round(float(min(near + np.quantile(ratio, drop), 0.999)), 6)  # 6 decimals: as /diagnostics prints it


def stamp_key(stamp) -> tuple[int, int]:
    return (int(stamp.sec), int(stamp.nanosec))


def diagnostics_values(msg) -> dict[str, str]:
    """KeyValues of the densify node's status in a DiagnosticArray, or {}."""
    for status in msg.status:
        if "densif" in status.name:
            return {kv.key: kv.value for kv in status.values}
    return {}


# -- independent PointCloud2 reader -----------------------------------------------------------
#: sensor_msgs/PointField datatype -> struct code (REP: 1 INT8 ... 8 FLOAT64)
_STRUCT_CODES = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}


def read_cloud(msg) -> dict[str, np.ndarray]:
    """Decode any PointCloud2 field by field with ``struct`` (independent of radarsfd_ros.conversions)."""
    order = ">" if msg.is_bigendian else "<"
    fields = sorted(msg.fields, key=lambda f: f.offset)
    fmt, names, pos = order, [], 0
    for f in fields:
        if f.offset > pos:
            fmt += f"{f.offset - pos}x"
        fmt += _STRUCT_CODES[f.datatype] * f.count
        names += [f.name] if f.count == 1 else [f"{f.name}{i}" for i in range(f.count)]
        pos = f.offset + struct.calcsize(order + _STRUCT_CODES[f.datatype]) * f.count
    if msg.point_step > pos:
        fmt += f"{msg.point_step - pos}x"
    assert struct.calcsize(fmt) == msg.point_step, (fmt, msg.point_step)
    data = bytes(msg.data)
    rows = []
    for r in range(msg.height):
        row = data[r * msg.row_step: r * msg.row_step + msg.width * msg.point_step]
        rows.extend(struct.iter_unpack(fmt, row))
    cols = list(zip(*rows)) if rows else [[] for _ in names]
    return {name: np.asarray(col) for name, col in zip(names, cols)}


def echo_static_transform(env: dict[str, str], child: str, timeout: float = 90.0) -> dict:
    """The /tf_static transform whose child is ``child``, read with the real ``ros2 topic echo`` (latched QoS)."""
    import yaml

    echo = subprocess.run(["ros2", "topic", "echo", "--once", "--qos-durability", "transient_local",
                           "--qos-reliability", "reliable",
                           "--filter", f"any(t.child_frame_id == {child!r} for t in m.transforms)",
                           "/tf_static", "tf2_msgs/msg/TFMessage"],
                          env=env, capture_output=True, text=True, timeout=timeout)
    assert echo.returncode == 0, echo.stdout + echo.stderr
    return next(t for t in yaml.safe_load(echo.stdout.split("---")[0])["transforms"] if t["child_frame_id"] == child)


# -- the ros2 CLI's daemon ----------------------------------------------------------------------
def ros2_daemon_pids(domain_id: str) -> list[int]:
    """Pids of the ``ros2`` daemons serving ``domain_id``: ros2cli starts each as
    ``python -c ... --name ros2-daemon --ros-domain-id N --rmw-implementation ...``."""
    import psutil

    pids = []
    for proc in psutil.process_iter(["pid", "cmdline"]):
        cmd = proc.info["cmdline"] or []
        if "ros2-daemon" in cmd and "--ros-domain-id" in cmd:
            at = cmd.index("--ros-domain-id")
            if at + 1 < len(cmd) and cmd[at + 1] == str(domain_id):
                pids.append(proc.info["pid"])
    return pids


def stop_ros2_daemon(env: dict[str, str], timeout: float = 20.0) -> list[int]:
    """``ros2 daemon stop`` in ``env`` (so its ROS_DOMAIN_ID), then wait for the process to exit.

    Returns the pids of that domain's daemons still alive after ``timeout`` (empty: all gone)."""
    subprocess.run(["ros2", "daemon", "stop"], env=env, capture_output=True, text=True, timeout=60)
    end = time.monotonic() + timeout
    while (left := ros2_daemon_pids(env["ROS_DOMAIN_ID"])) and time.monotonic() < end:
        time.sleep(0.2)
    return left
