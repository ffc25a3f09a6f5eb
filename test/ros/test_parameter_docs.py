"""Every node parameter is in config/densify.yaml with its built-in default, and in the README's table."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from radarsfd_ros.densify_node import PARAMETERS, RADAR_PARAMETERS

REPO = Path(__file__).resolve().parents[2]


def test_densify_yaml_lists_every_parameter_with_its_default():
    values = yaml.safe_load((REPO / "config" / "densify.yaml").read_text())["/**"]["ros__parameters"]
    assert set(values) == set(PARAMETERS), sorted(set(values) ^ set(PARAMETERS))
    for name, spec in PARAMETERS.items():
        assert values[name] == pytest.approx(spec.default) if isinstance(spec.default, float) \
            else values[name] == spec.default, (name, values[name], spec.default)
    text = (REPO / "config" / "densify.yaml").read_text()
    assert "# radars:" in text and all(f"#   {key}:" in text for key in (*RADAR_PARAMETERS, "pose"))


def test_readme_table_names_every_parameter():
    readme = (REPO / "README.md").read_text()
    table = readme[readme.index("### Parameters"):readme.index("## Results")]
    missing = [name for name in PARAMETERS if f"`{name}`" not in table]
    assert not missing, missing
    assert "`radars`" in table and all(key in table for key in (*RADAR_PARAMETERS, "pose"))
