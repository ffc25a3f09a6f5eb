"""Reliability curves: known point sets and cell sets give the frequencies and ECE worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError
from radarsfd_core.eval.reliability import ReliabilityCounts, cell_reliability_counts, point_reliability_counts
from radarsfd_core.radar.geometry import LIDAR_AZ_BINS, N_RANGE

SHAPE = (N_RANGE, LIDAR_AZ_BINS)


def test_counts_ece_by_hand():
    counts = ReliabilityCounts(bins=10)
    # bin 9: 4 values at 0.95, 3 right -> |0.75 - 0.95| = 0.2; bin 2: 2 values at 0.25, 1 right -> 0.25
    counts.add(np.array([0.95, 0.95, 0.95, 0.95, 0.25, 0.25]), np.array([1, 1, 1, 0, 1, 0], bool))
    curve = {round(r["lo"], 1): r for r in counts.curve()}
    assert set(curve) == {0.2, 0.9}
    assert curve[0.9]["frequency"] == pytest.approx(0.75) and curve[0.9]["count"] == 4
    assert curve[0.2]["confidence"] == pytest.approx(0.25)
    assert counts.ece() == pytest.approx((4 * 0.2 + 2 * 0.25) / 6)
    # 1.0 falls in the last bin, not past it; merging adds
    counts.add(np.array([1.0]), np.array([True]))
    assert counts.count[9] == 5 and counts.merge(counts).count[9] == 10
    with pytest.raises(ValueError, match="confidence"):
        counts.add(np.array([1.5]), np.array([True]))


def test_points_within_radius_are_correct_and_confidence_is_the_published_one():
    lidar = np.zeros(SHAPE, np.uint8)
    lidar[100, 256] = 255                     # a lidar return at ~4.2 m straight ahead
    bev = np.zeros(SHAPE, np.float32)
    spread = np.zeros(SHAPE, np.float32)
    bev[100, 256] = 0.95                      # on it: correct
    bev[101, 256] = 0.95                      # one range bin (4.2 cm) further: correct
    bev[110, 256] = 0.95                      # 42 cm further: wrong
    bev[100, 300], spread[100, 300] = 0.8, 0.2  # far off in azimuth, confidence 0.8 * (1 - 0.4) = 0.48
    counts = ReliabilityCounts(bins=10)
    assert point_reliability_counts(bev, spread, 0.5, lidar, counts) == 4
    rows = {round(r["lo"], 1): r for r in counts.curve()}
    assert rows[0.9]["count"] == 3 and rows[0.9]["frequency"] == pytest.approx(2 / 3)
    assert rows[0.4]["count"] == 1 and rows[0.4]["confidence"] == pytest.approx(0.48) and rows[0.4]["frequency"] == 0
    # a radius too small for the neighbour bin makes it wrong
    tight = ReliabilityCounts(bins=10)
    point_reliability_counts(bev, spread, 0.5, lidar, tight, radius_m=0.01)
    assert tight.correct.sum() == 1
    with pytest.raises(BevFormatError, match="bev"):
        point_reliability_counts(bev[:10], spread, 0.5, lidar, counts)


def test_cells_occupied_by_lidar_and_probability_as_published():
    lidar = np.zeros(SHAPE, np.uint8)
    lidar[100, 256] = 255
    bev = np.zeros(SHAPE, np.float32)
    bev[100, 256] = 1.0                       # the occupied cell predicted with probability 1
    bev[150, 256] = 1.0                       # an empty cell predicted occupied
    counts = ReliabilityCounts(bins=10)
    n_cells = cell_reliability_counts(bev, 0.5, lidar, counts)
    assert n_cells > 10_000                   # every visible cell counts
    top = {round(r["lo"], 1): r for r in counts.curve()}[0.9]
    assert top["count"] >= 2 and top["frequency"] == pytest.approx(1 / top["count"])
    zero = counts.curve()[0]
    assert zero["lo"] == 0.0 and zero["frequency"] == 0.0   # free cells without lidar: calibrated
