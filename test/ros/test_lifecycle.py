"""densify_lifecycle_node through the real lifecycle services: from Python (lifecycle_msgs) and `ros2 lifecycle set`.

configure loads the model (publishers exist, no subscription), activate subscribes and publishes,
deactivate stops both while the model stays loaded (re-activation answers without a reload),
cleanup frees the model, and configure loads it again.
"""

from __future__ import annotations

import subprocess
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header

from radarsfd_ros.conversions import image_from_bev
from radarsfd_ros.densify_node import DIAGNOSTICS_QOS, POINTS_QOS
from ros_testing import GRAPH_TIMEOUT_S, NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params

NODE = "/densify_lifecycle_test"
#: the node's diagnostics_period_s here: one timer publishes 1 / PERIOD_S messages a second
PERIOD_S = 0.2
#: the window the diagnostics rate is counted over
RATE_WINDOW_S = 3.0
RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope="module")
def managed(rclpy_context, tiny_model_dir, tmp_path_factory):
    argv = node_argv(*params(model_dir=tiny_model_dir, torch_threads=1, diagnostics_period_s=PERIOD_S),
                     "-r", f"__node:={NODE[1:]}", module="radarsfd_ros.densify_lifecycle_node")
    proc = NodeProcess(argv, tmp_path_factory.mktemp("logs") / "lifecycle_node.log")
    probe = Probe("lifecycle_probe")
    probe.subscribe(PointCloud2, "radarsfd/points", POINTS_QOS)
    probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    probe.heatmap = probe.node.create_publisher(Image, "radar/heatmap", RELIABLE)
    probe.get_state = probe.node.create_client(GetState, f"{NODE}/get_state")
    probe.change_state = probe.node.create_client(ChangeState, f"{NODE}/change_state")
    probe.spin_until(lambda: probe.get_state.service_is_ready() and probe.change_state.service_is_ready(),
                     NODE_START_TIMEOUT_S, "the lifecycle services", proc)
    answer_path_ready(probe, proc)
    yield proc, probe
    probe.destroy()
    assert proc.stop() == 0, proc.log()[-2000:]


def answer_path_ready(probe: Probe, proc: NodeProcess) -> None:
    """Wait until get_state answers, asking again every 2 s (get_state changes nothing).

    ``service_is_ready`` says the request reaches the server, not that its reply reaches this
    client; a reply sent before that path is matched is lost. That is the likely reason the first
    call once had no answer in 10 s on a slow 2-core VM. The tests' own calls start after this.
    """
    end = time.monotonic() + NODE_START_TIMEOUT_S
    while time.monotonic() < end:
        future = probe.get_state.call_async(GetState.Request())
        rclpy.spin_until_future_complete(probe.node, future, timeout_sec=2.0)
        if future.done():
            return
        assert proc.alive(), proc.log()[-2000:]
    raise AssertionError(f"no answer from {probe.get_state.srv_name} in {NODE_START_TIMEOUT_S} s")


def call(probe: Probe, client, request, timeout: float = NODE_START_TIMEOUT_S):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(probe.node, future, timeout_sec=timeout)
    assert future.done(), f"no answer from {client.srv_name}"
    return future.result()


def state(probe: Probe) -> int:
    return call(probe, probe.get_state, GetState.Request(), 10).current_state.id


def transition(probe: Probe, tid: int) -> bool:
    return call(probe, probe.change_state, ChangeState.Request(transition=Transition(id=tid))).success


def frame_answered(probe: Probe, process: NodeProcess, timeout: float) -> bool:
    """Publish heatmaps until points with their stamp come back, or ``timeout``; True when answered."""
    header = Header(frame_id="radar")
    header.stamp.sec = int(time.time())
    header.stamp.nanosec = time.monotonic_ns() % 1_000_000_000
    bev = np.random.default_rng(1).integers(0, 256, (256, 64)).astype(np.uint8)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        probe.heatmap.publish(image_from_bev(bev, header))
        probe.spin_for(0.2)
        if any(m.header.stamp == header.stamp for m in probe.messages("radarsfd/points")):
            return True
        assert process.alive(), process.log()[-2000:]
    return False


def diagnostics_since(probe: Probe, t: float) -> int:
    return sum(1 for tm, m in probe.received["/diagnostics"] if tm > t
               and any(s.name.startswith(NODE[1:]) for s in m.status))


