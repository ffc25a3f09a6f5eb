"""The shipped-model gate: on the shipped real RadarHD sample the model holds its model-card figures and beats
RadarHD's 41-frame predictions and the radar input on the same frames.

The figures are the default model's ``demo_sample_metrics.json`` (written by ``radarsfd demo``; the
model card and README cite them). The gate scores the 20 sample frames RadarHD has a prediction for
(``every=5``) through :func:`radarsfd_core.eval.demo.score_real_sample`, the demo's own code.
"""

from __future__ import annotations

import json

import pytest

from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.demo import score_real_sample

pytestmark = pytest.mark.skipif(default_model_dir() is None, reason="no shipped default model installed (models/)")

#: how far the model's scores may drift from the recorded ones, metres. Measured spread between
#: the precisions on these 20 frames (fp32 vs bf16 autocast): CD mean 0.002, MHD mean 0.004, MHD
#: median 0.009; backends agree on >= 99.9 % of pixels. A retrained or broken model moves further.
MEAN_TOLERANCE_M = 0.01
MEDIAN_TOLERANCE_M = 0.02
KEYS = ("cd_mean", "cd_median", "mhd_mean", "mhd_median")


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads((default_model_dir() / "demo_sample_metrics.json").read_text())


@pytest.fixture(scope="module")
def measured():
    from radarsfd_core.frame_processing import FrameProcessor

    return score_real_sample(FrameProcessor(torch_threads=1), every=5, warmup=0).radarhd_frames


def test_the_reference_methods_score_exactly_as_recorded(recorded, measured):
    """No model involved: the sample, the loaders and the protocol give the recorded figures to the last digit."""
    assert measured.frames == [(117, i) for i in range(40, 140, 5)]
    assert recorded["frames"] == len(measured.frames)
    for name in ("radarhd", "radar_input", "cfar"):
        for key in KEYS:
            assert measured.summary[name][key] == pytest.approx(recorded["methods"][name][key], abs=1e-9), (name, key)


def test_the_shipped_model_holds_its_recorded_figures(recorded, measured):
    ours, card = measured.summary["radarsfd"], recorded["methods"]["radarsfd"]
    for key in KEYS:
        tolerance = MEAN_TOLERANCE_M if key.endswith("mean") else MEDIAN_TOLERANCE_M
        assert abs(ours[key] - card[key]) <= tolerance, f"{key}: measured {ours[key]:.4f}, recorded {card[key]:.4f} m"


def test_the_shipped_model_beats_radarhd_and_the_radar_input_on_the_same_frames(measured):
    s = measured.summary
    for key in KEYS:
        assert s["radarsfd"][key] < s["radarhd"][key], (key, s["radarsfd"][key], s["radarhd"][key])
        assert s["radarsfd"][key] < s["radar_input"][key], (key, s["radarsfd"][key], s["radar_input"][key])
