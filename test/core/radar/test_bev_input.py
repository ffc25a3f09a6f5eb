"""The radar BEV check every entry shares (node heatmaps, FrameProcessor.densify_bev, the pipeline)."""

from __future__ import annotations

import numpy as np
import pytest

from radarsfd_core.errors import BevFormatError
from radarsfd_core.radar.bev_input import RADAR_BEV_SHAPE, check_radar_bev


def test_accepts_uint8_unchanged_and_float_as_float32():
    u8 = np.arange(256 * 64, dtype=np.uint32).reshape(RADAR_BEV_SHAPE).astype(np.uint8)
    assert check_radar_bev(u8) is u8
    f64 = np.linspace(0, 1, 256 * 64).reshape(RADAR_BEV_SHAPE)
    out = check_radar_bev(f64)
    assert out.dtype == np.float32 and np.array_equal(out, f64.astype(np.float32))
    assert check_radar_bev(np.zeros((3, 256, 64), np.float32), batch=True).shape == (3, 256, 64)
    assert check_radar_bev(np.zeros((256, 512), np.uint8), shape=(256, 512)).shape == (256, 512)


@pytest.mark.parametrize("bad, kwargs, match", [
    (np.zeros((256, 63), np.uint8), {}, r"radar_bev: expected shape \(256, 64\), got \(256, 63\)"),
    (np.zeros((2, 256, 64), np.uint8), {}, r"expected shape \(256, 64\), got"),
    (np.zeros((2, 256, 63), np.uint8), {"batch": True}, r"\(256, 64\) or \(B, 256, 64\)"),
    (np.zeros((0, 256, 64), np.uint8), {"batch": True}, "empty batch"),
    (np.zeros((256, 64), np.int32), {}, "expected uint8 or float dtype, got int32"),
    (np.full((256, 64), np.inf, np.float32), {}, r"16384 non-finite values \(NaN or infinite\)"),
    (np.full((256, 64), -0.25), {"name": "heatmap"}, r"heatmap: float values must lie in \[0, 1\], got \[-0.25, -0.25\]"),
    (np.full((256, 64), 1.0 + 1e-6, np.float32), {}, r"must lie in \[0, 1\]"),
])
def test_rejects_with_the_reason(bad, kwargs, match):
    with pytest.raises(BevFormatError, match=match):
        check_radar_bev(bad, **kwargs)
