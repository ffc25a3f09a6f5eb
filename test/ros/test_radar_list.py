"""radarsfd_ros.radar_list: a radar list parameters file read, defaults filled in, every bad file named.

Pure: YAML text in, records or a RadarListError out (no rclpy).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_ros.radar_list import Radar, RadarList, RadarListError, load_radar_list, resolve

REPO = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, body: str, header: str = "/**:\n  ros__parameters:\n") -> Path:
    path = tmp_path / "radars.yaml"
    path.write_text(header + textwrap.indent(textwrap.dedent(body), "    "))
    return path


TWO = """\
radars: [front, left]
front:
  namespace: fr
  adc_topic: /xwr_front/adc
  heatmap_topic: ""
  radar_config: /cfg/front.cfg
  frame_id: front_radar
  pose: [0.30, 0.0, 0.20, 0.0, 0.0, 0.0]
left:
  frame_id: left_radar
fused_frame: base_footprint
fused_resolution_m: 0.1
fused_size_m: 12.0
fused_rate_hz: 5.0
publish_fused: false
batch_window_s: 0.02
"""


def test_two_radars_with_every_field_and_the_defaults(tmp_path):
    radars = load_radar_list(write(tmp_path, TWO))
    assert radars.names == ("front", "left")
    assert radars.radars[0] == Radar(name="front", namespace="fr", adc_topic="/xwr_front/adc",
                                     heatmap_topic="fr/radar/heatmap",  # "" = <namespace>/radar/heatmap
                                     radar_config="/cfg/front.cfg", frame_id="front_radar",
                                     pose=(0.3, 0.0, 0.2, 0.0, 0.0, 0.0))
    # only frame_id given: namespace = the name, inputs <namespace>/radar/..., the node's radar_config, no pose
    assert radars.radars[1] == Radar(name="left", namespace="left", adc_topic="left/radar/adc",
                                     heatmap_topic="left/radar/heatmap", radar_config="", frame_id="left_radar",
                                     pose=None)
    assert (radars.fused_frame, radars.fused_resolution_m, radars.fused_size_m, radars.fused_rate_hz,
            radars.publish_fused, radars.batch_window_s) == ("base_footprint", 0.1, 12.0, 5.0, False, 0.02)
    assert radars.radars[0].output("points") == "fr/radarsfd/points"
    assert radars.radars[1].output("scan") == "left/radarsfd/scan"
    assert radars.fused_topic == "radarsfd/fused_occupancy"
    assert radars.source == str(tmp_path / "radars.yaml")


def test_fused_defaults_and_empty_section(tmp_path):
    radars = load_radar_list(write(tmp_path, "radars: [a]\na: {}\n"))
    assert radars.radars == (Radar("a", "a", "a/radar/adc", "a/radar/heatmap", "", "", None),)
    assert radars._replace(radars=(), source="") == RadarList(radars=())  # the schema's defaults
    assert (radars.fused_frame, radars.fused_size_m, radars.publish_fused) == ("base_link", 20.0, True)


@pytest.mark.parametrize("body", ["steps: 4\n", "radars: []\n", "radars:\n"])
def test_no_radars_is_the_single_radar_node(tmp_path, body):
    assert load_radar_list(write(tmp_path, body)).radars == ()


def test_node_sections_merge_and_flat_names_read_as_rcl_reads_them(tmp_path):
    path = tmp_path / "radars.yaml"
    path.write_text(textwrap.dedent("""\
        /**:
          ros__parameters:
            radars: [front]
            front.frame_id: f_radar
            front.pose: [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
        other_node:
          ros__parameters:
            radars: 12
        /r1/densify_node:
          ros__parameters:
            front:
              namespace: /ahead/   # node-relative whatever the slashes, as the node reads it
        """))
    radar = load_radar_list(path).radars[0]
    assert (radar.namespace, radar.frame_id, radar.pose, radar.adc_topic) == (
        "ahead", "f_radar", (1.0, 2.0, 3.0, 0.1, 0.2, 0.3), "ahead/radar/adc")


def test_the_shipped_example_places_three_radars_around_the_robot():
    radars = load_radar_list(REPO / "config" / "radars_example.yaml")
    assert radars.names == ("front", "left", "right")
    front, left, right = radars.radars
    assert radars.fused_frame == "base_link"
    assert front.pose[0] > 0 and abs(front.pose[5]) < 1e-9  # ahead, facing ahead
    assert left.pose[1] > 0 and left.pose[5] == pytest.approx(1.5708)  # left side, facing left
    assert right.pose[1] < 0 and right.pose[5] == pytest.approx(-1.5708)
    assert all(r.pose[2] > 0 and r.adc_topic == f"{r.name}/radar/adc" for r in radars.radars)
    assert len({r.frame_id for r in radars.radars}) == 3


def test_resolve_puts_the_node_namespace_in_front_of_relative_names():
    assert resolve("front/radarsfd/points") == "/front/radarsfd/points"
    assert resolve("front/radarsfd/points", "/r1/") == "/r1/front/radarsfd/points"
    assert resolve("/xwr/adc", "r1") == "/xwr/adc"


BAD = {
    # case: (radar list body, or a whole file with header=""; the message it must give)
    "a list, not a mapping": ("- radars: [a]\n", "expected a ROS 2 parameters file, a mapping", ""),
    "no node section": ("some_node:\n  ros__parameters:\n    radars: [a]\n", "no '/\\*\\*:' or 'densify_node:' section", ""),
    "no ros__parameters": ("/**:\n  radars: [a]\n", "expected a 'ros__parameters:' mapping", ""),
    "not YAML": ("/**: [unclosed\n", "not valid YAML", ""),
    "radars a string": ("radars: front\nfront: {}\n", r"radars: expected a list of radar names .* got 'front'", None),
    "radars numbers": ("radars: [1, 2]\n", r"radars: expected a list of radar names .* got \[1, 2\]", None),
    "radars mappings": ("radars: [{front: {}}]\n", "radars: expected a list of radar names", None),
    "bad name": ("radars: [front-left]\n", "'front-left' is not a radar name", None),
    "reserved name": ("radars: [fused_frame]\n", "'fused_frame' is a parameter of the node", None),
    "listed twice": ("radars: [a, a]\na: {}\n", "radars: a listed twice", None),
    "no section": ("radars: [front, left]\nfront: {frame_id: f}\n",
                   "radar 'left' is listed in radars but has no section 'left:'", None),
    "section not a mapping": ("radars: [a]\na: 3\n", "radar 'a': expected a section", None),
    "unknown key": ("radars: [a]\na: {frame: x}\n", "radar 'a': unknown key\\(s\\) frame", None),
    "namespace not a string": ("radars: [a]\na: {namespace: 5}\n", "radar 'a': namespace: expected a string, got 5", None),
    "bad namespace": ("radars: [a]\na: {namespace: 'x y'}\n", "radar 'a': namespace: 'x y' is not a ROS namespace", None),
    "bad topic": ("radars: [a]\na: {adc_topic: '/x//adc'}\n", "radar 'a': adc_topic: '/x//adc' is not a ROS topic", None),
    "pose 5 numbers": ("radars: [a]\na: {frame_id: f, pose: [0.0, 0.0, 0.0, 0.0, 0.0]}\n",
                       r"radar 'a': pose: expected 6 numbers \[x, y, z, roll, pitch, yaw\]", None),
    "pose strings": ("radars: [a]\na: {frame_id: f, pose: ['0.1', 0.0, 0.0, 0.0, 0.0, 0.0]}\n",
                     "radar 'a': pose: expected 6 numbers", None),
    "pose a mapping": ("radars: [a]\na: {frame_id: f, pose: {x: 0.1}}\n", "radar 'a': pose: expected 6 numbers", None),
    "pose integers": ("radars: [a]\na: {frame_id: f, pose: [0.3, 0, 0.2, 0.0, 0.0, 0.0]}\n",
                      r"radar 'a': pose: write every number with a decimal point \(0.0, not 0\)", None),
    "pose not finite": ("radars: [a]\na: {frame_id: f, pose: [.nan, 0.0, 0.0, 0.0, 0.0, 0.0]}\n",
                        "radar 'a': pose: expected finite numbers", None),
    "pose without frame": ("radars: [a]\na: {pose: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]}\n",
                           "radar 'a': pose is given but frame_id is empty", None),
    "pose of the fused frame": ("radars: [a]\na: {frame_id: base_link, pose: [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]}\n",
                                "radar 'a': frame_id 'base_link' is fused_frame itself", None),
    "same adc topic": ("radars: [a, b]\na: {adc_topic: /radar/adc}\nb: {adc_topic: /radar/adc}\n",
                       "radars a and b have the same adc topic '/radar/adc'", None),
    "same default heatmap topic": ("radars: [a, b]\na: {namespace: n}\nb: {namespace: n, adc_topic: /x/adc}\n",
                               "radars a and b have the same heatmap topic 'n/radar/heatmap'", None),
    "same frame": ("radars: [a, b]\na: {frame_id: r}\nb: {frame_id: r}\n", "radars a and b have the same frame 'r'", None),
    "same namespace": ("radars: [a, b]\na: {namespace: n, adc_topic: /a1, heatmap_topic: /a2}\nb: {namespace: n}\n",
                       "radars a and b have the same namespace", None),
    "fused size integer": ("fused_size_m: 20\n", r"fused_size_m: expected a number with a decimal point, got 20 "
                                                 r"\(write 20.0", None),
    "fused size negative": ("fused_size_m: -1.0\n", "fused_size_m: expected > 0, got -1.0", None),
    "fused resolution zero": ("fused_resolution_m: 0.0\n", "fused_resolution_m: expected > 0", None),
    "grid smaller than a cell": ("fused_size_m: 0.01\n", "fused_size_m 0.01 is smaller than one cell", None),
    "rate negative": ("fused_rate_hz: -2.0\n", "fused_rate_hz: expected >= 0, got -2.0", None),
    "publish_fused a string": ("publish_fused: 'yes'\n", "publish_fused: expected true or false, got 'yes'", None),
    "fused_frame empty": ("fused_frame: ''\n", "fused_frame: expected a frame name", None),
    "value and section": ("radars: [a]\na: {frame_id: f}\na.frame_id.x: 1\n", "is both a value and a section", None),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_radar_lists_name_the_problem(tmp_path, case):
    body, message, header = BAD[case]
    path = write(tmp_path, body) if header is None else tmp_path / "radars.yaml"
    if header is not None:
        path.write_text(body)
    with pytest.raises(RadarListError, match=message) as err:
        load_radar_list(path)
    assert str(path) in str(err.value)  # the message names the file
    assert isinstance(err.value, ConfigError) and isinstance(err.value, ValueError)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(RadarListError, match=r"radar list .*nope.yaml: cannot read it"):
        load_radar_list(tmp_path / "nope.yaml")
