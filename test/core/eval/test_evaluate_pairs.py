"""`radarsfd evaluate --pairs`: the RadarHD protocol on a folder of pair files (simulated scenes)."""

import csv
import json

import numpy as np
import pytest

from radarsfd_core.cli import main
from radarsfd_core.eval.evaluate import evaluate_pair_files
from radarsfd_core.eval.metrics import score_polar_predictions
from radarsfd_core.io.datasets.pair_files import read_pair_file
from radarsfd_core.sim.pairs import write_sim_pairs


@pytest.fixture(scope="module")
def sim_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "pairs"
    write_sim_pairs(out, ["corridor", "hall"], [0], n_pairs=2, progress=False)
    return out


def test_scores_match_the_protocol_frame_by_frame(sim_folder):
    result = evaluate_pair_files(sim_folder, {"radar_input": lambda frame, radar: radar}, workers=2, batch_size=3,
                                 progress=False)
    assert [(f.traj, f.index) for f in result.frames] == [("corridor_0", 0), ("corridor_0", 1), ("hall_0", 0), ("hall_0", 1)]
    radar, lidar = read_pair_file(sim_folder / "hall_0.npz")
    expected = score_polar_predictions({"radar_input": radar[1]}, lidar[1])["radar_input"]
    assert result.scores["radar_input"][3] == expected


def test_a_perfect_prediction_scores_zero(sim_folder):
    lidars = {f"{p.stem}": read_pair_file(p)[1] for p in sim_folder.glob("*.npz")}
    oracle = {"oracle": lambda frame, radar: lidars[frame.traj][frame.index]}
    result = evaluate_pair_files(sim_folder, oracle, workers=0, progress=False)
    assert result.summary["oracle"]["cd_mean"] == 0.0 and result.summary["oracle"]["mhd_mean"] == 0.0


def test_cli_writes_the_standard_outputs(sim_folder, tmp_path):
    out = tmp_path / "eval"
    assert main(["evaluate", "--pairs", str(sim_folder), "--methods", "radar_input,cfar", "--every", "2",
                 "--out", str(out), "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["frames"] == 2 and set(metrics["methods"]) == {"radar_input", "cfar"}
    assert metrics["settings"]["pairs"] == str(sim_folder)
    rows = list(csv.DictReader(open(out / "per_frame.csv")))
    assert {(r["traj"], r["index"]) for r in rows} == {("corridor_0", "0"), ("hall_0", "0")}


def test_cli_refuses_pairs_with_radarhd_selection(sim_folder, tmp_path, capsys):
    rc = main(["evaluate", "--pairs", str(sim_folder), "--trajs", "117", "--methods", "radar_input",
               "--out", str(tmp_path / "e")])
    assert rc == 2 and "--pairs" in capsys.readouterr().err
    rc = main(["evaluate", "--pairs", str(tmp_path / "empty"), "--methods", "radar_input", "--out", str(tmp_path / "e")])
    assert rc == 2 and "not a directory" in capsys.readouterr().err
