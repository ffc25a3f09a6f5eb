"""``benchmarks/plot_threshold_ramps.py``: the stored ramp sweep as a near x far table and a picture."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "plot_threshold_ramps.py"


def _module():
    spec = importlib.util.spec_from_file_location("plot_threshold_ramps", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _m(cd: float, mhd: float) -> dict:
    return {"cd_mean": cd, "mhd_mean": mhd, "cd_median": cd, "mhd_median": mhd}


SWEEP = {"frames": 3, "per_threshold": {"0.1": _m(0.2, 0.1), "0.5": _m(0.3, 0.05)},
         "per_ramp": {"0.1:0.5": _m(0.18, 0.09), "0.1:0.9": _m(0.25, 0.08)}}


def test_the_table_holds_constants_on_the_diagonal_and_ramps_above_it():
    nears, fars, table = _module().sweep_grid(SWEEP)
    assert nears == [0.1, 0.5] and fars == [0.1, 0.5, 0.9]
    expected = np.array([[0.30, 0.27, 0.33], [np.nan, 0.35, np.nan]])
    np.testing.assert_allclose(table, expected, atol=1e-12)


def test_the_script_draws_a_stored_sweep_and_refuses_a_model_without_one(tmp_path):
    model = tmp_path / "m"
    model.mkdir()
    (model / "pipeline_config.json").write_text(json.dumps(
        {"point_threshold": 0.1, "point_threshold_far": 0.5, "info": {"threshold_sweep": SWEEP}}))
    out = tmp_path / "ramps.png"
    subprocess.run([sys.executable, str(SCRIPT), str(model), str(out)], check=True, capture_output=True)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    (model / "pipeline_config.json").write_text(json.dumps({"point_threshold": 0.1, "info": {}}))
    bad = subprocess.run([sys.executable, str(SCRIPT), str(model), str(out)], capture_output=True, text=True)
    assert bad.returncode != 0 and "no ramp sweep stored" in bad.stderr
