"""Confidence maps: fitted order-preserving on validation, stored per setting, applied to the published intensity."""

from __future__ import annotations

import numpy as np
import pytest

from radarsfd_core.cli import main
from radarsfd_core.errors import ConfigError
from radarsfd_core.eval.reliability import ReliabilityCounts, fit_confidence_map
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.radarhd import list_pairs, load_png
from radarsfd_core.model.pipelines.radarsfd_pipeline import PipelineConfig, load_pipeline_config
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.postprocess import confidence_from_ensemble


def test_fit_is_the_bin_frequencies_pooled_where_they_would_decrease():
    counts = ReliabilityCounts(bins=4)
    # bins: [0.1 x4, 1 right], [0.3 x2, 2 right], [0.6 x2, 0 right], [0.9 x2, 2 right]
    counts.add(np.array([0.1] * 4 + [0.3] * 2 + [0.6] * 2 + [0.9] * 2), np.array([1, 0, 0, 0, 1, 1, 0, 0, 1, 1], bool))
    x, y = fit_confidence_map(counts)
    # bins 2 and 3 violate the order (1.0 then 0.0): pooled to 0.5 at confidence 0.45
    assert x == pytest.approx([0.1, 0.45, 0.9]) and y == pytest.approx([0.25, 0.5, 1.0])
    assert np.all(np.diff(y) >= 0)


@pytest.mark.parametrize("cmap, message", [
    ({"x": [0.0, 1.0]}, "expected"),
    ({"x": [0.5, 0.2], "y": [0.1, 0.2]}, "increase strictly"),
    ({"x": [0.1, 0.2], "y": [0.3, 0.2]}, "not decrease"),
    ({"x": [0.1, 1.5], "y": [0.1, 0.2]}, r"\[0, 1\]"),
    ({"x": [0.1], "y": [0.1]}, ">= 2"),
])
def test_bad_maps_are_refused(cmap, message):
    with pytest.raises(ConfigError, match=message):
        PipelineConfig.from_dict({"confidence_maps": {"1x1": cmap}})


