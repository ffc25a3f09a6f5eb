"""Several radars in one densify_node: own outputs per radar, one batched model, one fused grid.

The real node (the shipped model) in its own process; this process plays two or three simulated
AWR1843s mounted at different poses on one robot in one simulated room (the simulator renders each
radar's own view of the same walls) and publishes their raw frames over DDS. Checked from outside:

* each radar's cloud, scan and grid carry that radar's own stamps and frame;
* the far wall, seen by two radars, lands in the same cells of the fused grid (within one cell)
  once each radar's cloud is put into base_link with its pose (the test's own rotation code);
* transforms from ``/tf_static`` (the package's static_transform processes), a missing one (that
  radar still publishes; the fused grid's diagnostics name what it lacks), one that changes while
  running (a warning, the new one used);
* a radar whose config does not load and one on another radar's topic are left out with a clear
  message while the others run.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, LaserScan, PointCloud2
from std_msgs.msg import Header

from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.radar import RadarSimulator
from radarsfd_core.sim.scenes import room_scene
from radarsfd_ros.conversions import image_from_cube
from radarsfd_ros.densify_node import DIAGNOSTICS_QOS, OCCUPANCY_QOS, POINTS_QOS
from ros_testing import NODE_START_TIMEOUT_S, NodeProcess, Probe, node_argv, read_cloud, stamp_key

RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
#: the robot's base in the simulated room (x in [0, 5], y in [-3, 3]): the far wall is at base x = 4
BASE_XY = np.array([1.0, 0.0])
ROOM = dict(width=6.0, depth=5.0)
FAR_WALL_X = 4.0
RESOLUTION = 0.1
#: radar name -> (x, y, yaw) in base_link
POSES = {
    "front_left": (0.2, 0.3, 0.1),
    "front_right": (0.2, -0.3, -0.1),
    "left": (0.0, 0.4, math.pi / 2),
}


def simulated_cubes(names: list[str], n_frames: int) -> dict[str, list[np.ndarray]]:
    """Each radar's own view of the room, ``n_frames`` frames (the robot stands still)."""
    sim = RadarSimulator(room_scene(**ROOM), default_radar_config(), seed=0)
    out = {}
    for name in names:
        x, y, yaw = POSES[name]
        out[name] = [sim.frame(BASE_XY + (x, y), yaw, i) for i in range(n_frames)]
    return out


def write_params(path: Path, radars: dict[str, dict], **node: object) -> Path:
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"radars": list(radars), **radars, **node}}}))
    return path


def radar_section(name: str, pose: bool = True, **extra: object) -> dict:
    x, y, yaw = POSES[name]
    section = {"frame_id": f"{name}_radar", **extra}
    if pose:
        section["pose"] = [x, y, 0.1, 0.0, 0.0, yaw]
    return section


def to_base(points: np.ndarray, name: str) -> np.ndarray:
    """A radar's points (its frame) in base_link, by the pose the test gave (independent of the package)."""
    x, y, yaw = POSES[name]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([c * points[:, 0] - s * points[:, 1] + x, s * points[:, 0] + c * points[:, 1] + y], axis=1)


def grid_array(msg: OccupancyGrid) -> np.ndarray:
    return np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)


def cell_of(xy: np.ndarray, msg: OccupancyGrid) -> np.ndarray:
    """(row, col) of base_link points in the grid message (row = y, col = x, nav_msgs)."""
    o, r = msg.info.origin.position, msg.info.resolution
    return np.stack([np.floor((xy[:, 1] - o.y) / r), np.floor((xy[:, 0] - o.x) / r)], axis=1).astype(int)


def statuses(probe: Probe, after: float) -> dict[str, DiagnosticStatus]:
    """The newest status of each name received after ``after``."""
    out: dict[str, DiagnosticStatus] = {}
    for t, m in probe.received["/diagnostics"]:
        if t > after:
            out.update({s.name: s for s in m.status})
    return out


