"""The radar list of a multi-radar ``densify_node``: read and check a ROS 2 parameters file (no rclpy).

The file is an ordinary ``--params-file`` (so ``ros2 launch ... radars:=FILE`` hands it to the node
as is); radars are listed by name and each has its own section, like nav2's plugin lists::

    /**:
      ros__parameters:
        radars: [front, left]        # names; absent or empty = one radar on radar/adc (the single-radar node)
        front:
          namespace: front           # output namespace (default: the name): front/radarsfd/points, .../occupancy,
                                     #   .../scan, .../bev
          adc_topic: ""              # "" = <namespace>/radar/adc (node-relative)
          heatmap_topic: ""          # "" = <namespace>/radar/heatmap
          radar_config: ""           # "" = the node's radar_config
          frame_id: front_radar      # frame of this radar's outputs; "" = the input's header.frame_id
          pose: [0.30, 0.0, 0.20, 0.0, 0.0, 0.0]   # x y z (m) roll pitch yaw (rad) in fused_frame; absent = from /tf_static
        left: {...}
        fused_frame: base_link       # the fused grid's frame
        fused_resolution_m: 0.05
        fused_size_m: 20.0           # square, centred on fused_frame's origin
        fused_rate_hz: 0.0           # 0 = the slowest radar's frame rate
        publish_fused: true          # radarsfd/fused_occupancy (nav_msgs/OccupancyGrid, node-relative)
        batch_window_s: 0.01

Topic names stay node-relative, as the node sees them: ``adc_topic: ""`` becomes
``<namespace>/radar/adc``, ``heatmap_topic: ""`` ``<namespace>/radar/heatmap`` and the outputs are
``<namespace>/radarsfd/<output>``; the node's own namespace (``ros2 launch ... namespace:=r1``)
comes in front of every relative name (:func:`resolve`). A topic starting with ``/`` is absolute; a
namespace is always node-relative (``/front`` reads as ``front``).

ROS parameters are typed and rcl rejects mixed lists, so numbers that are doubles must be written as
doubles: ``pose: [0.3, 0.0, 0.2, 0.0, 0.0, 0.0]`` (not ``[0.3, 0, ...]``), ``fused_size_m: 20.0``.
Sections may also be written flat (``front.pose: [...]``), as rcl reads them.

Every problem raises :class:`RadarListError` (a :class:`~radarsfd_core.errors.ConfigError`) naming
the file, the radar and the value.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from radarsfd_core.errors import ConfigError

__all__ = ["FUSED_DEFAULTS", "FUSED_TOPIC", "NODE_NAME", "OUTPUTS", "RADAR_KEYS", "Radar", "RadarList", "RadarListError", "load_radar_list",
           "parse_radar", "parse_radar_list", "resolve"]

#: the node the bringup launch starts; a file's ``densify_node:`` section applies to it as ``/**:`` does
NODE_NAME = "densify_node"
#: a radar's outputs, ``<namespace>/radarsfd/<output>``
OUTPUTS = ("points", "occupancy", "scan", "bev")
#: the keys of a radar's section
RADAR_KEYS = ("namespace", "adc_topic", "heatmap_topic", "radar_config", "frame_id", "pose")
#: the fused grid's parameters and their defaults
FUSED_DEFAULTS: dict[str, Any] = {"fused_frame": "base_link", "fused_resolution_m": 0.05, "fused_size_m": 20.0,
                                  "fused_rate_hz": 0.0, "publish_fused": True, "batch_window_s": 0.01}
FUSED_TOPIC = "radarsfd/fused_occupancy"

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_NAMESPACE = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*/?\Z")
_TOPIC = re.compile(r"(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*\Z")
_FRAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]*\Z")


class RadarListError(ConfigError):
    """A radar list file is missing, malformed or inconsistent; the message names the radar and value."""


def resolve(name: str, namespace: str = "") -> str:
    """The absolute name of a node-relative ``name`` for a node in ``namespace`` (``/`` names stay)."""
    if name.startswith("/"):
        return name
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


class Radar(NamedTuple):
    """One radar of the list, defaults filled in (topics node-relative, as in the file)."""

    name: str
    namespace: str
    adc_topic: str
    heatmap_topic: str
    radar_config: str  # "" = the node's radar_config
    frame_id: str  # "" = the input's header.frame_id
    pose: tuple[float, float, float, float, float, float] | None  # x y z (m) roll pitch yaw (rad) in fused_frame

    def output(self, which: str) -> str:
        """The node-relative topic of output ``which`` (one of :data:`OUTPUTS`)."""
        if which not in OUTPUTS:
            raise ValueError(f"output: expected one of {OUTPUTS}, got {which!r}")
        return f"{self.namespace}/radarsfd/{which}"


class RadarList(NamedTuple):
    """A parsed radar list: the radars in file order and the fused grid's settings."""

    radars: tuple[Radar, ...]
    fused_frame: str = "base_link"
    fused_resolution_m: float = 0.05
    fused_size_m: float = 20.0
    fused_rate_hz: float = 0.0  # 0 = the slowest radar's frame rate
    publish_fused: bool = True
    batch_window_s: float = 0.01
    source: str = ""  # the file it came from

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(r.name for r in self.radars)

    @property
    def fused_topic(self) -> str:
        """The node-relative topic of the fused grid."""
        return FUSED_TOPIC


