"""An RViz 2 configuration for a radar list: every radar's outputs and the fused grid (no rclpy).

The shipped ``rviz/radarsfd.rviz`` is the template: its grid, TF, tools, views and window stay; its
occupancy (``Map``), points (``PointCloud2``) and BEV (``Image``) displays are repeated once per
radar, named after the radar and pointed at its topics; each radar gets a ``LaserScan`` display of
its ``scan``, and one ``Map`` display shows the fused grid. Fixed frame: the list's ``fused_frame``.
Per-radar occupancy grids start hidden (the fused grid already draws them; tick one to see it alone).

Topics are absolute: the radar list's node-relative names resolved in the node's namespace
(:func:`radarsfd_ros.radar_list.resolve`), so RViz needs no remapping.

    config = build_rviz_config(load_radar_list("radars.yaml"), load_template("rviz/radarsfd.rviz"))
    write_rviz_config(config, "/tmp/radars.rviz")
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from radarsfd_ros.radar_list import RadarList, resolve

__all__ = ["LASER_SCAN_DISPLAY", "build_rviz_config", "display_topics", "load_template", "write_rviz_config"]

MAP, POINTS, IMAGE, SCAN = ("rviz_default_plugins/Map", "rviz_default_plugins/PointCloud2",
                            "rviz_default_plugins/Image", "rviz_default_plugins/LaserScan")
#: template display class -> the radar output it shows
PER_RADAR = {MAP: "occupancy", POINTS: "points", IMAGE: "bev"}

#: the scan display (the shipped template has none: the single-radar view has no scan)
LASER_SCAN_DISPLAY: dict[str, Any] = {
    "Alpha": 1, "Autocompute Intensity Bounds": True, "Class": SCAN, "Color": "255; 170; 0",
    "Color Transformer": "FlatColor", "Decay Time": 0, "Enabled": True, "Name": "scan",
    "Position Transformer": "XYZ", "Selectable": True, "Size (Pixels)": 3, "Size (m)": 0.04,
    "Style": "Flat Squares", "Use Fixed Frame": True, "Use rainbow": True, "Value": True,
    "Topic": {"Depth": 5, "Durability Policy": "Volatile", "Filter size": 10, "History Policy": "Keep Last",
              "Reliability Policy": "Best Effort", "Value": "/radarsfd/scan"},
}


def load_template(path: str | Path) -> dict:
    """An RViz config file as a dict (``.rviz`` files are YAML)."""
    config = yaml.safe_load(Path(path).read_text())
    if not isinstance(config, dict) or not isinstance(config.get("Visualization Manager"), dict):
        raise ValueError(f"RViz template {path}: expected a config with a 'Visualization Manager' section")
    return config


def build_rviz_config(radars: RadarList, template: dict, node_namespace: str = "") -> dict:
    """``template`` with its output displays repeated for every radar of ``radars`` and the fused grid added.

    ``node_namespace`` is the densify node's namespace: the radars' topics resolve under it.
    """
    config = copy.deepcopy(template)
    manager = config["Visualization Manager"]
    displays = manager.get("Displays") or []
    outputs = {d["Class"]: d for d in displays if d.get("Class") in PER_RADAR}
    missing = sorted(set(PER_RADAR) - set(outputs))
    if missing:
        raise ValueError(f"RViz template: no {', '.join(missing)} display to copy for the radars")
    kept = [d for d in displays if d.get("Class") not in PER_RADAR]

    generated = []
    if radars.publish_fused:
        fused = copy.deepcopy(outputs[MAP])
        fused.update(Name="RadarSFD fused occupancy (all radars)", Enabled=True, Value=True)
        fused["Topic"]["Value"] = resolve(radars.fused_topic, node_namespace)
        generated.append(fused)
    for radar in radars.radars:
        for cls in (MAP, POINTS, IMAGE):
            display = copy.deepcopy(outputs[cls])
            display["Name"] = f"{radar.name}: {display['Name']}"
            display["Topic"]["Value"] = resolve(radar.output(PER_RADAR[cls]), node_namespace)
            if cls == MAP and radars.publish_fused:  # the fused grid draws it already
                display.update(Enabled=False, Value=False)
            generated.append(display)
        scan = copy.deepcopy(LASER_SCAN_DISPLAY)
        scan["Name"] = f"{radar.name}: RadarSFD scan"
        scan["Topic"]["Value"] = resolve(radar.output("scan"), node_namespace)
        generated.append(scan)
    manager["Displays"] = kept + generated
    manager.setdefault("Global Options", {})["Fixed Frame"] = radars.fused_frame
    return config


def display_topics(config: dict) -> dict[str, str]:
    """topic -> display class of every display with a topic in ``config``."""
    return {d["Topic"]["Value"]: d["Class"] for d in config["Visualization Manager"].get("Displays") or []
            if isinstance(d.get("Topic"), dict)}


def write_rviz_config(config: dict, path: str | Path, header: str = "") -> Path:
    """Write ``config`` as an ``.rviz`` file (YAML, keys in the template's order), ``header`` as comments."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    path.write_text(comment + yaml.safe_dump(config, sort_keys=False, default_flow_style=False, width=120))
    return path
