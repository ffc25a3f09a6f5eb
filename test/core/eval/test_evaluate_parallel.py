"""``evaluate_radarhd`` batched and scored in worker threads gives exactly the serial per-frame scores."""

from __future__ import annotations

import numpy as np
import pytest

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.errors import ConfigError
from radarsfd_core.eval.evaluate import BatchPredictor, _score_frame, _Scorer, evaluate_radarhd, radarhd_frames
from radarsfd_core.eval.metrics import score_polar_pair
from radarsfd_core.frame_processing import FrameProcessor
from radarsfd_core.io.datasets.radarhd import load_png
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline
from radarsfd_core.radar.cfar import cfar_from_bev

FRAMES = dict(split="test", trajs=[117], every=100)  # 5 frames RadarHD published predictions for


def _batched(processor: FrameProcessor) -> BatchPredictor:
    return BatchPredictor(lambda pairs, radars: [r.polar_uint8 for r in processor.densify_bev_batch(radars)])


def _assert_same_scores(serial, fast) -> None:
    assert serial.frames == fast.frames and len(serial.frames) >= 4
    assert serial.scores.keys() == fast.scores.keys()
    for name in serial.scores:
        assert serial.scores[name] == fast.scores[name], name  # FrameScore tuples, exact floats
    assert serial.summary == fast.summary


def test_batched_parallel_scores_equal_serial(radarhd_root):
    # an ensemble (K = 2) draws seeded noise per frame, so densify_bev_batch must keep it per frame
    ensemble = FrameProcessor(make_tiny_pipeline(0), samples=2, seed=3, point_threshold=0.1)
    methods = {
        "radar_input": lambda pair, radar: radar,
        "cfar": lambda pair, radar: cfar_from_bev(radar),
        "cfar_batched": BatchPredictor(lambda pairs, radars: [cfar_from_bev(r) for r in radars]),
        "ensemble": _batched(ensemble),
    }
    serial = evaluate_radarhd(radarhd_root, methods, **FRAMES, batch_size=1, workers=0, progress=False)
    fast = evaluate_radarhd(radarhd_root, methods, **FRAMES, batch_size=3, workers=2, progress=False)
    _assert_same_scores(serial, fast)
    assert "radarhd" in fast.scores
    assert serial.scores["cfar"] == serial.scores["cfar_batched"]
    # and the per-frame protocol function, one prediction at a time, agrees with the shared-tree scoring
    pairs, _ = radarhd_frames(radarhd_root, **FRAMES)
    for pair, score, ens in list(zip(pairs, fast.scores["radar_input"], fast.scores["ensemble"]))[:2]:
        radar = load_png(pair.radar_path, (256, 64))
        lidar = load_png(pair.lidar_path, (256, 512))
        assert score == score_polar_pair(radar, lidar)
        assert ens == score_polar_pair(ensemble.densify_bev(radar).polar_uint8, lidar)


def test_worker_scores_come_back_in_submission_order(radarhd_root):
    """All frames queued before the first is collected, the first by far the slowest to score (every
    pixel a point): the scores still come back in submission order, not in order of completion."""
    pairs, _ = radarhd_frames(radarhd_root, **FRAMES)
    preds = [{"radar_input": load_png(p.radar_path, (256, 64))} for p in pairs]
    preds[0] = {"radar_input": np.full((256, 512), 255, np.uint8)}
    loaders = [lambda pair=pair: load_png(pair.lidar_path, (256, 512)) for pair in pairs]
    with _Scorer(2) as scorer:
        for load_lidar, pred in zip(loaders, preds):
            scorer.submit(load_lidar, pred)
        got = list(scorer.finished()) + list(scorer.drain())
    assert got == [_score_frame(load_lidar, pred) for load_lidar, pred in zip(loaders, preds)]


def test_shipped_model_batched_equals_per_frame(radarhd_root):
    model = default_model_dir()
    if model is None or not (model / "onnx_manifest.json").is_file():
        pytest.skip(f"no shipped model with exported ONNX graphs (looked at {model})")
    processor = FrameProcessor(model, backend="onnxruntime", torch_threads=1)
    frames = dict(FRAMES, every=250)
    methods = {"radarsfd": _batched(processor)}
    serial = evaluate_radarhd(radarhd_root, methods, **frames, batch_size=1, workers=0, progress=False,
                              include_radarhd=False)
    fast = evaluate_radarhd(radarhd_root, methods, **frames, batch_size=4, workers=2, progress=False,
                            include_radarhd=False)
    assert serial.frames == fast.frames and len(serial.frames) >= 2
    assert serial.scores == fast.scores  # ONNX Runtime's batched graph is bit-identical per frame


def test_batch_of_a_deterministic_model_is_one_call_with_per_frame_results():
    pipe = make_tiny_pipeline(0, init_noise="zero")
    calls = []
    processor = FrameProcessor(pipe, point_threshold=0.1)
    real_call = processor.pipeline.__call__

    class Counting:
        config = processor.pipeline.config

        def __call__(self, radar, **kw):
            calls.append(np.asarray(radar).shape)
            return real_call(radar, **kw)

    processor.pipeline = Counting()
    radars = np.random.default_rng(0).integers(0, 256, (3, 256, 64)).astype(np.uint8)
    results = processor.densify_bev_batch(radars)
    assert calls == [(3, 256, 64)]
    for radar, r in zip(radars, results):
        single = processor.densify_bev(radar)
        np.testing.assert_allclose(r.bev, single.bev, atol=1e-5)  # torch batched convolutions: ~1e-6
        np.testing.assert_array_equal(r.radar_bev, radar)


def test_bad_batch_and_worker_settings(radarhd_root):
    with pytest.raises(ConfigError, match="batch_size"):
        evaluate_radarhd(radarhd_root, {}, **FRAMES, batch_size=0)
    with pytest.raises(ConfigError, match="workers"):
        evaluate_radarhd(radarhd_root, {}, **FRAMES, workers=-1)
