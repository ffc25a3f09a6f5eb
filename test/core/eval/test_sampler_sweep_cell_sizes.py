"""``benchmarks/sampler_sweep.py --cell-sizes``: coarser grids' cell reliability, on real validation frames."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from radarsfd_core.defaults import default_model_dir

SWEEP = Path(__file__).resolve().parents[3] / "benchmarks" / "sampler_sweep.py"


@pytest.fixture(scope="module")
def sampler_sweep():
    spec = importlib.util.spec_from_file_location("sampler_sweep", SWEEP)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_extra_cell_sizes_measure_the_grid_of_that_size(sampler_sweep, radarhd_root):
    model = str(default_model_dir())
    plain = sampler_sweep.sweep_one(model, 1, 1, None, 400, str(radarhd_root), 0)
    assert "cell_reliability_by_size" not in plain  # the default output is as it was
    own = plain["occupancy_resolution_m"]
    row = sampler_sweep.sweep_one(model, 1, 1, None, 400, str(radarhd_root), 0, [own, 4 * own])
    by_size = row["cell_reliability_by_size"]
    # the model's own cell size again gives exactly the published grid's figures
    assert by_size[str(float(own))] == row["cell_reliability"] == plain["cell_reliability"]
    coarse = by_size[str(float(4 * own))]
    # 4x the cell edge: about 1/16 of the cells over the same field of view, and more of them occupied
    assert 0.8 / 16 < coarse["n"] / row["cell_reliability"]["n"] < 1.2 / 16, (coarse["n"], row["cell_reliability"]["n"])
    assert coarse["frequency"] > row["cell_reliability"]["frequency"]


def test_the_table_names_a_carried_ramp(sampler_sweep):
    """A row scored with a ramp shows it as NEAR -> FAR, a constant row its one value; the methods
    table keeps the far end too."""
    base = dict(model="m", steps=1, samples=4, cd_mean=0.1, cd_median=0.1, mhd_mean=0.1, mhd_median=0.1,
                point_reliability={"ece": 0.1}, cell_reliability={"ece": 0.01}, inference_ms_median=10.0)
    ramp, constant = dict(base, threshold=0.002, threshold_far=0.9), dict(base, samples=1, threshold=0.4)
    table = sampler_sweep.markdown([ramp, constant]).splitlines()
    assert "| 0.002 -> 0.9 |" in table[2] and "| 0.4 |" in table[3] and "->" not in table[3]
    methods = sampler_sweep.methods_view([ramp, constant])
    assert [m.get("threshold_far") for m in methods.values()] == [0.9, None]
