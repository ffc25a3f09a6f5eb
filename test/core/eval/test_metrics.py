"""The RadarHD protocol: hand-computable cases and the shared reference figures."""

import numpy as np
import pytest

from radarsfd_core.io.datasets.radarhd import list_pairs, load_png, radarhd_prediction_path
from radarsfd_core.eval.metrics import FrameScore, chamfer_mhd, lidar_distance_map, polar_to_eval_points, score_polar_pair, summarize


def test_chamfer_and_mhd_by_hand():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0], [4.0, 0.0]])
    cd, mhd = chamfer_mhd(a, b)
    # a->b all 0; b->a = [0, 0, 3] -> mean 1, median 0
    assert cd == pytest.approx(0.5)
    assert mhd == pytest.approx(0.0)
    cd, mhd = chamfer_mhd(np.array([[0.0, 1.0]]), np.array([[0.0, 3.0], [0.0, 4.0]]))
    assert cd == pytest.approx(0.5 * 2 + 0.5 * 2.5)
    assert mhd == pytest.approx(2.5)


def test_empty_cloud_is_the_origin():
    gt = np.array([[3.0, 4.0]])
    assert chamfer_mhd(np.zeros((0, 2)), gt) == pytest.approx((5.0, 5.0))


def test_identical_images_score_zero():
    img = np.zeros((256, 512), np.uint8)
    img[100:102, 200:300] = 255
    s = score_polar_pair(img, img)
    assert s.cd == 0 and s.mhd == 0 and s.n_pred == s.n_gt > 0


def test_the_distance_map_is_the_protocols_distance_from_a_pixel_to_the_lidar():
    """Each polar pixel's value is what chamfer_mhd measures from a point predicted there alone."""
    rng = np.random.default_rng(0)
    lidar = np.zeros((256, 512), np.uint8)
    lidar[120:122, 150:260] = 255
    lidar[40, 400:420] = 255
    dist = lidar_distance_map(lidar)
    assert dist.shape == (256, 512) and dist.dtype == np.float32
    gt = polar_to_eval_points(lidar)
    for r, a in zip(rng.integers(0, 256, 60), rng.integers(0, 512, 60)):
        one = np.zeros_like(lidar)
        one[r, a] = 255
        point = polar_to_eval_points(one)
        assert len(point) == 1
        assert dist[r, a] == pytest.approx(np.min(np.linalg.norm(gt - point[0], axis=1)), abs=1e-5)
    assert float(dist[121, 200]) == 0.0
    # no lidar return: distances to the empty cloud's stand-in point (0, 0), as chamfer_mhd counts them
    empty = lidar_distance_map(np.zeros_like(lidar))
    far = np.zeros_like(lidar)
    far[255, 256] = 255
    assert float(empty[255, 256]) == pytest.approx(float(np.linalg.norm(polar_to_eval_points(far)[0])), abs=1e-5)


def test_summary_and_empty_summary():
    s = summarize([FrameScore(1, 2, 0, 0), FrameScore(3, 4, 0, 0), FrameScore(5, 0, 0, 0)])
    assert s == {"cd_mean": 3.0, "cd_median": 3.0, "mhd_mean": 2.0, "mhd_median": 2.0}
    with pytest.raises(ValueError, match="no frames"):
        summarize([])


def test_radarhd_reference_figures(radarhd_root):
    """RadarHD's published predictions, every 5th test frame: the shared README's figures."""
    pairs = [
        p
        for p in list_pairs(radarhd_root, "test", every=5)
        if radarhd_prediction_path(radarhd_root, p.traj, p.index).is_file()
    ]
    assert len(pairs) == 1910
    scores = [
        score_polar_pair(load_png(radarhd_prediction_path(radarhd_root, p.traj, p.index)), load_png(p.lidar_path))
        for p in pairs
    ]
    s = summarize(scores)
    assert s["cd_mean"] == pytest.approx(0.463, abs=0.002)
    assert s["cd_median"] == pytest.approx(0.387, abs=0.002)
    assert s["mhd_mean"] == pytest.approx(0.371, abs=0.002)
    assert s["mhd_median"] == pytest.approx(0.254, abs=0.002)