def diagnostics_in_window(probe: Probe, seconds: float = RATE_WINDOW_S) -> int:
    """How many of the node's /diagnostics were *stamped* within the next ``seconds`` (wall clock).

    Counted by the node's header stamp, not by arrival, so delivery delays and bunching on a loaded
    machine do not move messages in or out of the window; a second's grace collects the late ones.
    """
    start = time.time()
    probe.spin_for(seconds + 1.0)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in probe.received["/diagnostics"]
              if any(s.name.startswith(NODE[1:]) for s in m.status)]
    return sum(1 for t in stamps if start <= t < start + seconds)


def assert_one_timers_rate(count: int, seconds: float = RATE_WINDOW_S) -> None:
    """One diagnostics timer's worth: at most one period more than nominal (a timer that runs late
    skips periods, it never catches up in a burst), at least 40 % of it (a loaded 2-core machine
    delays callbacks). A second timer left from an earlier activation doubles it."""
    nominal = seconds / PERIOD_S
    assert 0.4 * nominal <= count <= nominal + 1, (
        f"{count} /diagnostics in {seconds:.0f} s; one timer of {PERIOD_S} s gives ~{nominal:.0f} "
        f"(twice that: a timer of an earlier activation still runs)")


def test_transitions_through_the_lifecycle_services(managed):
    proc, probe = managed
    assert state(probe) == State.PRIMARY_STATE_UNCONFIGURED
    assert "loaded model" not in proc.log()  # nothing loaded before configure

    assert transition(probe, Transition.TRANSITION_CONFIGURE)
    assert state(probe) == State.PRIMARY_STATE_INACTIVE
    assert "loaded model" in proc.log()
    # the graph lags discovery: wait for the publisher instead of checking once
    probe.spin_until(lambda: probe.node.count_publishers("radarsfd/points") == 1, GRAPH_TIMEOUT_S,
                     "the points publisher in the graph", proc)
    assert probe.heatmap.get_subscription_count() == 0  # inactive: no input yet

    assert transition(probe, Transition.TRANSITION_ACTIVATE)
    assert state(probe) == State.PRIMARY_STATE_ACTIVE
    probe.spin_until(lambda: probe.heatmap.get_subscription_count() > 0, 10, "the node's input", proc)
    assert frame_answered(probe, proc, 30)
    assert_one_timers_rate(diagnostics_in_window(probe))  # first activation: one timer

    assert transition(probe, Transition.TRANSITION_DEACTIVATE)
    assert state(probe) == State.PRIMARY_STATE_INACTIVE
    probe.spin_until(lambda: probe.heatmap.get_subscription_count() == 0, 10, "the input to go away", proc)
    t_off = time.monotonic()
    assert not frame_answered(probe, proc, 2.0)
    assert diagnostics_since(probe, t_off + 0.3) == 0  # deactivated: nothing published


def test_ros2_lifecycle_cli_reactivates_without_reload_and_cleans_up(managed, ros2_env):
    proc, probe = managed

    def ros2_lifecycle(*args: str) -> str:
        out = subprocess.run(["ros2", "lifecycle", *args, "--no-daemon", "--spin-time", "5"],
                             env=ros2_env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stdout + out.stderr
        return out.stdout

    if state(probe) != State.PRIMARY_STATE_INACTIVE:  # run alone: bring it to inactive first,
        assert transition(probe, Transition.TRANSITION_CONFIGURE)  # through one activation, so the
        assert transition(probe, Transition.TRANSITION_ACTIVATE)  # activation below is a re-activation
        assert transition(probe, Transition.TRANSITION_DEACTIVATE)
    loads = proc.log().count("loaded model")
    assert "Transitioning successful" in ros2_lifecycle("set", NODE, "activate")
    assert ros2_lifecycle("get", NODE).startswith("active")
    t0 = time.monotonic()
    probe.spin_until(lambda: probe.heatmap.get_subscription_count() > 0, 10, "the node's input", proc)
    assert frame_answered(probe, proc, 30)
    assert time.monotonic() - t0 < 30 and proc.log().count("loaded model") == loads  # no reload
    # re-activated: one diagnostics timer runs, not the deactivated one beside a new one
    assert_one_timers_rate(diagnostics_in_window(probe))

    assert "Transitioning successful" in ros2_lifecycle("set", NODE, "deactivate")
    assert "Transitioning successful" in ros2_lifecycle("set", NODE, "cleanup")
    assert ros2_lifecycle("get", NODE).startswith("unconfigured")
    assert "model unloaded" in proc.log()
    # cleanup destroyed the publishers (the graph learns it after a while: poll)
    probe.spin_until(lambda: probe.node.count_publishers("radarsfd/points") == 0, GRAPH_TIMEOUT_S,
                     "the points publisher to leave the graph", proc)

    assert "Transitioning successful" in ros2_lifecycle("set", NODE, "configure")
    assert proc.log().count("loaded model") == loads + 1
