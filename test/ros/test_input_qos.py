"""Input reliability that follows the publishers (radarsfd_ros.input_qos), on the real runtime.

A subscribing node in this process, publishers in this process (graph changes on demand) or in
another one (real transport: a reliable driver's 1.5 MB frames, rclpy's default publisher QoS,
no Fast DDS profile anywhere), and the densify node itself started with no parameters. Every
wait polls with a deadline.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

if __name__ != "__main__":  # the test module (the publisher process below needs only rclpy)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header, String

    from radarsfd_core.errors import ConfigError
    from radarsfd_ros.input_qos import INPUT_RELIABILITY, InputSubscription, check_input_reliability

RECHECK_S = 0.2
FRAME_SHAPE = (768, 512)  # AWR1843 RadarHD: 192 chirps x 4 rx rows, 512 samples, 16SC2: 1.57 MB


# -- helpers ------------------------------------------------------------------------------------
class Graph:
    """A subscribing node and a publishing node in this process, one executor spinning both."""

    def __init__(self, name: str, sub_overrides=(), sub_cli_args=None):
        self.sub = Node(f"{name}_sub", parameter_overrides=list(sub_overrides), cli_args=sub_cli_args)
        self.pub = Node(f"{name}_pub")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.sub)
        self.executor.add_node(self.pub)

    def spin_until(self, predicate, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.02)

    def spin_watching(self, seconds: float, invariant, what: str) -> None:
        """Spin ``seconds`` (several re-check periods), asserting ``invariant`` at every turn."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            assert invariant(), what
            self.executor.spin_once(timeout_sec=0.02)
        assert invariant(), what

    def publisher(self, topic: str, reliability: str):
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                         else ReliabilityPolicy.BEST_EFFORT)
        pub = self.pub.create_publisher(String, topic, qos)
        return pub

    def wait_publishers(self, topic: str, n: int) -> None:
        """Until the subscribing node's graph lists ``n`` publishers on ``topic``."""
        self.spin_until(lambda: self.sub.count_publishers(topic) == n, 10, f"{n} publishers on {topic} in the graph")

    def destroy(self) -> None:
        self.executor.shutdown()
        self.sub.destroy_node()
        self.pub.destroy_node()


def delivered(graph: Graph, pub, got: list, text: str, timeout: float = 10.0) -> None:
    """Publish ``text`` until it arrives (a just-matched link may miss the first sample)."""
    def arrived() -> bool:
        if text not in got:
            pub.publish(String(data=text))
            graph.executor.spin_once(timeout_sec=0.05)
        return text in got
    graph.spin_until(arrived, timeout, f"{text!r} to arrive")


@pytest.fixture
def graph(request, rclpy_context):
    g = Graph(request.node.name.replace("[", "_").replace("]", "").replace("-", "_"))
    yield g
    g.destroy()


# -- auto -----------------------------------------------------------------------------------------
def test_auto_picks_the_reliability_the_publisher_offers(graph):
    rel = graph.publisher("/qos/reliable_first", "reliable")
    graph.publisher("/qos/best_effort_first", "best_effort")
    graph.wait_publishers("/qos/reliable_first", 1)
    graph.wait_publishers("/qos/best_effort_first", 1)
    got: list[str] = []
    a = InputSubscription(graph.sub, String, "/qos/reliable_first", lambda m: got.append(m.data))
    b = InputSubscription(graph.sub, String, "/qos/best_effort_first", lambda m: got.append(m.data))
    # publishers discovered before the subscription: chosen at once, no re-check needed
    assert a.reliability == "reliable" and b.reliability == "best_effort"
    assert a.subscription.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert a.describe() == "/qos/reliable_first: reliable (auto, 1 reliable publisher)"
    assert b.describe() == "/qos/best_effort_first: best_effort (auto, 1 best-effort publisher)"
    graph.spin_until(lambda: a.publisher_count == 1 and b.publisher_count == 1, 10, "both matched")
    delivered(graph, rel, got, "over a reliable link")
    # SensorDataQoS's other policies are kept
    qos = a.subscription.qos_profile
    assert (qos.depth, qos.history.name, qos.durability.name) == (5, "KEEP_LAST", "VOLATILE")
    assert a.topic_name == "/qos/reliable_first"
    a.destroy()
    b.destroy()