class Radars:
    """The test's side: one publisher per radar and recording subscriptions of every output."""

    def __init__(self, probe: Probe, names: list[str], topic_of: dict[str, str] | None = None):
        self.probe, self.names = probe, names
        self.pubs = {}
        for name in names:
            for kind, msg_type, qos in (("points", PointCloud2, POINTS_QOS), ("scan", LaserScan, POINTS_QOS),
                                        ("occupancy", OccupancyGrid, OCCUPANCY_QOS)):
                probe.subscribe(msg_type, f"/{name}/radarsfd/{kind}", qos)
            topic = (topic_of or {}).get(name, f"/{name}/radar/adc")
            self.pubs[name] = probe.node.create_publisher(Image, topic, RELIABLE)
        probe.subscribe(OccupancyGrid, "/radarsfd/fused_occupancy", OCCUPANCY_QOS)
        probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)

    def inputs_reliable(self) -> bool:
        """Whether each radar's status says its adc input follows our reliable publisher (no re-match to come)."""
        s = statuses(self.probe, 0.0)
        values = [{kv.key: kv.value for kv in s[key].values} for key in
                  (f"densify_node: {n} densification" for n in self.names) if key in s]
        return len(values) == len(self.names) and all(
            f"/{n}/radar/adc: reliable" in v.get("input_qos", "") for n, v in zip(self.names, values))

    def stamp(self, i: int, name: str) -> Header:
        header = Header(frame_id=f"{name}_radar")
        header.stamp.sec, header.stamp.nanosec = 900 + i, 1000 * (1 + self.names.index(name))  # each radar its own
        return header

    def output(self, name: str, kind: str, header: Header):
        key = stamp_key(header.stamp)
        return next((m for m in self.probe.messages(f"/{name}/radarsfd/{kind}") if stamp_key(m.header.stamp) == key),
                    None)

    def send(self, cubes: dict[str, list[np.ndarray]], i: int, names: list[str], node: NodeProcess) -> None:
        """Frame ``i`` of each radar in ``names``, together, then wait for every one's three outputs."""
        headers = {name: self.stamp(i, name) for name in names}

        def missing() -> list[str]:
            return [n for n in names if any(self.output(n, k, headers[n]) is None for k in ("points", "scan", "occupancy"))]

        end = time.monotonic() + 60
        while todo := missing():  # again after a second, as a driver would stream (a QoS re-match can drop one)
            assert time.monotonic() < end, (f"frame {i} of {todo} never came out; diagnostics: "
                                            f"{[(s.name, s.message) for s in statuses(self.probe, 0.0).values()]}"
                                            f"\n{node.log()[-3000:]}")
            assert node.alive(), node.log()[-3000:]
            for name in todo:
                self.pubs[name].publish(image_from_cube(cubes[name][i], headers[name]))
            retry = time.monotonic() + 1.0
            while missing() and time.monotonic() < retry:
                self.probe.spin_for(0.05)


@pytest.fixture
def probe(rclpy_context):
    p = Probe("multi_radar_probe")
    yield p
    p.destroy()


