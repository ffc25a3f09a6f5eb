"""FrameProcessor: the per-frame core shared by densify_node, bag_replay and evaluate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from radarsfd_core.errors import AdcFormatError, BevFormatError, CheckpointError, ConfigError
from radarsfd_core.frame_processing import (
    BatchFrame,
    OCCUPIED_MIN,
    FrameProcessor,
    confidence_from_ensemble,
    occupancy_probability,
)
from radarsfd_core.radar.geometry import polar_axes
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.radar.preprocess import radar_bev
from radarsfd_core.radar.config import default_radar_config
from radarsfd_core.sim.point_targets import point_target_cube

THRESHOLD = 0.1


@pytest.fixture(scope="module")
def processor():
    return FrameProcessor(make_tiny_pipeline(0), point_threshold=THRESHOLD, samples=2)


@pytest.fixture(scope="module")
def cube():
    return point_target_cube(default_radar_config(), [(3.0, 0.4, 800.0), (6.0, -0.3, 500.0)], noise_std=4.0, seed=1)


def test_process_adc_equals_densify_bev_of_radar_bev_and_is_consistent(processor, cube):
    r = processor.process_adc(cube)
    again = processor.densify_bev(radar_bev(cube, default_radar_config()))
    np.testing.assert_array_equal(r.bev, again.bev)
    np.testing.assert_array_equal(r.points, again.points)
    assert r.radar_bev.shape == (256, 64) and r.radar_bev.dtype == np.uint8
    assert r.bev.shape == r.spread.shape == r.polar_uint8.shape == (256, 512) and r.bev.dtype == np.float32
    # polar_uint8 is the thresholded BEV, the points are its pixels in polar row-major order
    assert set(np.unique(r.polar_uint8)) <= {0, 255}
    np.testing.assert_array_equal(r.polar_uint8 == 255, r.bev > THRESHOLD)
    ri, ai = np.nonzero(r.bev > THRESHOLD)
    ranges, az = polar_axes(256, 512)
    expected = np.stack([ranges[ri] * np.cos(az[ai]), ranges[ri] * np.sin(az[ai]), np.zeros(len(ri))], 1)
    assert r.points.dtype == np.float32 and r.points.shape == (len(ri), 3) and len(ri) > 0
    np.testing.assert_allclose(r.points, expected, atol=1e-5)
    np.testing.assert_allclose(r.intensity, confidence_from_ensemble(r.bev[ri, ai], r.spread[ri, ai]))
    assert r.spread.max() > 0  # K = 2
    assert r.occupancy.data.dtype == np.int8 and r.occupancy.data.min() == -1
    assert r.timings.total_ms >= r.timings.inference_ms > 0 and r.timings.preprocess_ms > 0
    assert r.settings == processor.settings


def test_same_seed_same_output_other_seed_differs(processor, cube):
    a, b = processor.process_adc(cube), processor.process_adc(cube)
    np.testing.assert_array_equal(a.bev, b.bev)
    other = FrameProcessor(processor.pipeline, point_threshold=THRESHOLD, samples=2, seed=5).process_adc(cube)
    assert not np.array_equal(a.bev, other.bev)


def test_confidence_and_occupancy_maps():
    np.testing.assert_allclose(confidence_from_ensemble(np.array([0.8, 0.8, 0.5]), np.array([0.0, 0.25, 0.5])),
                               [0.8, 0.4, 0.0])
    p = occupancy_probability(np.array([0.0, 0.2, 0.2001, 0.6, 1.0]), 0.2)
    np.testing.assert_allclose(p, [0.0, 0.5, OCCUPIED_MIN, 0.75, 1.0], atol=1e-4)


def test_update_validates_then_applies_together(processor):
    before = processor.settings
    with pytest.raises(ConfigError, match="point_threshold"):
        processor.update(steps=3, point_threshold=1.0)
    assert processor.settings == before, "a rejected batch must change nothing"
    with pytest.raises(ConfigError, match="unknown"):
        processor.validate(colour="red")
    for bad, match in [({"steps": 0}, "steps"), ({"samples": 33}, "samples"), ({"seed": -1}, "seed"),
                       ({"steps": 1.5}, "steps"), ({"field_of_view_deg": 0.0}, "field_of_view_deg"),
                       ({"occupancy_extent_m": 11.0}, "occupancy_extent_m"), ({"torch_threads": True}, "torch_threads")]:
        with pytest.raises(ConfigError, match=match):
            processor.validate(**bad)
    s = processor.update(steps=2, field_of_view_deg=90.0)
    try:
        assert (s.steps, s.field_of_view_deg) == (2, 90.0)
    finally:
        processor.update(steps=before.steps, field_of_view_deg=before.field_of_view_deg)


def test_bad_frames_raise_value_errors(processor):
    config = default_radar_config()
    with pytest.raises(AdcFormatError, match="shape"):
        processor.process_adc(np.zeros((10, 4, 512), np.complex64))
    nan = np.zeros((config.num_chirps, config.num_rx, config.samples_per_chirp), np.complex64)
    nan[0, 0, 0] = np.nan  # a chirp of the azimuth array the preprocessing reads
    with pytest.raises(AdcFormatError, match="NaN"):
        processor.process_adc(nan)
    for bad, match in [(np.zeros((256, 63), np.uint8), "shape"), (np.full((256, 64), np.nan), "NaN"),
                       (np.full((256, 64), 1.5), r"\[0, 1\]"), (np.zeros((256, 64), np.int32), "dtype")]:
        with pytest.raises(BevFormatError, match=match):
            processor.densify_bev(bad)


def test_model_directory_errors(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        FrameProcessor(tmp_path / "none")
    with pytest.raises(CheckpointError, match="pipeline_config.json"):
        FrameProcessor(tmp_path)
    with pytest.raises(ConfigError, match="samples"):
        FrameProcessor(tmp_path, samples=0)  # explicit settings are checked before loading


def test_corrupt_model_is_a_checkpoint_error(tmp_path):
    make_tiny_pipeline(0).save_pretrained(tmp_path / "m")
    weights = tmp_path / "m" / "unet" / "diffusion_pytorch_model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="unet"):
        FrameProcessor(tmp_path / "m")
    (tmp_path / "m" / "pipeline_config.json").write_text('{"num_inference_steps": "many"}')
    with pytest.raises(CheckpointError, match="pipeline_config.json"):
        FrameProcessor(tmp_path / "m")


def test_loads_saved_model_and_defaults_from_it(tmp_path, cube):
    make_tiny_pipeline(0, num_inference_steps=2, ensemble_size=3, point_threshold=0.09).save_pretrained(tmp_path / "m")
    fp = FrameProcessor(tmp_path / "m")
    assert (fp.settings.steps, fp.settings.samples, fp.settings.point_threshold) == (2, 3, 0.09)
    assert fp.model_name == "m" and fp.model_dir == tmp_path / "m"
    assert fp.process_adc(cube).points.shape[1] == 3


def test_the_threshold_ramp_follows_the_model_until_a_threshold_is_given(tmp_path):
    """The model's ramp comes with the model's threshold; an explicit threshold alone is constant; an
    explicit far end sticks until None; a setting with its own threshold is constant."""
    from dataclasses import replace

    pipe = make_tiny_pipeline(0)
    pipe.config = replace(pipe.config, point_threshold=0.05, point_threshold_far=0.6, point_thresholds={"1x4": 0.3})
    proc = FrameProcessor(pipe)
    assert (proc.settings.point_threshold, proc.settings.point_threshold_far) == (0.05, 0.6)
    s = proc.update(samples=4)
    assert (s.point_threshold, s.point_threshold_far) == (0.3, None)
    s = proc.update(samples=1)
    assert (s.point_threshold, s.point_threshold_far) == (0.05, 0.6)
    s = proc.update(point_threshold=0.2)
    assert (s.point_threshold, s.point_threshold_far) == (0.2, None)
    s = proc.update(point_threshold_far=0.8)
    assert (s.point_threshold, s.point_threshold_far) == (0.2, 0.8)
    s = proc.update(point_threshold=None)  # the model's near end, the given far end
    assert (s.point_threshold, s.point_threshold_far) == (0.05, 0.8)
    s = proc.update(point_threshold_far=None)
    assert (s.point_threshold, s.point_threshold_far) == (0.05, 0.6)
    assert FrameProcessor(pipe, point_threshold=0.1).settings.point_threshold_far is None
    assert FrameProcessor(pipe, point_threshold_far=0.9).settings.point_threshold == 0.05
    with pytest.raises(ConfigError, match="point_threshold_far"):
        proc.update(point_threshold_far=1.0)
    with pytest.raises(ConfigError, match="point_threshold_far"):
        FrameProcessor(pipe, point_threshold_far=-0.5)


def test_a_ramp_publishes_exactly_the_pixels_above_their_rows_threshold(cube):
    from radarsfd_core.radar.geometry import point_threshold_rows

    proc = FrameProcessor(make_tiny_pipeline(0), point_threshold=0.1, point_threshold_far=0.9)
    r = proc.process_adc(cube)
    expected = r.bev > point_threshold_rows(0.1, 0.9)
    np.testing.assert_array_equal(r.polar_uint8 > 0, expected)
    assert len(r.points) == int(expected.sum()) and r.settings.point_threshold_far == 0.9
    constant = FrameProcessor(make_tiny_pipeline(0), point_threshold=0.1).process_adc(cube)
    assert len(constant.points) > len(r.points)


def test_process_batch_of_several_radars_equals_each_frame_alone_and_isolates_a_bad_one():
    """Two radars with different configs in one model call: each frame gets exactly what it gets alone."""
    shipped = FrameProcessor(None, backend="onnxruntime", torch_threads=1)  # zero-init single step: batchable
    assert shipped.can_batch()
    awr = default_radar_config()
    short = dataclasses.replace(awr, num_loops=awr.num_loops // 2)  # another radar: half the chirps
    cubes = [point_target_cube(awr, [(3.0, 0.4, 800.0)], noise_std=4.0, seed=1),
             point_target_cube(short, [(5.0, -0.3, 600.0)], noise_std=4.0, seed=2)]
    frames = [BatchFrame("adc", cubes[0]), BatchFrame("adc", cubes[1], short), BatchFrame("bev", radar_bev(cubes[0], awr))]
    batched = shipped.process_batch(frames)
    alone = [shipped.process_adc(cubes[0]), FrameProcessor(shipped.pipeline, short, torch_threads=1).process_adc(cubes[1]),
             shipped.densify_bev(radar_bev(cubes[0], awr))]
    for b, a in zip(batched, alone):  # bit for bit with ONNX Runtime
        np.testing.assert_array_equal(b.bev, a.bev)
        np.testing.assert_array_equal(b.points, a.points)
        np.testing.assert_array_equal(b.occupancy.data, a.occupancy.data)
    assert not np.array_equal(batched[0].bev, batched[1].bev)
    assert batched[1].timings.preprocess_ms > 0 and batched[2].timings.preprocess_ms == 0
    # a cube that does not match its radar: its slot holds the error, the others still come out
    bad = [BatchFrame("adc", cubes[0]), BatchFrame("adc", cubes[0], short)]
    with pytest.raises(AdcFormatError):
        shipped.process_batch(bad)
    out = shipped.process_batch(bad, return_errors=True)
    assert isinstance(out[1], AdcFormatError) and "shape" in str(out[1])
    np.testing.assert_array_equal(out[0].bev, alone[0].bev)
    with pytest.raises(BevFormatError, match="kind"):
        shipped.process_batch([BatchFrame("cube", cubes[0])])