def test_a_match_makes_auto_look_again_at_once(graph):
    """The periodic re-check is an hour away: only the match of the reliable publisher can make the link reliable."""
    topic = "/qos/matched_event"
    got: list[str] = []
    sub = InputSubscription(graph.sub, String, topic, lambda m: got.append(m.data), recheck_period_s=3600.0)
    assert sub.reliability == "best_effort"
    reliable = graph.publisher(topic, "reliable")
    graph.spin_until(lambda: sub.reliability == "reliable", 10, "reliable on the publisher's match event")
    graph.spin_until(lambda: sub.publisher_count == 1, 10, "the reliable publisher matched again")
    delivered(graph, reliable, got, "reliable from its match on")
    sub.destroy()
    sub.destroy()  # idempotent, the one-shot timer included


def test_auto_follows_publishers_as_they_come_and_go(graph, capfd):
    topic = "/qos/coming_and_going"
    got: list[str] = []
    sub = InputSubscription(graph.sub, String, "qos/coming_and_going", lambda m: got.append(m.data),
                            recheck_period_s=RECHECK_S)
    assert sub.reliability == "best_effort"  # before any publisher: matches whatever comes first
    assert sub.describe() == f"{topic}: best_effort (auto, no publisher discovered)"

    reliable = graph.publisher(topic, "reliable")
    graph.spin_until(lambda: sub.reliability == "reliable", 10, "reliable once a reliable publisher is there")
    graph.spin_until(lambda: sub.publisher_count == 1, 10, "the reliable publisher matched")
    delivered(graph, reliable, got, "reliable 1")

    best_effort = graph.publisher(topic, "best_effort")  # joins: only best effort matches both
    graph.spin_until(lambda: sub.reliability == "best_effort", 10, "best effort once a best-effort publisher joins")
    assert sub.describe() == f"{topic}: best_effort (auto, 1 reliable and 1 best-effort publisher)"
    graph.spin_until(lambda: sub.publisher_count == 2, 10, "both publishers matched")
    delivered(graph, best_effort, got, "from the best-effort publisher")
    delivered(graph, reliable, got, "from the reliable publisher, best effort")

    graph.pub.destroy_publisher(best_effort)  # leaves: reliable again
    graph.spin_until(lambda: sub.reliability == "reliable", 10, "reliable again once the best-effort publisher left")
    graph.spin_until(lambda: sub.publisher_count == 1, 10, "the reliable publisher matched again")
    delivered(graph, reliable, got, "reliable 2")
    # the callback wiring survived every re-subscription, and the old subscriptions are gone
    assert sum(1 for s in graph.sub.subscriptions if s.topic_name == topic) == 1

    logged = [line for line in capfd.readouterr().err.splitlines() if "input reliability" in line]
    assert len(logged) == 3, logged  # one info line per change, saying what and why
    assert "best_effort -> reliable" in logged[0] and "every publisher offers reliable" in logged[0]
    assert "reliable -> best_effort" in logged[1] and "1 of 2 publishers offers best effort only" in logged[1]
    assert "best_effort -> reliable" in logged[2] and "[INFO]" in logged[2]

    graph.pub.destroy_publisher(reliable)  # nobody left: it keeps what it has
    graph.wait_publishers(topic, 0)
    assert sub.recheck() is False and sub.reliability == "reliable"
    sub.destroy()
    assert sub.subscription is None and sub.publisher_count == 0
    assert not any(s.topic_name == topic for s in graph.sub.subscriptions)
    sub.destroy()  # twice is harmless