def test_two_radars_own_outputs_and_the_wall_in_the_same_fused_cells(probe, tmp_path):
    names = ["front_left", "front_right"]
    cubes = simulated_cubes(names, 3)
    config = write_params(tmp_path / "radars.yaml", {n: radar_section(n) for n in names},
                          torch_threads=1, fused_resolution_m=RESOLUTION, fused_size_m=14.0, batch_window_s=0.2)
    node = NodeProcess(node_argv("--params-file", str(config)), tmp_path / "node.log")
    try:
        radars = Radars(probe, names)
        probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in radars.pubs.values()),
                         NODE_START_TIMEOUT_S * 2, "the node's radar inputs", node)
        probe.spin_until(lambda: radars.inputs_reliable(), 20, "reliable inputs (input_reliability auto)", node)
        for i in range(3):
            radars.send(cubes, i, names, node)

        # every output of every radar carries that radar's own stamp and frame
        for name in names:
            for i in range(3):
                header = radars.stamp(i, name)
                for kind in ("points", "scan", "occupancy"):
                    msg = radars.output(name, kind, header)
                    assert msg.header.frame_id == f"{name}_radar", (name, kind, msg.header.frame_id)
        # one /diagnostics status per radar, and the fused grid's
        wanted = {f"densify_node: {n} densification" for n in names} | {"densify_node: fused occupancy"}
        t_sent = time.monotonic()
        probe.spin_until(lambda: wanted <= set(statuses(probe, t_sent)), 10, "every radar's /diagnostics status", node)
        s = statuses(probe, t_sent)
        fused_status = s["densify_node: fused occupancy"]
        for n in names:  # frames sent together went through the model in one call (batch_window_s 0.2)
            v = {kv.key: kv.value for kv in s[f"densify_node: {n} densification"].values}
            assert int(v["frames_batched"]) >= 1 and v["frame_id"] == f"{n}_radar", v

        # the far wall: each radar's own cloud, put into base_link by the test, in the fused grid's cells
        probe.spin_until(lambda: any(m.header.stamp.sec == 902 for m in probe.messages("/radarsfd/fused_occupancy")),
                         10, "a fused grid holding the last frames", node)
        fused = next(m for m in reversed(probe.messages("/radarsfd/fused_occupancy")) if m.header.stamp.sec == 902)
        assert fused.header.frame_id == "base_link" and math.isclose(fused.info.resolution, RESOLUTION, rel_tol=1e-6)
        grid = grid_array(fused)
        wall_cols: dict[str, int] = {}
        for name in names:
            cloud = read_cloud(radars.output(name, "points", radars.stamp(2, name)))
            pts = to_base(np.stack([cloud["x"], cloud["y"]], axis=1), name)
            near = pts[(np.abs(pts[:, 0] - FAR_WALL_X) < 0.5) & (np.abs(pts[:, 1]) < 0.8)]
            assert len(near) >= 20, (name, len(near))
            cells = cell_of(near, fused)
            cols, counts = np.unique(cells[:, 1], return_counts=True)
            # the densest column is the wall's line (the model smears a wall over +-0.3 m around it)
            wall_cols[name] = int(cols[np.argmax(counts)])
            # where this radar saw the wall, the fused grid is occupied
            assert np.mean(grid[cells[:, 0], cells[:, 1]] > 50) > 0.8, (name, np.unique(grid[cells[:, 0], cells[:, 1]]))
        assert abs(wall_cols["front_left"] - wall_cols["front_right"]) <= 1, wall_cols
        true_col = math.floor((FAR_WALL_X - fused.info.origin.position.x) / RESOLUTION)
        assert all(abs(c - true_col) <= 1 for c in wall_cols.values()), (wall_cols, true_col)
        # unknown where no radar sees: behind the robot
        behind = cell_of(np.array([[-3.0, 0.0]]), fused)[0]
        assert grid[behind[0], behind[1]] == -1
        assert fused_status.level == DiagnosticStatus.OK, fused_status.message
    finally:
        assert node.stop() == 0, node.log()[-3000:]


def _static_transform(env: dict, name: str, tmp_path: Path, x: float, y: float, yaw: float) -> NodeProcess:
    argv = node_argv(module="radarsfd_ros.static_transform")[:-1] + [
        "--x", str(x), "--y", str(y), "--z", "0.1", "--yaw", str(yaw), "--frame-id", "base_link",
        "--child-frame-id", f"{name}_radar"]
    return NodeProcess(argv, tmp_path / f"tf_{name}_{time.monotonic_ns()}.log", env=env)


