"""``benchmarks/range_thinning.py``: each range run of a point mask thinned to its centre."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "range_thinning.py"


def _thin():
    spec = importlib.util.spec_from_file_location("range_thinning", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.thin_range_runs


def _column(rows: range, n: int = 12) -> np.ndarray:
    mask = np.zeros((n, 1), dtype=bool)
    mask[list(rows), 0] = True
    return mask


@pytest.mark.parametrize("run, width, kept", [
    (range(1, 6), 1, [3]),            # odd run, odd width: the centre pixel
    (range(1, 6), 2, [2, 3, 4]),      # odd run, even width: width + 1, centred
    (range(7, 11), 1, [8, 9]),        # even run, odd width: the two centre pixels
    (range(7, 11), 2, [8, 9]),
    (range(7, 11), 8, [7, 8, 9, 10]),  # a run no longer than the width stays whole
    (range(0, 1), 1, [0]),            # runs at either edge of the image
    (range(11, 12), 1, [11]),
])
def test_a_run_keeps_the_pixels_nearest_its_centre(run, width, kept):
    assert np.flatnonzero(_thin()(_column(run), width)[:, 0]).tolist() == kept


def test_runs_are_thinned_along_range_in_each_azimuth_column_on_their_own():
    mask = np.zeros((10, 3), dtype=bool)
    mask[1:6, 0] = True   # a 5-pixel run
    mask[7:9, 0] = True   # a second run in the same column
    mask[2:7, 2] = True   # the same length in another column, shifted
    kept = _thin()(mask, 1)
    assert np.argwhere(kept).tolist() == [[3, 0], [4, 2], [7, 0], [8, 0]]
    assert not (kept & ~mask).any()


def test_a_width_below_one_is_refused():
    with pytest.raises(ValueError, match="width"):
        _thin()(_column(range(2, 5)), 0)