# -- fixed modes and overrides ------------------------------------------------------------------------
@pytest.mark.parametrize("mode, offered, matched", [("reliable", "best_effort", 0), ("best_effort", "reliable", 1)])
def test_fixed_modes_stay_fixed(graph, mode, offered, matched):
    topic = f"/qos/fixed_{mode}"
    sub = InputSubscription(graph.sub, String, topic, lambda m: None, mode, recheck_period_s=RECHECK_S)
    graph.publisher(topic, offered)
    graph.wait_publishers(topic, 1)
    assert sub.recheck() is False
    graph.spin_watching(5 * RECHECK_S, lambda: sub.reliability == mode, f"{mode} stays {mode}")
    graph.spin_until(lambda: sub.publisher_count == matched, 10, f"{matched} matched")
    assert sub.describe() == f"{topic}: {mode} (input_reliability {mode}, {matched} of 1 publisher matched)"
    sub.destroy()


def test_a_qos_override_parameter_wins_and_is_declared_once(rclpy_context):
    topic = "/qos/overridden"
    name = f"qos_overrides.{topic}.subscription.reliability"
    # as users pass it: --ros-args -p qos_overrides./TOPIC.subscription.reliability:=best_effort (and depth)
    graph = Graph("override", sub_cli_args=["--ros-args", "-p", f"{name}:=best_effort",
                                            "-p", f"qos_overrides.{topic}.subscription.depth:=3"])
    try:
        rel = graph.publisher(topic, "reliable")
        graph.wait_publishers(topic, 1)
        got: list[str] = []
        sub = InputSubscription(graph.sub, String, topic, lambda m: got.append(m.data), "reliable",
                                recheck_period_s=RECHECK_S)
        assert sub.reliability == "best_effort" and sub.subscription.qos_profile.depth == 3
        assert sub.pinned_by == name and name in sub.describe()
        assert graph.sub.get_parameter(name).value == "best_effort"
        assert graph.sub.describe_parameter(name).read_only
        assert sub.recheck() is False
        graph.spin_watching(5 * RECHECK_S, lambda: sub.reliability == "best_effort", "the override keeps winning")
        delivered(graph, rel, got, "over the overridden best-effort link")
        # made again on the same node and topic (a lifecycle node activated again): no second declaration
        sub.destroy()
        again = InputSubscription(graph.sub, String, topic, lambda m: got.append(m.data), recheck_period_s=RECHECK_S)
        assert again.reliability == "best_effort" and again.subscription.qos_profile.depth == 3
        again.destroy()
    finally:
        graph.destroy()


def test_auto_resubscribes_without_declaring_the_override_parameters_again(rclpy_context):
    """history/depth overrides survive re-subscription; reliability, not given, stays undeclared."""
    topic = "/qos/depth_override"
    graph = Graph("depth_override", sub_overrides=[Parameter(f"qos_overrides.{topic}.subscription.depth", value=2)])
    try:
        sub = InputSubscription(graph.sub, String, topic, lambda m: None, recheck_period_s=RECHECK_S)
        declared = sorted(graph.sub.get_parameters_by_prefix(f"qos_overrides.{topic}.subscription"))
        assert declared == ["depth", "history"], declared
        graph.publisher(topic, "reliable")
        graph.spin_until(lambda: sub.reliability == "reliable", 10, "the switch to reliable")
        assert sub.subscription.qos_profile.depth == 2
        assert sorted(graph.sub.get_parameters_by_prefix(f"qos_overrides.{topic}.subscription")) == declared
        sub.destroy()
    finally:
        graph.destroy()


def test_a_bad_value_is_a_config_error_naming_it(graph):
    assert INPUT_RELIABILITY == ("auto", "reliable", "best_effort")
    assert [check_input_reliability(v) for v in INPUT_RELIABILITY] == list(INPUT_RELIABILITY)
    for bad in ("fast", "Reliable", "best-effort", ""):
        with pytest.raises(ConfigError, match="input_reliability") as err:
            check_input_reliability(bad)
        assert repr(bad) in str(err.value) and "auto, reliable, best_effort" in str(err.value)
    with pytest.raises(ConfigError, match="'sometimes'"):
        InputSubscription(graph.sub, String, "/qos/bad", lambda m: None, "sometimes")
    assert not any(s.topic_name == "/qos/bad" for s in graph.sub.subscriptions)  # nothing made


