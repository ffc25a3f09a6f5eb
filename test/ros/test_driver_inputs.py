"""Live driver input end to end: xwr_msgs built from the driver's .msg files, a driver-side process
publishing ``xwr_msgs/IQ`` frames with no stamp, the node answering them on the real runtime, its radar config following the driver's ChirpInfo.

The same simulated frame sent as ``xwr_msgs/IQ`` (IIQQ packed by numpy here, not by the library)
and as the 16SC2 carrier must give the same cloud; the unstamped IQ frame's outputs carry the
node's arrival time, never 0.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_ros.conversions import image_from_cube
from radarsfd_ros.densify_node import POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, REPO, NodeProcess, Probe, node_argv, params, read_cloud

SHARED_ROS2 = REPO.parent / "shared" / "ros2"
XWR_MSGS_SRC = SHARED_ROS2 / "src" / "xwr_msgs"
THRESHOLD = 0.1


@pytest.fixture(scope="session")
def xwr_msgs_ws() -> Path:
    """xwr_msgs (and composition_interfaces) built once into cache/ros_interfaces/<hash of the sources>.

    About 40 s a package on an idle machine, minutes on a busy one; later runs reuse the cache."""
    if not (SHARED_ROS2 / "build_interfaces.sh").is_file() or not XWR_MSGS_SRC.is_dir():
        pytest.skip(f"{SHARED_ROS2} (build_interfaces.sh and src/xwr_msgs) is absent")
    missing = [tool for tool in ("gcc", "g++", "cmake") if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"building xwr_msgs needs {missing} (compilers / cmake not installed)")
    digest = hashlib.sha256()
    for f in sorted(XWR_MSGS_SRC.rglob("*")):
        if f.is_file():
            digest.update(f.name.encode() + f.read_bytes())
    digest.update(sys.prefix.encode())
    cache = REPO / "cache" / "ros_interfaces"
    ws = cache / digest.hexdigest()[:16]
    cache.mkdir(parents=True, exist_ok=True)
    with open(cache / "build.lock", "w") as lock:  # parallel sessions wait for one build
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (ws / "complete").exists():  # a killed build leaves no marker and is redone
            shutil.rmtree(ws, ignore_errors=True)
            out = subprocess.run(["bash", str(SHARED_ROS2 / "build_interfaces.sh"), sys.prefix, str(ws),
                                  str(XWR_MSGS_SRC)], capture_output=True, text=True, timeout=1200)
            assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
            (ws / "complete").write_text("ok\n")
    return ws


def sourced(ws: Path, argv: list[str]) -> list[str]:
    """``argv`` run after ``. WS/install/setup.sh``, as a user's shell would run it."""
    cmd = " ".join(f"'{a}'" for a in argv)
    return ["bash", "-c", f". '{ws}/install/setup.sh' && exec {cmd}"]


PUBLISHER = textwrap.dedent('''
    import sys, time
    import numpy as np, rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import MultiArrayDimension
    from xwr_msgs.msg import IQ, ChirpInfo
    cube = np.load(sys.argv[1])                      # (loop, tx, rx, sample) complex
    loops, n_tx, n_rx, n_s = cube.shape
    iiqq = np.empty((loops, n_tx, n_rx, n_s // 2, 4), np.int16)   # groups (Q0, Q1, I0, I1)
    pairs = cube.reshape(loops, n_tx, n_rx, n_s // 2, 2)
    iiqq[..., 0], iiqq[..., 1] = pairs[..., 0].imag, pairs[..., 1].imag
    iiqq[..., 2], iiqq[..., 3] = pairs[..., 0].real, pairs[..., 1].real
    rclpy.init()
    node = rclpy.create_node("xwr_driver_stand_in")
    pub = node.create_publisher(IQ, "/radar/iq", QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE))
    msg = IQ()                                        # header stamp left 0, as unstamped drivers do
    msg.header.frame_id = "xwr"
    sizes = (loops, n_tx, n_rx, 2 * n_s)
    for i, (label, size) in enumerate(zip(("chirp", "tx", "rx", "sample"), sizes)):
        msg.iq.layout.dim.append(MultiArrayDimension(label=label, size=size, stride=int(np.prod(sizes[i:]))))
    msg.iq.data = iiqq.reshape(-1).tolist()
    msg.complete = True
    info_pub = node.create_publisher(ChirpInfo, "/radar/info", 10)
    info = ChirpInfo(frequency=77.0, idle_time=10.0, adc_start_time=6.0, ramp_end_time=63.14, tx_start_time=0.0,
                     freq_slope=63.343, adc_samples=n_s, sample_rate=9121, frame_length=loops)  # the RadarHD chirp
    while rclpy.ok():
        info_pub.publish(info)
        pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.5)
''')


