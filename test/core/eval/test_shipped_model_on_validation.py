"""The shipped model on real RadarHD validation frames: it must beat its own input (skips without it).

Validation frames are whole held-out *training* trajectories (never the test split), every 100th.
"""

import pytest

from radarsfd_core.io.datasets.radarhd import list_pairs, load_png, train_val_trajectories
from radarsfd_core.defaults import default_model_dir
from radarsfd_core.eval.metrics import score_polar_pair, summarize

pytestmark = pytest.mark.skipif(default_model_dir() is None, reason="no shipped model installed")


def test_shipped_model_beats_the_radar_input_on_validation_frames(radarhd_root):
    from radarsfd_core.model.predict import polar_predictor

    _, val = train_val_trajectories(radarhd_root)
    pairs = list_pairs(radarhd_root, "train", trajs=val, every=100)
    assert len(pairs) >= 30
    predict = polar_predictor(default_model_dir())
    ours, radar = [], []
    for p in pairs:
        r, lidar = load_png(p.radar_path), load_png(p.lidar_path)
        ours.append(score_polar_pair(predict(r), lidar))
        radar.append(score_polar_pair(r, lidar))
    ours_s, radar_s = summarize(ours), summarize(radar)
    # measured at shipping: ours about 0.3 / 0.15 m, radar input about 0.53 / 0.54 m (CD / MHD means)
    assert ours_s["cd_mean"] < 0.85 * radar_s["cd_mean"], (ours_s, radar_s)
    assert ours_s["mhd_mean"] < 0.85 * radar_s["mhd_mean"], (ours_s, radar_s)
    # deterministic: the same frame gives the same image twice
    assert (predict(load_png(pairs[0].radar_path)) == predict(load_png(pairs[0].radar_path))).all()