# -- real transport: a reliable driver in another process --------------------------------------------
def publisher_process(topic: str) -> int:
    """Another process: rclpy's default publisher QoS (reliable, depth 10), 1.5 MB 16SC2 frames.

    stdin ``send N HZ`` publishes N frames (header.frame_id their index) and answers ``sent N``;
    ``count`` answers the matched subscriptions; EOF ends it."""
    import rclpy
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node("qos_test_driver")
    pub = node.create_publisher(Image, topic, 10)
    msg = Image(height=FRAME_SHAPE[0], width=FRAME_SHAPE[1], encoding="16SC2", is_bigendian=0,
                step=FRAME_SHAPE[1] * 4)
    msg.data = bytes(FRAME_SHAPE[0] * FRAME_SHAPE[1] * 4)
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        words = line.split()
        if words[:1] == ["count"]:
            print(json.dumps({"subscriptions": pub.get_subscription_count()}), flush=True)
        elif words[:1] == ["send"]:
            n, hz = int(words[1]), float(words[2])
            t0 = time.monotonic()
            for i in range(n):
                msg.header.frame_id = str(i)
                pub.publish(msg)
                time.sleep(max(0.0, t0 + (i + 1) / hz - time.monotonic()))
            pub.wait_for_all_acked()
            print(json.dumps({"sent": n}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


class DriverProcess:
    def __init__(self, topic: str):
        env = {k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k}  # no Fast DDS profile anywhere
        self.proc = subprocess.Popen([sys.executable, __file__, "--publisher", topic], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)
        assert self.ask(None, timeout=60).get("ready"), "driver process did not start"

    def ask(self, command: str | None, timeout: float) -> dict:
        if command is not None:
            self.proc.stdin.write(command + "\n")
            self.proc.stdin.flush()
        import selectors

        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            assert sel.select(timeout), f"no answer to {command!r} in {timeout} s"
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        self.proc.stdin.close()
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


@pytest.fixture
def sub_node(rclpy_context):
    node = Node("qos_test_frames")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


def test_a_reliable_driver_in_another_process_gets_every_large_frame(sub_node):
    """The reported failure: 1.5 MB frames, reliable publisher at rclpy defaults, no profile. A best-effort
    input lost nearly all of them; auto makes the link reliable and every frame arrives."""
    node, executor = sub_node
    topic = "/qos/driver/adc"
    got: list[str] = []
    n = 20
    # history deeper than the stream: a reader stalled by a busy CPU loses nothing (reliable or not, keep last 5
    # loses what a stall longer than 5 frames leaves); the reliability is what is under test
    sub = InputSubscription(node, Image, topic, lambda m: got.append(m.header.frame_id), depth=n + 5,
                            recheck_period_s=RECHECK_S)
    driver = DriverProcess(topic)
    try:
        end = time.monotonic() + 20
        while not (sub.reliability == "reliable" and sub.publisher_count == 1
                   and driver.ask("count", 10)["subscriptions"] == 1):
            assert time.monotonic() < end, f"no reliable match: {sub.describe()}"
            executor.spin_once(timeout_sec=0.05)
        driver.proc.stdin.write(f"send {n} 10\n")
        driver.proc.stdin.flush()
        end = time.monotonic() + 30 + n / 10
        while len(got) < n and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        assert driver.ask(None, timeout=30) == {"sent": n}
        assert got == [str(i) for i in range(n)], f"{len(got)} of {n} frames arrived: {got}"
        assert sub.describe() == f"{topic}: reliable (auto, 1 reliable publisher)"
    finally:
        driver.close()
        sub.destroy()


# -- the densify node started with no parameters ---------------------------------------------------
NODE_TIMEOUT_S = 1.0  # input_timeout_s of the node under test


def densify_status(msg):
    return next((s for s in msg.status if s.name.startswith("densify_node") and "densif" in s.name), None)


def test_densify_node_says_error_naming_the_export_line_while_a_matched_publisher_sends_nothing(
        rclpy_context, tiny_model_dir, tmp_path):
    """No input_reliability, no QoS override, no profile: a reliable driver (rclpy's default publisher QoS)
    is matched; while it sends nothing /diagnostics is ERROR naming the profile's export line, and once its
    1.5 MB frames come they arrive (the input follows it to reliable) and the status is OK."""
    from radarsfd_ros.densify_node import DIAGNOSTICS_QOS
    from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, params

    node = NodeProcess(node_argv(*params(model_dir=tiny_model_dir, torch_threads=1, diagnostics_period_s=0.2,
                                         input_timeout_s=NODE_TIMEOUT_S)), tmp_path / "node.log",
                       env={k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k})
    probe = Probe("qos_driver_probe")
    try:
        probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
        adc = probe.node.create_publisher(Image, "radar/adc", 10)  # rclpy's default: reliable, keep last 10

        def newest(after: float):
            return next((densify_status(m) for t, m in reversed(probe.received["/diagnostics"])
                         if t > after and densify_status(m)), None)

        probe.spin_until(lambda: newest(0.0) is not None, NODE_START_TIMEOUT_S, "the node's first /diagnostics", node)
        probe.spin_until(lambda: adc.get_subscription_count() > 0, 20, "the node's radar/adc matching", node)
        matched_at = time.monotonic()

        def silent_error() -> bool:
            s = newest(matched_at)
            return s is not None and s.level == DiagnosticStatus.ERROR and ": reliable" in s.message
        # within the timeout (counted from start-up, so at most this long after the match) plus slack
        probe.spin_until(silent_error, NODE_TIMEOUT_S + 8.0, "ERROR: a matched publisher, no frame", node)
        s = newest(matched_at)
        v = {kv.key: kv.value for kv in s.values}
        assert "no frame" in s.message and "1 publisher is matched" in s.message, s.message
        assert ("export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix radarsfd_ros)/share/radarsfd_ros/config/"
                "fastdds_large_frames.xml") in s.message and "PUBLISHER" in s.message, s.message
        assert int(v["matched_publishers"]) == 1 and "/radar/adc: reliable (auto, 1 reliable publisher)" in v["input_qos"]
        assert "input reliability best_effort -> reliable" in node.log() or "reliable" in v["input_qos"]

        # the driver starts: contiguous stamps at 5 Hz (the tiny model keeps up), 1.5 MB each
        msg = Image(height=FRAME_SHAPE[0], width=FRAME_SHAPE[1], encoding="16SC2", is_bigendian=0,
                    step=FRAME_SHAPE[1] * 4, header=Header(frame_id="radar"))
        msg.data = bytes(FRAME_SHAPE[0] * FRAME_SHAPE[1] * 4)
        stamp_ns, started, sent = 1_000 * 1_000_000_000, time.monotonic(), 0

        def ok_while_sending() -> bool:
            nonlocal stamp_ns, sent
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            adc.publish(msg)
            stamp_ns += 50_000_000
            sent += 1
            probe.spin_for(0.2)
            s = newest(started)
            return s is not None and s.level == DiagnosticStatus.OK and s.message == "densifying"
        probe.spin_until(ok_while_sending, 60, "OK once frames come", node)
        v = {kv.key: kv.value for kv in newest(started).values}
        assert int(v["frames_received"]) >= 1 and int(v["frames_processed"]) >= 1, v
        assert int(v["frames_received"]) >= sent - 2, (v, sent)  # a reliable link: nothing lost on the way
    finally:
        probe.destroy()
        assert node.stop() == 0, node.log()[-2000:]


if __name__ == "__main__" and sys.argv[1:2] == ["--publisher"]:
    sys.exit(publisher_process(sys.argv[2]))