def test_node_answers_unstamped_xwr_iq_frames_like_the_carrier(xwr_msgs_ws, rclpy_context, tiny_model_dir,
                                                              sim_frames, tmp_path):
    cube = sim_frames[0].cube  # (chirp, rx, sample), chirps loop-major
    from radarsfd_core.radar.config import default_radar_config

    cfg = default_radar_config()
    frame4 = cube.reshape(cfg.num_loops, cfg.num_tx, cfg.num_rx, cfg.samples_per_chirp)
    np.save(tmp_path / "frame.npy", frame4)
    argv = node_argv(*params(model_dir=tiny_model_dir, point_threshold=THRESHOLD, samples=1, torch_threads=1,
                             input_type="xwr_iq",
                             **{"qos_overrides./radar/iq.subscription.reliability": "reliable",
                                "qos_overrides./radar/adc.subscription.reliability": "reliable"}))
    node = NodeProcess(sourced(xwr_msgs_ws, argv), tmp_path / "node.log")
    probe = Probe("driver_probe")
    driver = None
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        adc = probe.node.create_publisher(Image, "/radar/adc", QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: adc.get_subscription_count() > 0, NODE_START_TIMEOUT_S, "the node's radar/adc", node)
        header = Header(frame_id="drv_e2e_carrier")
        header.stamp.sec = 77
        probe.spin_until(lambda: (adc.publish(image_from_cube(cube, header)),
                                  any(m.header.frame_id == "drv_e2e_carrier" for m in probe.messages("radarsfd/points")))[1],
                         60, "points of the 16SC2 frame", node)
        from_carrier = next(m for m in probe.messages("radarsfd/points") if m.header.frame_id == "drv_e2e_carrier")
        assert from_carrier.header.stamp.sec == 77

        driver = NodeProcess(sourced(xwr_msgs_ws, [sys.executable, "-c", PUBLISHER, str(tmp_path / "frame.npy")]),
                             tmp_path / "driver.log")
        probe.spin_until(lambda: any(m.header.frame_id == "xwr" for m in probe.messages("radarsfd/points")),
                         90, "points of the xwr_msgs/IQ frame", node)
        from_iq = next(m for m in probe.messages("radarsfd/points") if m.header.frame_id == "xwr")
        assert from_iq.header.stamp.sec > 0, "an unstamped frame's output must not be stamped 0"
        a, b = read_cloud(from_carrier), read_cloud(from_iq)
        assert from_iq.width == from_carrier.width > 0
        for field in ("x", "y", "intensity"):
            np.testing.assert_array_equal(a[field], b[field])
        assert "subscribing to radar/iq" in node.log()
        probe.spin_until(lambda: "radar config from radar/info" in node.log(), 30, "the config from ChirpInfo", node)
        assert "3 tx x 64 loops x 4 rx x 512 samples, slope 63.343 MHz/us" in node.log()
    finally:
        if driver is not None:
            driver.stop()
        probe.destroy()
        assert node.stop() == 0, node.log()[-2000:]


def test_xwr_iq_without_the_package_refuses_to_start(rclpy_context, tiny_model_dir, tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in env.get("PYTHONPATH", "").split(os.pathsep) if "xwr_msgs" not in p)
    node = NodeProcess(node_argv(*params(model_dir=tiny_model_dir, input_type="xwr_iq")), tmp_path / "node.log", env=env)
    node.proc.wait(NODE_START_TIMEOUT_S)
    assert node.proc.returncode == 1
    assert "xwr_msgs package cannot be imported" in node.log()
    node.stop()


@pytest.mark.parametrize("policy", ["auto", "header"])
def test_unstamped_carrier_frames_get_the_arrival_time_or_are_refused(policy, rclpy_context, tiny_model_dir, sim_frames,
                                                                      tmp_path):
    """stamp_source auto: a 16SC2 frame with header stamp 0 is published with the node's clock, not 0;
    stamp_source header: the same frame is refused and counted."""
    from diagnostic_msgs.msg import DiagnosticArray

    from radarsfd_ros.densify_node import DIAGNOSTICS_QOS
    from ros_testing import diagnostics_values

    frame_id = f"stamp_test_{policy}"  # only this test's outputs carry it
    reliable = {"qos_overrides./radar/adc.subscription.reliability": "reliable"}
    argv = node_argv(*params(model_dir=tiny_model_dir, point_threshold=THRESHOLD, samples=1, torch_threads=1,
                             stamp_source=policy, diagnostics_period_s=0.2, **reliable))
    node = NodeProcess(argv, tmp_path / "node.log")
    probe = Probe(f"stamp_probe_{policy}")
    try:
        probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
        probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        adc = probe.node.create_publisher(Image, "/radar/adc", QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE))
        probe.spin_until(lambda: adc.get_subscription_count() > 0, NODE_START_TIMEOUT_S, "the node's radar/adc", node)
        msg = image_from_cube(sim_frames[0].cube, Header(frame_id=frame_id))  # stamp 0
        ours = lambda: [m for m in probe.messages("radarsfd/points") if m.header.frame_id == frame_id]  # noqa: E731
        if policy == "auto":
            probe.spin_until(lambda: (adc.publish(msg), bool(ours()))[1], 60, "points of the unstamped frame", node)
            assert all(m.header.stamp.sec > 0 for m in ours()), [m.header.stamp for m in ours()]
        else:
            def refused() -> bool:
                adc.publish(msg)
                values = [diagnostics_values(m) for m in probe.messages("/diagnostics")]
                return any(int(v.get("frames_rejected.radar/adc", 0)) > 0 for v in values)
            probe.spin_until(refused, 60, "the unstamped frame refused", node)
            assert not ours()
            assert "header stamp is 0" in node.log()
    finally:
        probe.destroy()
        assert node.stop() == 0, node.log()[-2000:]