def test_calibrate_writes_a_map_the_processor_applies(tmp_path, radarhd_root, capsys):
    model = tmp_path / "tiny"
    make_tiny_pipeline(0, point_threshold=0.0, info={"name": "tiny"}).save_pretrained(model)
    assert main(["calibrate-confidence", "--model", str(model), "--radarhd", str(radarhd_root), "--every", "400",
                 "--write", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "held-out halves" in printed and "wrote confidence_maps['1x1']" in printed
    cfg = load_pipeline_config(model)
    cmap = cfg.confidence_map_for(1, 1)
    x, y = cmap.x, cmap.y
    assert cmap.range_edges_m is None and "range_maps" not in cfg.confidence_maps["1x1"]  # the value map alone
    assert np.all(np.diff(x) > 0) and np.all(np.diff(y) >= 0) and cfg.confidence_map_for(1, 4) is None
    record = cfg.info["confidence_calibration"]["1x1"]
    assert set(record["val_trajs"]) <= {119, 126, 128, 133} and record["points"] > 0  # validation only
    radar = load_png(list_pairs(radarhd_root, "train", trajs=[119], every=400)[0].radar_path)
    proc = FrameProcessor(model, backend="torch")
    result = proc.densify_bev(radar)
    raw = confidence_from_ensemble(result.bev.reshape(-1)[result.bev.reshape(-1) > 0.0],
                                   result.spread.reshape(-1)[result.bev.reshape(-1) > 0.0])
    assert len(result.intensity) == len(raw) > 0
    np.testing.assert_allclose(result.intensity, np.interp(raw, x, y), atol=1e-6)   # published = mapped
    # K = 2 has no map of its own: the raw confidence
    k2 = proc.update(samples=2) and proc.densify_bev(radar)
    mask = k2.bev.reshape(-1) > 0.0
    np.testing.assert_allclose(k2.intensity, confidence_from_ensemble(k2.bev.reshape(-1)[mask], k2.spread.reshape(-1)[mask]))


@pytest.mark.parametrize("extra, message", [
    ({"range_edges_m": [0.0, 5.0, 10.8]}, "come together"),
    ({"range_edges_m": [0.0, 5.0, 10.8], "range_maps": [{"x": [0.1, 0.9], "y": [0.2, 0.3]}]}, "expected 2 maps"),
    ({"range_edges_m": [0.5, 10.8], "range_maps": [{"x": [0.1, 0.9], "y": [0.2, 0.3]}]}, "increasing edges from 0"),
    ({"range_edges_m": [0.0, 5.0], "range_maps": [{"x": [0.1, 0.9], "y": [0.2, 0.3]}]}, "increasing edges from 0"),
    ({"range_edges_m": [0.0, 10.8], "range_maps": [{"x": [0.1, 0.9], "y": [0.4, 0.3]}]}, r"range_maps\[0\].*not decrease"),
])
def test_bad_range_bands_are_refused_naming_them(extra, message):
    with pytest.raises(ConfigError, match=message):
        PipelineConfig.from_dict({"confidence_maps": {"1x1": {"x": [0.1, 0.9], "y": [0.2, 0.3], **extra}}})


def test_a_range_banded_map_maps_each_point_by_its_band():
    from radarsfd_core.postprocess import ConfidenceMap

    cfg = PipelineConfig.from_dict({"confidence_maps": {"1x1": {
        "x": [0.0, 1.0], "y": [0.5, 0.5], "range_edges_m": [0.0, 2.0, 10.8],
        "range_maps": [{"x": [0.0, 1.0], "y": [0.8, 0.9]}, {"x": [0.0, 1.0], "y": [0.1, 0.2]}]}}})
    cmap = cfg.confidence_map_for(1, 1)
    assert isinstance(cmap, ConfidenceMap) and list(cmap.range_edges_m) == [0.0, 2.0, 10.8]
    rows = np.array([0, 47, 48, 255])  # rows 0 and 47 lie below 2 m (47 * 10.8 / 255 = 1.99 m), 48 and 255 above
    np.testing.assert_allclose(cmap.apply(np.array([0.0, 1.0, 0.0, 0.5]), rows), [0.8, 0.9, 0.1, 0.15], atol=1e-6)
    flat = ConfidenceMap(np.array([0.0, 1.0]), np.array([0.2, 0.6]))
    np.testing.assert_allclose(flat.apply(np.array([0.5, 0.25]), np.array([0, 255])), [0.4, 0.3], atol=1e-6)


def test_calibrate_with_range_bands_writes_maps_the_processor_applies_per_band(tmp_path, radarhd_root, capsys):
    """--range-bands fits one map per band, records the held-out Brier scores of every map, and the
    processor publishes each point through its band's map."""
    model = tmp_path / "tiny"
    make_tiny_pipeline(0, point_threshold=0.0, info={"name": "tiny"}).save_pretrained(model)
    assert main(["calibrate-confidence", "--model", str(model), "--radarhd", str(radarhd_root), "--every", "400",
                 "--range-bands", "2", "--write", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "2 range bands of 5.40 m" in printed and "held-out Brier score" in printed
    cfg = load_pipeline_config(model)
    entry = cfg.confidence_maps["1x1"]
    assert entry["range_edges_m"] == [0.0, 5.4, 10.8] and len(entry["range_maps"]) == 2
    record = cfg.info["confidence_calibration"]["1x1"]
    assert record["range_bands"] == 2 and set(record["brier_heldout"]) == {"raw", "value_map", "range_map"}
    assert all(0.0 <= v <= 1.0 for v in record["brier_heldout"].values())
    radar = load_png(list_pairs(radarhd_root, "train", trajs=[119], every=400)[0].radar_path)
    result = FrameProcessor(model, backend="torch").densify_bev(radar)
    flat = np.flatnonzero(result.bev.reshape(-1) > 0.0)
    raw = confidence_from_ensemble(result.bev.reshape(-1)[flat], result.spread.reshape(-1)[flat])
    near = (flat // 512) * 10.8 / 255 < 5.4
    assert near.any() and (~near).any()
    near_map, far_map = entry["range_maps"]
    expected = np.where(near, np.interp(raw, near_map["x"], near_map["y"]), np.interp(raw, far_map["x"], far_map["y"]))
    np.testing.assert_allclose(result.intensity, expected, atol=1e-6)
    assert main(["calibrate-confidence", "--model", str(model), "--range-bands", "-1"]) == 2
    assert "range_bands" in capsys.readouterr().err


def test_each_band_is_fitted_on_its_own_points():
    """Near points all right and far ones all wrong, at the same raw values: the near band's map reads
    1 and the far one's 0, where one map of the value would read 0.5 for both; a band with too few
    points takes the fallback."""
    from radarsfd_core.eval.confidence_calibration import MIN_BAND_POINTS, fit_range_maps

    rng = np.random.default_rng(0)
    n = 4 * MIN_BAND_POINTS
    conf = rng.random(2 * n)
    rows = np.concatenate([np.full(n, 10), np.full(n, 200)])  # 0.42 m and 8.5 m
    hit = np.concatenate([np.ones(n, bool), np.zeros(n, bool)])
    edges = np.array([0.0, 5.4, 10.8])
    fallback = ([0.0, 1.0], [0.5, 0.5])
    (near_x, near_y), (far_x, far_y) = fit_range_maps(conf, hit, rows, edges, 10, fallback)
    assert np.allclose(near_y, 1.0) and np.allclose(far_y, 0.0)
    few = np.concatenate([np.ones(n, bool), np.zeros(MIN_BAND_POINTS - 1, bool)])
    maps = fit_range_maps(conf[: few.size], few, rows[: few.size], edges, 10, fallback)
    assert np.allclose(maps[0][1], 1.0) and maps[1] == fallback


def test_a_settings_own_ramp_chooses_the_points_it_calibrates(tmp_path, radarhd_root, capsys):
    """A setting with its own ramp (point_thresholds_far) is calibrated on exactly the points that ramp
    publishes, and the record and the printed header name the ramp."""
    model = tmp_path / "tiny"
    make_tiny_pipeline(0, point_threshold=0.0, point_thresholds={"1x2": 0.05}, point_thresholds_far={"1x2": 0.6},
                       info={"name": "tiny"}).save_pretrained(model)
    assert main(["calibrate-confidence", "--model", str(model), "--radarhd", str(radarhd_root), "--every", "400",
                 "--samples", "2", "--write", "--no-progress"]) == 0
    assert "setting 1x2, threshold 0.05 at 0 m -> 0.6 at 10.8 m" in capsys.readouterr().out
    record = load_pipeline_config(model).info["confidence_calibration"]["1x2"]
    assert (record["threshold"], record["threshold_far"]) == (0.05, 0.6)
    proc = FrameProcessor(model, backend="torch", samples=2)
    constant = FrameProcessor(model, backend="torch", samples=2, point_threshold=0.05)
    pairs = list_pairs(radarhd_root, "train", trajs=record["val_trajs"], every=400)
    published = [len(proc.densify_bev(load_png(p.radar_path)).intensity) for p in pairs]
    assert record["points"] == sum(published)
    assert sum(published) != sum(len(constant.densify_bev(load_png(p.radar_path)).intensity) for p in pairs)
