"""bringup.launch.py radars:=FILE with the real `ros2 launch` on the colcon-built package, and its RViz config.

Pure part: radarsfd_ros.rviz_config builds, from the shipped rviz/radarsfd.rviz, a config showing
every radar's outputs and the fused grid. Launched part: one launch with two radars (one with its
own namespace and an absolute adc topic) under namespace r2 and a tiny model: /tf_static carries
both radars' transforms (fused_frame -> frame_id, with their poses, read with `ros2 topic echo`),
one node serves both radars (each radar's outputs and the fused grid in the graph with their
types, each radar's input subscribed), the RViz config the launch wrote names exactly those topics
and parses as YAML, and SIGINT ends it all. Bad radar files end `ros2 launch` with the message.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from radarsfd_ros.radar_list import load_radar_list, parse_radar_list
from radarsfd_ros.rviz_config import build_rviz_config, display_topics, load_template, write_rviz_config
from ros_testing import GRAPH_TIMEOUT_S, NODE_START_TIMEOUT_S, REPO, NodeProcess, Probe, echo_static_transform

from test_bringup import DISPLAY_TYPES, launch_env

RVIZ = REPO / "rviz" / "radarsfd.rviz"
DISPLAY_TYPES = {**DISPLAY_TYPES, "rviz_default_plugins/LaserScan": "sensor_msgs/msg/LaserScan"}
NS, FUSED = "r2", "base_test"
FRONT_POSE = (0.3, 0.0, 0.2, 0.0, 0.0, 0.0)
LEFT_POSE = (0.05, 0.15, 0.25, 0.0, 0.1, 1.5708)
RADARS = f"""\
/**:
  ros__parameters:
    radars: [front, left]
    front:
      frame_id: front_radar
      pose: [{", ".join(map(str, FRONT_POSE))}]
    left:
      namespace: port
      adc_topic: /drv_left/adc
      frame_id: left_radar
      pose: [{", ".join(map(str, LEFT_POSE))}]
    fused_frame: {FUSED}
    fused_resolution_m: 0.1
    fused_size_m: 10.0
"""
#: what each radar's outputs and the fused grid resolve to under namespace r2
EXPECTED_TOPICS = {
    **{f"/{NS}/{ns}/radarsfd/{out}": kind for ns in ("front", "port") for out, kind in (
        ("points", "rviz_default_plugins/PointCloud2"), ("occupancy", "rviz_default_plugins/Map"),
        ("scan", "rviz_default_plugins/LaserScan"), ("bev", "rviz_default_plugins/Image"))},
    f"/{NS}/radarsfd/fused_occupancy": "rviz_default_plugins/Map",
}


# -- the RViz generator (pure) ----------------------------------------------------------------
def two_radars():
    return parse_radar_list(yaml.safe_load(RADARS), source="RADARS")


def test_rviz_config_shows_every_radar_and_the_fused_grid_in_the_fused_frame(tmp_path):
    template = load_template(RVIZ)
    config = build_rviz_config(two_radars(), template, NS)
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == FUSED
    assert display_topics(config) == EXPECTED_TOPICS
    classes = [d["Class"] for d in manager["Displays"]]
    assert "rviz_default_plugins/Grid" in classes and "rviz_default_plugins/TF" in classes  # the template's kept
    names = [d["Name"] for d in manager["Displays"]]
    assert len(set(names)) == len(names), names  # RViz tells displays apart by name
    by_topic = {d["Topic"]["Value"]: d for d in manager["Displays"] if "Topic" in d}
    fused = by_topic[f"/{NS}/radarsfd/fused_occupancy"]
    assert fused["Enabled"] and fused["Topic"]["Durability Policy"] == "Transient Local"  # latched, as the grids
    points = by_topic[f"/{NS}/port/radarsfd/points"]
    assert (points["Color Transformer"], points["Channel Name"]) == ("Intensity", "intensity")  # the template's
    assert not by_topic[f"/{NS}/front/radarsfd/occupancy"]["Enabled"]  # the fused grid draws it
    assert template == load_template(RVIZ)  # the template is not modified
    for key in ("Panels", "Window Geometry"):
        assert config[key] == template[key]
    assert manager["Views"] == template["Visualization Manager"]["Views"]

    path = write_rviz_config(config, tmp_path / "two.rviz", header="two radars\nsecond line")
    text = path.read_text()
    assert text.startswith("# two radars\n# second line\n")
    assert yaml.safe_load(text) == config


def test_rviz_config_without_the_fused_grid_and_in_the_root_namespace():
    radars = two_radars()._replace(publish_fused=False)
    config = build_rviz_config(radars, load_template(RVIZ))
    topics = display_topics(config)
    assert "/radarsfd/fused_occupancy" not in topics and "/front/radarsfd/points" in topics
    assert set(topics) == {t.removeprefix(f"/{NS}") for t in EXPECTED_TOPICS} - {"/radarsfd/fused_occupancy"}
    by_topic = {d["Topic"]["Value"]: d for d in config["Visualization Manager"]["Displays"] if "Topic" in d}
    assert by_topic["/front/radarsfd/occupancy"]["Enabled"]  # no fused grid: each radar's grid shows


def test_rviz_template_without_an_output_display_is_refused():
    template = load_template(RVIZ)
    template["Visualization Manager"]["Displays"] = [d for d in template["Visualization Manager"]["Displays"]
                                                     if d["Class"] != "rviz_default_plugins/Image"]
    with pytest.raises(ValueError, match="no rviz_default_plugins/Image display"):
        build_rviz_config(two_radars(), template)


# -- the installed example ---------------------------------------------------------------------
def test_installed_example_is_a_params_file_rcl_accepts(colcon_install, ros2_env):
    example = colcon_install / "radarsfd_ros" / "share" / "radarsfd_ros" / "config" / "radars_example.yaml"
    assert example.is_file()
    assert load_radar_list(example).names == ("front", "left", "right")
    # rcl's parser is stricter than YAML (typed values, no mixed lists): the node must be able to read it
    probe = ("import sys, rclpy; from rclpy.node import Node; "
             "rclpy.init(args=['x', '--ros-args', '--params-file', sys.argv[1]]); "
             "n = Node('densify_node', automatically_declare_parameters_from_overrides=True); "
             "print(n.get_parameter('radars').value, n.get_parameter('right.pose').value)")
    out = subprocess.run([sys.executable, "-c", probe, str(example)], env=ros2_env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "['front', 'left', 'right']" in out.stdout and "-1.5708" in out.stdout, out.stdout


# -- the launch ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bringup(rclpy_context, ros2_env, colcon_install, tiny_model_dir, tmp_path_factory):
    logs = tmp_path_factory.mktemp("bringup_radars")
    params = logs / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n"
                      f"    model_dir: \"{tiny_model_dir}\"\n    torch_threads: 1\n    diagnostics_period_s: 0.2\n")
    radars = logs / "two_radars.yaml"
    radars.write_text(RADARS)
    env = launch_env(ros2_env, colcon_install)
    env["ROS_LOG_DIR"] = str(logs / "ros_log")  # the launch writes the RViz config into its log directory
    probe = Probe("bringup_radars_probe")
    argv = ["ros2", "launch", "radarsfd_ros", "bringup.launch.py", f"namespace:={NS}", f"params_file:={params}",
            f"radars:={radars}", "rviz:=true", "log_level:=info"]
    launch = NodeProcess(argv, logs / "launch.log", env=env)
    yield launch, probe, env, logs
    probe.destroy()
    if launch.alive():
        launch.stop()


def test_tf_static_carries_every_radar_pose(bringup):
    launch, _, env, _ = bringup
    for child, (x, y, z, roll, pitch, yaw) in (("front_radar", FRONT_POSE), ("left_radar", LEFT_POSE)):
        tf = echo_static_transform(env, child)
        assert (tf["header"]["frame_id"], tf["child_frame_id"]) == (FUSED, child)
        t, q = tf["transform"]["translation"], tf["transform"]["rotation"]
        assert (t["x"], t["y"], t["z"]) == pytest.approx((x, y, z))
        # R = Rz(yaw) Ry(pitch) Rx(roll) (tf2's setRPY), written out independently of static_transform.py
        cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
        expected = (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                    cr * cp * cy + sr * sp * sy)
        assert (q["x"], q["y"], q["z"], q["w"]) == pytest.approx(expected, abs=1e-6), child
    assert launch.alive()


def test_one_node_serves_both_radars_and_the_fused_grid(bringup):
    launch, probe, _, _ = bringup
    expected = {topic: DISPLAY_TYPES[display] for topic, display in EXPECTED_TOPICS.items()}

    def published() -> bool:
        graph = dict(probe.node.get_topic_names_and_types())
        return all(kind in graph.get(topic, []) for topic, kind in expected.items())

    try:
        probe.spin_until(published, NODE_START_TIMEOUT_S + 60, "both radars' outputs and the fused grid", launch)
    except AssertionError:
        pass  # the assertion below names what is missing
    graph = dict(probe.node.get_topic_names_and_types())
    missing = {t: graph.get(t) for t, kind in expected.items() if kind not in graph.get(t, [])}
    assert not missing, f"missing or mistyped outputs {missing}\nlaunch log:\n{launch.log()[-3000:]}"
    probe.spin_until(lambda: ("densify_node", f"/{NS}") in probe.node.get_node_names_and_namespaces(),
                     GRAPH_TIMEOUT_S, f"densify_node under /{NS}", launch)
    publishers = {t for t, _ in probe.node.get_publisher_names_and_types_by_node("densify_node", f"/{NS}")}
    assert set(expected) <= publishers, set(expected) - publishers  # all from the one node
    inputs = {f"/{NS}/front/radar/adc", "/drv_left/adc"}  # front: "" = <namespace>/radar/adc; left: absolute
    probe.spin_until(lambda: inputs <= {t for t, _ in probe.node.get_subscriber_names_and_types_by_node(
        "densify_node", f"/{NS}")}, GRAPH_TIMEOUT_S, "both radars' adc inputs subscribed", launch)

    import psutil

    cmdlines = [" ".join(c.cmdline()) for c in psutil.Process(launch.pid).children(recursive=True) if c.is_running()]
    assert sum("densify_node" in c and "static_transform" not in c for c in cmdlines) == 1, cmdlines
    assert sum("static_transform" in c for c in cmdlines) == 2, cmdlines
    log = launch.log()
    assert "rviz2 is not installed here" in log


def test_launch_writes_an_rviz_config_with_every_radar(bringup):
    launch, probe, _, logs = bringup
    probe.spin_until(lambda: "RViz config for 2 radars" in launch.log(), 60, "the RViz config's log line", launch)
    path = Path(re.search(r"RViz config for 2 radars \(\d+ topics\): (\S+\.rviz)", launch.log()).group(1))
    assert path.is_file() and (logs / "ros_log") in path.parents, path  # under the launch's log directory
    config = yaml.safe_load(path.read_text())
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == FUSED
    assert display_topics(config) == EXPECTED_TOPICS


def test_sigint_ends_the_launch_cleanly(bringup):
    launch, _, _, _ = bringup
    import psutil

    children = psutil.Process(launch.pid).children(recursive=True)
    assert launch.stop(timeout=60) == 0, launch.log()[-3000:]
    _, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [p.cmdline() for p in alive]
    assert "Traceback" not in launch.log(), launch.log()[-3000:]


BAD_FILES = {
    "pose without frame_id": ("radars: [front]\nfront:\n  pose: [0.3, 0.0, 0.2, 0.0, 0.0, 0.0]\n",
                              "radar 'front': pose is given but frame_id is empty"),
    "a name without its section": ("radars: [front, left]\nfront:\n  frame_id: f\n",
                                   "radar 'left' is listed in radars but has no section 'left:'"),
    "pose of 5 numbers": ("radars: [front]\nfront:\n  frame_id: f\n  pose: [0.3, 0.0, 0.2, 0.0, 0.0]\n",
                          "radar 'front': pose: expected 6 numbers"),
    "no radars": ("fused_frame: base_link\n", "the file lists no radars"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_radar_file_ends_the_launch_with_its_message(ros2_env, colcon_install, tmp_path, case):
    body, message = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters:\n" + textwrap.indent(body, "    "))
    env = launch_env(ros2_env, colcon_install)
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    launch = NodeProcess(["ros2", "launch", "radarsfd_ros", "bringup.launch.py", f"radars:={path}"],
                         tmp_path / "launch.log", env=env)
    try:
        launch.proc.wait(90)
    except subprocess.TimeoutExpired:
        launch.stop(timeout=60)  # SIGINT: ros2 launch ends what it started
        pytest.fail(f"the launch kept running on a bad radar file ({case}):\n{launch.log()[-3000:]}")
    text = launch.log()
    assert launch.stop() != 0, text[-3000:]
    assert message in text and str(path) in text, text[-3000:]
    assert "process started" not in text, text[-3000:]  # nothing started on a bad file