def load_radar_list(path: str | Path, node_name: str = NODE_NAME) -> RadarList:
    """Read and check the radar list in the parameters file ``path`` (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RadarListError(f"radar list {path}: cannot read it ({exc.strerror or exc})") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RadarListError(f"radar list {path}: not valid YAML ({exc})".replace("\n", " ")) from None
    return parse_radar_list(document, source=str(path), node_name=node_name)


def parse_radar_list(document: Any, source: str = "<radar list>", node_name: str = NODE_NAME) -> RadarList:
    """Check a loaded parameters file (``yaml.safe_load``'s result) and return its radar list."""
    where = f"radar list {source}"
    params = _nested(_node_parameters(document, where, node_name), where)

    names = params.get("radars", [])
    if names is None:
        names = []
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise RadarListError(f"{where}: radars: expected a list of radar names such as [front, left], got {names!r}")
    for n in names:
        if not _NAME.match(n):
            raise RadarListError(f"{where}: radars: {n!r} is not a radar name (a letter, then letters, digits or _)")
        if n in FUSED_DEFAULTS or n == "radars":
            raise RadarListError(f"{where}: radars: {n!r} is a parameter of the node, not a free radar name")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise RadarListError(f"{where}: radars: {', '.join(twice)} listed twice")

    fused = {key: _typed(params.get(key, default), default, key, where) for key, default in FUSED_DEFAULTS.items()}
    if not fused["fused_frame"] or not _FRAME.match(fused["fused_frame"]):
        raise RadarListError(f"{where}: fused_frame: expected a frame name such as base_link, got {fused['fused_frame']!r}")
    for key in ("fused_resolution_m", "fused_size_m"):
        if not fused[key] > 0:
            raise RadarListError(f"{where}: {key}: expected > 0, got {fused[key]}")
    if fused["fused_size_m"] < fused["fused_resolution_m"]:
        raise RadarListError(f"{where}: fused_size_m {fused['fused_size_m']} is smaller than one cell "
                             f"(fused_resolution_m {fused['fused_resolution_m']})")
    for key in ("fused_rate_hz", "batch_window_s"):
        if not fused[key] >= 0:
            raise RadarListError(f"{where}: {key}: expected >= 0, got {fused[key]}")

    radars = tuple(parse_radar(n, params, fused["fused_frame"], where) for n in names)
    for what, key in (("adc topic", lambda r: r.adc_topic), ("heatmap topic", lambda r: r.heatmap_topic),
                      ("frame", lambda r: r.frame_id), ("namespace (their outputs)", lambda r: r.namespace)):
        seen: dict[str, str] = {}
        for r in radars:
            value = key(r)
            if value and value in seen:
                raise RadarListError(f"{where}: radars {seen[value]} and {r.name} have the same {what} {value!r}")
            seen.setdefault(value, r.name)
    return RadarList(radars=radars, **fused, source=source)


def _node_parameters(document: Any, where: str, node_name: str) -> dict:
    """The ``ros__parameters`` that apply to ``node_name`` (``/**``, ``densify_node``, ``/ns/densify_node``), merged."""
    if not isinstance(document, dict):
        raise RadarListError(f"{where}: expected a ROS 2 parameters file, a mapping such as "
                             f"'/**: {{ros__parameters: {{radars: [front, left], ...}}}}', got {type(document).__name__}")
    merged: dict = {}
    found = False
    for key, section in document.items():
        if not isinstance(key, str) or not (key in ("/**", "**") or key.rstrip("/").split("/")[-1] in (node_name, "*", "**")):
            continue
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise RadarListError(f"{where}: {key}: expected a 'ros__parameters:' mapping under it")
        values = section["ros__parameters"]
        if not isinstance(values, dict):
            raise RadarListError(f"{where}: {key}: ros__parameters: expected a mapping, got {values!r}")
        merged.update(values)
        found = True
    if not found:
        raise RadarListError(f"{where}: no '/**:' or '{node_name}:' section with ros__parameters (top-level keys: "
                             f"{', '.join(map(str, document)) or 'none'})")
    return merged


def _nested(params: dict, where: str) -> dict:
    """Flat dotted names (``front.pose``) folded into sections, as rcl reads them."""
    out: dict = {}
    for key, value in params.items():
        parts = str(key).split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise RadarListError(f"{where}: {'.'.join(parts[:i + 1])} is both a value and a section")
        leaf = parts[-1]
        if isinstance(value, dict):
            sub = _nested(value, where)
            if not isinstance(node.setdefault(leaf, {}), dict):
                raise RadarListError(f"{where}: {key} is both a value and a section")
            node[leaf].update(sub)
        elif isinstance(node.get(leaf), dict):
            raise RadarListError(f"{where}: {key} is both a value and a section")
        else:
            node[leaf] = value
    return out


def _typed(value: Any, default: Any, key: str, where: str) -> Any:
    """``value`` checked against the ROS type of ``default`` (bool, double or string)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise RadarListError(f"{where}: {key}: expected true or false, got {value!r}")
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, float):
            hint = f" (write {value}.0: ROS reads {value} as an integer parameter)" if isinstance(value, int) \
                and not isinstance(value, bool) else ""
            raise RadarListError(f"{where}: {key}: expected a number with a decimal point, got {value!r}{hint}")
        if not math.isfinite(value):
            raise RadarListError(f"{where}: {key}: expected a finite number, got {value!r}")
    elif not isinstance(value, str):
        raise RadarListError(f"{where}: {key}: expected a string, got {value!r}")
    return value


def parse_radar(name: str, params: dict, fused_frame: str, where: str) -> Radar:
    """One radar's section of ``params`` (the node's parameters, nested) with its defaults filled in.

    The one place a radar's defaults and checks live: the bringup launch reads the file with it,
    the node its declared parameters. RadarListError names ``where``, the radar and the value.
    """
    if name not in params:
        raise RadarListError(f"{where}: radar {name!r} is listed in radars but has no section '{name}:' "
                             f"(give at least its frame_id: '{name}: {{frame_id: {name}_radar}}')")
    section = params[name]
    if not isinstance(section, dict):
        raise RadarListError(f"{where}: radar {name!r}: expected a section (a mapping of {', '.join(RADAR_KEYS)}), "
                             f"got {section!r}")
    unknown = sorted(set(section) - set(RADAR_KEYS))
    if unknown:
        raise RadarListError(f"{where}: radar {name!r}: unknown key(s) {', '.join(map(str, unknown))} "
                             f"(expected {', '.join(RADAR_KEYS)})")
    at = f"{where}: radar {name!r}"
    values = {key: _typed(section.get(key, ""), "", key, at) for key in RADAR_KEYS if key != "pose"}

    namespace = values["namespace"] or name
    if not _NAMESPACE.match(namespace):
        raise RadarListError(f"{at}: namespace: {namespace!r} is not a ROS namespace (letters, digits, _ and /)")
    namespace = namespace.strip("/")  # always node-relative, as the node reads it
    adc = values["adc_topic"] or f"{namespace}/radar/adc"
    heatmap = values["heatmap_topic"] or f"{namespace}/radar/heatmap"
    for key, topic in (("adc_topic", adc), ("heatmap_topic", heatmap)):
        if not _TOPIC.match(topic):
            raise RadarListError(f"{at}: {key}: {topic!r} is not a ROS topic name")
    frame = values["frame_id"]
    if frame and not _FRAME.match(frame):
        raise RadarListError(f"{at}: frame_id: {frame!r} is not a frame name")

    pose = section.get("pose")
    if pose is not None:
        if (not isinstance(pose, list) or len(pose) != 6
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pose)):
            raise RadarListError(f"{at}: pose: expected 6 numbers [x, y, z, roll, pitch, yaw] (m, rad), got {pose!r}")
        ints = [v for v in pose if not isinstance(v, float)]
        if ints:
            raise RadarListError(f"{at}: pose: write every number with a decimal point (0.0, not 0): ROS rejects "
                                 f"a list mixing integers and doubles, got {pose!r}")
        if not all(math.isfinite(v) for v in pose):
            raise RadarListError(f"{at}: pose: expected finite numbers, got {pose!r}")
        if not frame:
            raise RadarListError(f"{at}: pose is given but frame_id is empty: the pose places frame_id in "
                                 f"{fused_frame}, so name the radar's frame (frame_id: {name}_radar)")
        if frame == fused_frame:
            raise RadarListError(f"{at}: frame_id {frame!r} is fused_frame itself; a pose needs the radar's own frame")
        pose = tuple(float(v) for v in pose)
    return Radar(name=name, namespace=namespace, adc_topic=adc, heatmap_topic=heatmap,
                 radar_config=values["radar_config"], frame_id=frame, pose=pose)
