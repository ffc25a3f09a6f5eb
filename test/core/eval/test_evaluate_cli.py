"""`radarsfd evaluate` end to end on real RadarHD frames: outputs, schema, same frames for all."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from radarsfd_core.cli import main
from radarsfd_core.io.datasets.radarhd import load_png


def test_evaluate_writes_schema_and_predictions(radarhd_root, tmp_path):
    out, preds = tmp_path / "eval", tmp_path / "preds"
    rc = main([
        "evaluate", "--radarhd", str(radarhd_root), "--split", "test", "--trajs", "117,132", "--every", "50",
        "--methods", "radar_input,cfar", "--out", str(out), "--save-predictions", str(preds), "--no-progress",
    ])
    assert rc == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["methods"]) == {"radar_input", "cfar", "radarhd"}
    for m in metrics["methods"].values():
        assert set(m) == {"cd_mean", "cd_median", "mhd_mean", "mhd_median"}
        assert all(0 < v < 5 for v in m.values())
    n = metrics["frames"]
    rows = list(csv.DictReader(open(out / "per_frame.csv")))
    assert len(rows) == 3 * n
    # RadarHD predictions start at index 40, so index 0 is not scored; every kept index is divisible by 50
    idx = {(r["traj"], int(r["index"])) for r in rows}
    assert all(i % 50 == 0 and i >= 40 for _, i in idx) and len(idx) == n
    assert (out / "cdf.png").stat().st_size > 10_000
    saved = sorted((preds / "radar_input").glob("*.png"))
    assert len(saved) == n
    t, i = saved[0].stem.split("_")
    assert np.array_equal(load_png(saved[0]), load_png(radarhd_root / f"dataset_5/test/radar/R_{t}_{i}.png"))


def test_evaluate_rejects_unknown_method_and_bad_trajs(radarhd_root, tmp_path):
    cmd = [sys.executable, "-m", "radarsfd_core.cli", "evaluate", "--radarhd", str(radarhd_root), "--out", str(tmp_path)]
    bad = subprocess.run(cmd + ["--methods", "magic"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown ['magic']" in bad.stderr
    bad = subprocess.run(cmd + ["--trajs", "11x"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--trajs" in bad.stderr
