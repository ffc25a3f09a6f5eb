"""PipelineConfig.point_thresholds: per-setting thresholds, checked on load."""

from __future__ import annotations

import pytest

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.pipelines.radarsfd_pipeline import PipelineConfig


def test_threshold_for_uses_the_settings_entry_else_the_default():
    cfg = PipelineConfig(point_threshold=0.01, point_thresholds={"1x4": 0.2, "2x4": 0.3}).validate()
    assert cfg.threshold_for(1, 4) == 0.2 and cfg.threshold_for(2, 4) == 0.3 and cfg.threshold_for(1, 1) == 0.01
    assert PipelineConfig.from_dict({"point_threshold": 0.05}).point_thresholds == {}  # older files load


@pytest.mark.parametrize("table, message", [
    ({"4": 0.2}, "is not 'STEPSxK'"),
    ({"0x4": 0.2}, "is not 'STEPSxK'"),
    ({"1x4": 1.0}, r"point_thresholds\['1x4'\]"),
    ({"1x4": "0.2"}, r"point_thresholds\['1x4'\]"),
    ([0.2], "expected a mapping"),
])
def test_bad_tables_are_refused_naming_the_entry(table, message):
    with pytest.raises(ConfigError, match=message):
        PipelineConfig.from_dict({"point_thresholds": table})


def test_the_far_end_of_the_ramp_belongs_to_point_threshold():
    cfg = PipelineConfig(point_threshold=0.02, point_threshold_far=0.7, point_thresholds={"1x4": 0.3}).validate()
    assert cfg.threshold_far_for(1, 1) == 0.7 and cfg.threshold_far_for(2, 1) == 0.7  # settings on point_threshold
    assert cfg.threshold_far_for(1, 4) is None  # a setting with its own threshold and no far end is constant
    assert PipelineConfig(point_threshold=0.4).validate().threshold_far_for(1, 1) is None
    assert PipelineConfig.from_dict({"point_threshold": 0.05}).point_threshold_far is None  # older files load


@pytest.mark.parametrize("far", [1.0, -0.1, "0.7", True])
def test_a_bad_far_threshold_is_refused_naming_it(far):
    with pytest.raises(ConfigError, match="point_threshold_far"):
        PipelineConfig.from_dict({"point_threshold": 0.05, "point_threshold_far": far})


def test_a_setting_with_its_own_threshold_has_its_own_far_end():
    cfg = PipelineConfig(point_threshold=0.02, point_threshold_far=0.7, point_thresholds={"1x4": 0.1, "2x4": 0.3},
                         point_thresholds_far={"1x4": 0.8}).validate()
    assert (cfg.threshold_for(1, 4), cfg.threshold_far_for(1, 4)) == (0.1, 0.8)  # its own ramp
    assert (cfg.threshold_for(2, 4), cfg.threshold_far_for(2, 4)) == (0.3, None)  # its own constant
    assert cfg.threshold_far_for(1, 1) == 0.7  # the default's ramp is untouched
    assert PipelineConfig.from_dict({"point_thresholds": {"1x4": 0.3}}).point_thresholds_far == {}  # older files load


@pytest.mark.parametrize("table, message", [
    ({"1x4": 0.8}, r"point_thresholds_far\['1x4'\]: the setting has no point_thresholds entry"),
    ({"2x4": 1.0}, r"point_thresholds_far\['2x4'\]: expected a number"),
    ({"2x4": "0.8"}, r"point_thresholds_far\['2x4'\]: expected a number"),
    ({"2": 0.8}, "is not 'STEPSxK'"),
    ([0.8], "point_thresholds_far: expected a mapping"),
])
def test_bad_far_tables_are_refused_naming_the_entry(table, message):
    with pytest.raises(ConfigError, match=message):
        PipelineConfig.from_dict({"point_thresholds": {"2x4": 0.3}, "point_thresholds_far": table})
