"""/diagnostics on the real runtime: STALE without input, WARN naming frame loss (with the fix), OK, ERROR.

One node process (the tiny model) and this process publishing over DDS; the ERROR case runs the
node in this process, because a frame that passes validation but fails in inference cannot be
produced from outside: there the pipeline call is made to raise (the one injected fault).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_ros.conversions import image_from_bev, image_from_cube
from radarsfd_ros.densify_node import DIAGNOSTICS_QOS, POINTS_QOS, DensifyNode
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params

RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
PERIOD_NS = 50_000_000  # the default radar config's 50 ms frame period
TIMEOUT_S = 1.0


def densify_status(msg: DiagnosticArray, name_start: str = "densify_node") -> DiagnosticStatus | None:
    return next((s for s in msg.status if s.name.startswith(name_start) and "densif" in s.name), None)


def status_after(probe: Probe, t: float, timeout: float = 10.0, process: NodeProcess | None = None) -> DiagnosticStatus:
    """The first densify status received after monotonic time ``t``."""
    probe.spin_until(lambda: any(tm > t and densify_status(m) for tm, m in probe.received["/diagnostics"]), timeout,
                     "a fresh /diagnostics", process)
    return next(densify_status(m) for tm, m in probe.received["/diagnostics"] if tm > t and densify_status(m))


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


@pytest.fixture(scope="module")
def node(rclpy_context, tiny_model_dir, tmp_path_factory):
    argv = node_argv(*params(model_dir=tiny_model_dir, torch_threads=1, diagnostics_period_s=0.2,
                             input_timeout_s=TIMEOUT_S,
                             **{"qos_overrides./radar/adc.subscription.reliability": "reliable"}))
    proc = NodeProcess(argv, tmp_path_factory.mktemp("logs") / "diagnostics_node.log")
    yield proc
    assert proc.stop() == 0, proc.log()[-2000:]


@pytest.fixture(scope="module")
def probe(node):
    p = Probe("diagnostics_probe")
    p.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    p.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
    p.adc = p.node.create_publisher(Image, "radar/adc", RELIABLE)
    p.spin_until(lambda: any(densify_status(m) for m in p.messages("/diagnostics")), NODE_START_TIMEOUT_S,
                 "the node's first /diagnostics", node)
    p.spin_until(lambda: p.adc.get_subscription_count() > 0, 10, "discovery", node)
    yield p
    p.destroy()


def stream(probe: Probe, cube: np.ndarray, seconds: float, stamp_ns: int, stride: int = 1, hz: float = 10.0) -> int:
    """ADC frames at ``hz`` whose stamps advance ``stride`` radar periods each; returns the next stamp."""
    end, next_t = time.monotonic() + seconds, time.monotonic()
    while time.monotonic() < end:
        header = Header(frame_id="radar")
        header.stamp.sec, header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        probe.adc.publish(image_from_cube(cube, header))
        stamp_ns += stride * PERIOD_NS
        next_t += 1.0 / hz
        probe.spin_for(max(0.0, next_t - time.monotonic()))
    return stamp_ns


def test_stale_loss_warning_ok_and_stale_again(node, probe, sim_frames):
    cube = sim_frames[0].cube
    # started, a publisher matched, nothing sent yet: ERROR naming the fix (frames lost on the way or a stalled driver)
    probe.spin_until(lambda: any(densify_status(m) and densify_status(m).level == DiagnosticStatus.ERROR
                                 for m in probe.messages("/diagnostics")), TIMEOUT_S + 10, "ERROR before any frame", node)
    s = next(densify_status(m) for m in probe.messages("/diagnostics")
             if densify_status(m) and densify_status(m).level == DiagnosticStatus.ERROR)
    assert "no frame" in s.message and "matched" in s.message, s
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" in s.message and "fastdds_large_frames.xml" in s.message, s
    assert values(s)["matched_publishers"] == "1", values(s)
    assert s.hardware_id == "awr1843_radarhd"

    # every other frame missing on the way (stamps two radar periods apart)
    stamp = stream(probe, cube, 3.0, 1_000 * 1_000_000_000, stride=2)
    s = status_after(probe, time.monotonic())
    v = values(s)
    assert s.level == DiagnosticStatus.WARN and "frame loss" in s.message, s
    assert "fastdds_large_frames.xml" in s.message and "FASTRTPS_DEFAULT_PROFILES_FILE" in s.message
    assert int(v["frames_lost"]) > 10 and 0.4 < float(v["frame_loss_fraction"]) < 0.6, v

    # contiguous stamps: once the gaps leave the 5 s window, no more loss
    stamp = stream(probe, cube, 6.0, stamp + 20 * PERIOD_NS, stride=1)
    s = status_after(probe, time.monotonic())
    v = values(s)
    assert float(v["frame_loss_fraction"]) == 0.0 and "frame loss" not in s.message, s
    assert s.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN), s  # WARN only for dropped frames
    assert s.level == DiagnosticStatus.OK or "dropped" in s.message, s
    assert 5.0 < float(v["input_rate_hz"]) < 12.0, v
    p50, p95, pmax = (float(v[k]) for k in ("latency_ms_p50", "latency_ms_p95", "latency_ms_max"))
    assert 0 < p50 <= p95 <= pmax, v
    accounted = int(v["frames_processed"]) + int(v["frames_dropped"]) + int(v["frames_rejected"])
    assert int(v["frames_received"]) - accounted in (0, 1, 2), v  # up to one waiting and one in inference

    # input stops, the publisher still matched: ERROR after the timeout, the reported rate falls instead of freezing
    t_stop = time.monotonic()
    probe.spin_for(TIMEOUT_S + 1.5)
    s = status_after(probe, time.monotonic())
    v2 = values(s)
    assert s.level == DiagnosticStatus.ERROR and "no new frame" in s.message and "matched" in s.message, s
    assert float(v2["seconds_since_last_frame"]) >= TIMEOUT_S
    assert float(v2["input_rate_hz"]) < float(v["input_rate_hz"]), (v["input_rate_hz"], v2["input_rate_hz"])
    assert time.monotonic() - t_stop < 10

    # the publisher leaves: nobody publishes, STALE
    probe.node.destroy_publisher(probe.adc)
    end = time.monotonic() + 15
    while (s := status_after(probe, time.monotonic(), process=node)).level != DiagnosticStatus.STALE:
        assert time.monotonic() < end, f"no STALE once no publisher is matched: {s}"
    assert "no new frame" in s.message and values(s)["matched_publishers"] == "0", s


def test_inference_failure_is_error_then_recovers(rclpy_context, tiny_model_dir):
    node = DensifyNode(parameter_overrides=[
        Parameter("model_dir", value=str(tiny_model_dir)), Parameter("diagnostics_period_s", value=0.2),
        Parameter("torch_threads", value=1)], namespace="/error_case",
        cli_args=["--ros-args", "-r", "__node:=densify_error_case"])
    probe = Probe("error_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe.node)
    try:
        got: list[tuple[float, DiagnosticArray]] = []
        probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                       lambda m: got.append((time.monotonic(), m)), DIAGNOSTICS_QOS)
        pub = probe.node.create_publisher(Image, "/error_case/radar/heatmap", RELIABLE)

        def spin_until(pred, timeout: float, what: str):
            end = time.monotonic() + timeout
            while not pred():
                assert time.monotonic() < end, f"timed out waiting for {what}"
                executor.spin_once(timeout_sec=0.05)

        def newest(after: float):
            return next((densify_status(m, "densify_error_case") for t, m in reversed(got)
                         if t > after and densify_status(m, "densify_error_case")), None)

        spin_until(lambda: pub.get_subscription_count() > 0, 10, "discovery")
        bev = np.random.default_rng(0).integers(0, 256, (256, 64)).astype(np.uint8)
        processor = node.densifier.processor

        def out_of_memory(*_a, **_k):
            raise RuntimeError("DefaultCPUAllocator: not enough memory (injected)")

        def sends_until(level: int, after: float) -> bool:
            pub.publish(image_from_bev(bev, Header(frame_id="radar")))
            end = time.monotonic() + 0.25  # slower than an inference: no drops, the level is the failure's alone
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
            status = newest(after)
            return status is not None and status.level == level

        processor.process_batch = out_of_memory  # the one injected fault: the worker's model call raises
        t0 = time.monotonic()
        spin_until(lambda: sends_until(DiagnosticStatus.ERROR, t0), 20, "ERROR on /diagnostics")
        s = newest(t0)
        assert "inference failed" in s.message and "injected" in s.message, s.message
        assert int(values(s)["frames_failed"]) >= 1

        del processor.process_batch  # the real pipeline again: the next frame clears the error
        t1 = time.monotonic()
        spin_until(lambda: sends_until(DiagnosticStatus.OK, t1), 30, "OK after a good frame")
        assert int(values(newest(t1))["frames_processed"]) >= 1
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy()
