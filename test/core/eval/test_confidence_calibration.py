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
    x, y = cfg.confidence_map_for(1, 1)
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