def test_three_radars_from_tf_static_missing_and_changing_transforms_and_bad_radars(probe, tmp_path, ros2_env):
    names = ["front_left", "front_right", "left"]
    cubes = simulated_cubes(names, 4)
    sections = {n: radar_section(n, pose=False) for n in names}
    sections["broken"] = {"radar_config": str(tmp_path / "no_such_radar.yaml"), "frame_id": "broken_radar"}
    sections["twin"] = {"adc_topic": "/front_left/radar/adc", "frame_id": "twin_radar"}
    config = write_params(tmp_path / "radars.yaml", sections, torch_threads=1, fused_resolution_m=RESOLUTION,
                          fused_size_m=14.0, input_timeout_s=30.0)
    tfs = [_static_transform(ros2_env, n, tmp_path, *POSES[n]) for n in names[:2]]  # "left" has none yet
    node = NodeProcess(node_argv("--params-file", str(config)), tmp_path / "node.log", env=ros2_env)
    try:
        radars = Radars(probe, names)
        probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in radars.pubs.values()),
                         NODE_START_TIMEOUT_S * 2, "the node's radar inputs", node)
        for i in range(2):
            radars.send(cubes, i, names, node)  # "left" publishes although it has no transform
        for name in names:
            assert radars.output(name, "scan", radars.stamp(1, name)).header.frame_id == f"{name}_radar"

        # the bad radars: left out, named, the others ran
        log = node.log()
        assert "radar 'broken' not started" in log and "no_such_radar.yaml" in log, log[-3000:]
        assert "radar 'twin' not started" in log and "/front_left/radar/adc" in log and "front_left" in log
        t = time.monotonic()
        probe.spin_until(lambda: "densify_node: fused occupancy" in statuses(probe, t), 10, "fresh diagnostics", node)
        s = statuses(probe, t)
        assert s["densify_node: broken densification"].level == DiagnosticStatus.ERROR
        assert "no_such_radar.yaml" in s["densify_node: broken densification"].message
        assert "front_left" in s["densify_node: twin densification"].message
        fused_status = s["densify_node: fused occupancy"]
        assert fused_status.level == DiagnosticStatus.WARN, fused_status
        assert "left" in fused_status.message and "base_link <- left_radar" in fused_status.message, fused_status.message
        fusing = {kv.key: kv.value for kv in fused_status.values}["fusing"]
        assert set(fusing.split(", ")) == {"front_left", "front_right"}, fusing

        # the missing transform arrives: all three fused
        tfs.append(_static_transform(ros2_env, "left", tmp_path, *POSES["left"]))
        def fusing_all() -> bool:
            st = statuses(probe, time.monotonic() - 1.0).get("densify_node: fused occupancy")
            return st is not None and st.level == DiagnosticStatus.OK and \
                len({kv.key: kv.value for kv in st.values}["fusing"].split(", ")) == 3
        probe.spin_until(fusing_all, 20, "the fused grid with all three radars", node)

        # a transform changes while running: warned, named, used
        tfs[0].stop()
        tfs[0] = _static_transform(ros2_env, "front_left", tmp_path, 0.5, 0.3, 0.15)
        probe.spin_until(lambda: "changed while running" in node.log(), 20, "the transform change warning", node)
        assert "front_left" in node.log().split("changed while running")[0].splitlines()[-1]
        radars.send(cubes, 2, names, node)
        assert node.alive()
    finally:
        code = node.stop()
        for tf in tfs:
            tf.stop()
        assert code == 0, node.log()[-3000:]


def test_a_managed_node_runs_a_radar_list_through_its_transitions(rclpy_context, tiny_model_dir):
    """configure -> activate -> deactivate -> cleanup -> configure: every radar's topics come and go, nothing leaks."""
    from rclpy.parameter import Parameter

    from radarsfd_ros.densify_lifecycle_node import DensifyLifecycleNode

    node = DensifyLifecycleNode(parameter_overrides=[
        Parameter("model_dir", value=str(tiny_model_dir)), Parameter("torch_threads", value=1),
        Parameter("radars", value=["a", "b"]), Parameter("a.frame_id", value="a_radar"),
        Parameter("a.pose", value=[0.0, 0.0, 0.1, 0.0, 0.0, 0.0]), Parameter("b.frame_id", value="b_radar"),
        Parameter("b.pose", value=[0.0, 0.2, 0.1, 0.0, 0.0, 1.0])], namespace="/managed_radars")

    def published() -> set[str]:
        return {t for t, _ in node.get_publisher_names_and_types_by_node(node.get_name(), node.get_namespace())}

    def inputs() -> set[str]:
        return {t for t, _ in node.get_subscriber_names_and_types_by_node(node.get_name(), node.get_namespace())}

    outputs = {f"/managed_radars/{r}/radarsfd/{k}" for r in "ab" for k in ("points", "scan", "occupancy", "bev")}
    try:
        for _ in range(2):
            assert node.trigger_configure().name == "SUCCESS"
            assert [c.label for c in node.densifier.channels] == ["a", "b"] and node.densifier.fused is not None
            assert outputs | {"/managed_radars/radarsfd/fused_occupancy"} <= published()
            assert node.trigger_activate().name == "SUCCESS"
            assert {"/managed_radars/a/radar/adc", "/managed_radars/b/radar/heatmap"} <= inputs()
            assert node.trigger_deactivate().name == "SUCCESS"
            assert not any("/radar/" in t for t in inputs())
            assert node.trigger_cleanup().name == "SUCCESS"
            assert node.densifier.fused is None and not node.densifier.channels
            assert not published() & outputs
    finally:
        node.destroy_node()
